"""The service's signing state: a file it cannot write is logged once (rate limited) and never
stops it; the command line's --signing-state and its default next to the key."""

from __future__ import annotations

import asyncio
import hashlib
from pathlib import Path

import pytest

from mavtrack import cli
from mavtrack.config import ServiceConfig, TrackerConfig
from mavtrack.mavlink.signing import SigningKey
from mavtrack.service.serve import run_service

KEY = SigningKey(hashlib.sha256(b"mavtrack state test key").digest())


def test_a_state_that_cannot_be_written_is_logged_once_and_serving_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    state = tmp_path / "no such folder" / "state.json"
    cfg = TrackerConfig(service=ServiceConfig(counters_interval_s=0.1, log_interval_s=60.0))
    err: list[str] = []

    async def session() -> dict[str, object]:
        stop = asyncio.Event()
        task = asyncio.create_task(
            run_service(cfg, "udpin:127.0.0.1:0", "udpout:127.0.0.1:9", signing_key=KEY,
                        signing_state=state, stop=stop)
        )  # fmt: skip
        deadline = asyncio.get_running_loop().time() + 30.0
        while sum(line.startswith("counters ") for line in err) < 4:  # 4 intervals, 4 saves
            assert asyncio.get_running_loop().time() < deadline and not task.done()
            await asyncio.sleep(0.02)
            err.extend(capsys.readouterr().err.splitlines())
        stop.set()
        return await asyncio.wait_for(task, 10)

    counters = asyncio.run(session())
    err.extend(capsys.readouterr().err.splitlines())
    failed = [line for line in err if line.startswith("cannot save the signing state")]
    assert len(failed) == 1 and str(state) in failed[0]  # 5 attempts (4 + the stop), 1 line
    assert counters["datagrams"] == 0
    assert f"signing state {state}: 0 streams loaded" in err


def test_a_state_without_a_key_is_refused() -> None:
    async def start() -> None:
        await run_service(TrackerConfig(), "udpin:127.0.0.1:0", "udpout:127.0.0.1:9",
                          signing_state=Path("state.json"))  # fmt: skip

    with pytest.raises(ValueError, match="signing key"):
        asyncio.run(start())


@pytest.mark.parametrize("command", ["serve", "station"])
def test_the_default_state_file_is_next_to_the_key(command: str) -> None:
    parser = cli.build_parser()
    args = parser.parse_args([command, "--signing-key", "/etc/mav.key"])
    assert cli._signing_state(args) == Path(f"/etc/mav.key.{command}.state.json")
    args = parser.parse_args([command, "--signing-key", "k", "--signing-state", "/var/s.json"])
    assert cli._signing_state(args) == Path("/var/s.json")
    assert cli._signing_state(parser.parse_args([command])) is None
    with pytest.raises(ValueError, match="--signing-state needs --signing-key"):
        cli._signing_state(parser.parse_args([command, "--signing-state", "s.json"]))


def test_sim_has_no_state_option() -> None:
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["sim", "--signing-state", "s.json"])
