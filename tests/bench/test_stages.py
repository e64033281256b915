"""The stage profile (python -m mavtrack.bench.stages): every stage names a function that is
there (a rename would silently drop a stage otherwise), the timers come off, the figure adds up."""

from __future__ import annotations

import pytest

from mavtrack.bench.stages import STAGES, format_stages, main, run_stages, timed_stages


def test_every_stage_names_a_function_the_service_calls() -> None:
    for owner, name, _ in STAGES:
        assert callable(getattr(owner, name, None)), (owner, name)


def test_the_timers_are_put_back() -> None:
    before = [getattr(owner, name) for owner, name, _ in STAGES]
    times: dict[str, float] = {}
    with timed_stages(times):
        assert all(getattr(o, n) is not f for (o, n, _), f in zip(STAGES, before, strict=True))
    assert [getattr(owner, name) for owner, name, _ in STAGES] == before


def test_a_tiny_profile_sees_the_filter_and_adds_up_to_its_total() -> None:
    f = run_stages(targets=3, rounds=4, repeats=1)
    assert f.measurements == 12
    for stage in ("decode", "filter step", "encode (2 frames)", "pipeline bookkeeping"):
        assert f.stages_us[stage] > 0, stage
    assert abs(sum(f.stages_us.values()) - f.total_us) < 1e-6 * f.total_us
    assert "| filter step |" in format_stages(f)


def test_the_command_refuses_sizes_below_one(capsys: pytest.CaptureFixture[str]) -> None:
    for flag in ("--targets", "--rounds", "--repeats"):
        with pytest.raises(SystemExit) as exc:
            main([flag, "0"])
        assert exc.value.code == 2 and "must be >= 1" in capsys.readouterr().err
