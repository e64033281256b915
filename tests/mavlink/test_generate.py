"""The generated module is reproducible from mavtrack.xml, and our ids collide with nobody's."""

from __future__ import annotations

import re
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pymavlink
import pytest

from mavtrack.mavlink import generate
from mavtrack.mavlink.generate import (
    DIALECT_XML,
    GENERATED_DIR,
    HEADER_LINE,
    GenerationError,
    generated_with,
    installed_pymavlink,
    render,
    stale_files,
    version_mismatch,
)
from mavtrack.mavlink.messages import TARGET_MEASUREMENT_ID, TRACK_ESTIMATE_ID
from tests.conftest import ROOT

PYMAVLINK_V20 = Path(pymavlink.__file__).parent / "dialects" / "v20"
OUR_IDS = {TARGET_MEASUREMENT_ID, TRACK_ESTIMATE_ID}
VENDORED_COMMON = "message_definitions/common.xml"
INCLUDE = f"<include>{VENDORED_COMMON}</include>"

# mavgen's output (and pymavlink's copy of the XML) are compared only with the pymavlink that
# generated the committed module (the test extra pins it); mavtrack runs with a range.
MISMATCH = version_mismatch()
same_pymavlink = pytest.mark.skipif(MISMATCH is not None, reason=MISMATCH or "")


def test_the_generating_version_is_recorded_and_pinned_for_the_tests() -> None:
    generating = generated_with()
    assert generating is not None and re.fullmatch(r"\d+\.\d+\.\d+", generating)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    # users get a range; the test extra pins the version the byte-for-byte check needs
    runtime = [d for d in project["dependencies"] if d.startswith("pymavlink")]
    assert runtime and "==" not in runtime[0], runtime
    assert f"pymavlink=={generating}" in project["optional-dependencies"]["test"]


def test_a_version_mismatch_is_named(tmp_path: Path) -> None:
    module = tmp_path / "mavtrack.py"
    module.write_text(HEADER_LINE + "# mavgen: pymavlink 0.0.1, Python3, MAVLink 2.0\n")
    assert generated_with(tmp_path) == "0.0.1"
    reason = version_mismatch(tmp_path)
    assert reason is not None
    assert "pymavlink 0.0.1" in reason and f"pymavlink {installed_pymavlink()}" in reason
    assert generated_with(tmp_path / "nowhere") is None and version_mismatch(tmp_path / "x") is None


@same_pymavlink
def test_committed_module_is_what_the_generator_writes(tmp_path: Path) -> None:
    written = generate.generate(output_dir=tmp_path)
    assert written == tmp_path / "mavtrack.py"
    for name in ("mavtrack.py", "__init__.py"):
        committed = (GENERATED_DIR / name).read_bytes()
        fresh = (tmp_path / name).read_bytes()
        assert fresh == committed, f"{name} is stale: run python -m mavtrack.mavlink.generate"
    assert stale_files() == []


def test_generated_files_are_marked() -> None:
    for name in ("mavtrack.py", "__init__.py"):
        first = (GENERATED_DIR / name).read_text(encoding="utf-8").splitlines()[0]
        assert first + "\n" == HEADER_LINE
    assert "do not edit" in HEADER_LINE and "python -m mavtrack.mavlink.generate" in HEADER_LINE


@same_pymavlink  # renders the vendored XML, which an older mavgen's schema refuses
def test_check_mode_reports_a_hand_edit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    generate.generate(output_dir=tmp_path)
    assert generate.main(["--check", "--output-dir", str(tmp_path)]) == 0
    module = tmp_path / "mavtrack.py"
    module.write_text(module.read_text(encoding="utf-8") + "# hand edit\n", encoding="utf-8")
    assert generate.main(["--check", "--output-dir", str(tmp_path)]) == 1
    assert "stale" in capsys.readouterr().err


@same_pymavlink
def test_vendored_definitions_match_the_pinned_pymavlink() -> None:
    # The pin and the vendored copies move together; a mismatch means one was updated alone.
    vendored = DIALECT_XML.parent / "message_definitions"
    for name in ("common.xml", "standard.xml", "minimal.xml"):
        assert (vendored / name).read_bytes() == (PYMAVLINK_V20 / name).read_bytes(), name


def message_ids(xml_file: Path, seen: set[Path] | None = None) -> dict[int, str]:
    """Every message id defined by ``xml_file`` and everything it includes."""
    seen = set() if seen is None else seen
    if xml_file in seen:
        return {}
    seen.add(xml_file)
    root = ET.parse(xml_file).getroot()
    ids = {int(m.get("id", "-1")): m.get("name", "") for m in root.iter("message")}
    for inc in root.iter("include"):
        ids |= message_ids((xml_file.parent / (inc.text or "")).resolve(), seen)
    return ids


def with_absolute_include(text: str) -> str:
    """The dialect text, including the vendored common.xml by absolute path (for tmp dirs)."""
    return text.replace(INCLUDE, f"<include>{DIALECT_XML.parent / VENDORED_COMMON}</include>")


def throwaway_dialect(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mavtrack.xml"
    path.write_text(text, encoding="utf-8")
    return path


def test_our_ids_are_absent_from_pymavlinks_all_xml() -> None:
    all_ids = message_ids(PYMAVLINK_V20 / "all.xml")
    assert len(all_ids) > 300  # the walk really followed the includes
    assert 0 in all_ids and 52000 in all_ids  # HEARTBEAT; csAirLink, the nearest neighbour
    assert OUR_IDS.isdisjoint(all_ids), {i: all_ids[i] for i in OUR_IDS & all_ids.keys()}


def test_dialect_generates_together_with_all_xml(tmp_path: Path) -> None:
    text = DIALECT_XML.read_text(encoding="utf-8")
    assert INCLUDE in text
    xml = throwaway_dialect(
        tmp_path, text.replace(INCLUDE, f"<include>{PYMAVLINK_V20 / 'all.xml'}</include>")
    )
    # all.xml's dialects use some non-SI unit names, so only the loose unit check here.
    module = render(xml, strict_units=False)
    for msg_id in OUR_IDS:
        assert re.search(rf"^MAVLINK_MSG_ID_MAVTRACK_\w+ = {msg_id}$", module, re.MULTILINE)
    assert "MAVLINK_MSG_ID_AIRLINK_AUTH = 52000" in module  # all.xml's content is in too


@same_pymavlink  # renders the vendored XML, which an older mavgen's schema refuses
def test_mavgen_does_reject_a_duplicate_id(tmp_path: Path) -> None:
    # The control for the test above: reuse HEARTBEAT's id 0 and mavgen must refuse.
    text = with_absolute_include(DIALECT_XML.read_text(encoding="utf-8"))
    text = text.replace('id="52101"', 'id="0"')
    with pytest.raises(GenerationError, match="Duplicate message id 0"):
        render(throwaway_dialect(tmp_path, text))


@same_pymavlink  # renders the vendored XML, which an older mavgen's schema refuses
def test_invalid_xml_is_a_generation_error(tmp_path: Path) -> None:
    text = with_absolute_include(DIALECT_XML.read_text(encoding="utf-8"))
    with pytest.raises(GenerationError, match="floaty"):
        render(throwaway_dialect(tmp_path, text.replace('type="float"', 'type="floaty"', 1)))
    with pytest.raises(GenerationError, match=r"common\.xml"):  # include not found
        render(throwaway_dialect(tmp_path, DIALECT_XML.read_text(encoding="utf-8")))
