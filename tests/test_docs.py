"""The docs quote what the tools print now.

docs/regen.py writes every number a doc quotes from a run of plan-mission or
validate-mission on missions/example.yaml; these tests compute the same pieces with its
functions and compare. The picture itself is not compared, its sidecar JSON is.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
from scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


def _load_regen() -> ModuleType:
    return load_script("docs/regen.py", "docs_regen")


regen = _load_regen()


def _drifted(found: list[str]) -> str:
    return ("the docs drifted from what the tools print now:\n"
            + "".join(f"  {f}\n" for f in found) + regen.FIX)


def test_markers_are_known_and_closed() -> None:
    assert regen.marker_problems(ROOT) == []


def test_plan_example_is_current() -> None:
    pieces = regen.plan_pieces(regen.plan_run())
    assert {p.name for p in pieces} == {"plan-example", "timing-example"}
    found = regen.drift(ROOT, pieces)
    assert not found, _drifted(found)


def test_caption_and_picture_match_the_sidecar() -> None:
    sidecar = regen.read_sidecar(ROOT)
    assert sidecar is not None, _drifted([f"{regen.SIDECAR}: missing"])
    found = regen.drift(ROOT, [regen.caption_piece(sidecar)])
    assert not found, _drifted(found)
    window = tuple(sidecar["screenshot"]["window_px"])
    assert window == regen.WINDOW_PX
    assert regen.png_size(ROOT / regen.PICTURE) == window


@pytest.mark.slow
def test_validate_example_and_sidecar_are_current() -> None:
    with regen.validate_run() as (report, html):
        fresh = regen.report_numbers(report, html.read_text(encoding="utf-8"))
        piece = regen.validate_piece(report)
    found = regen.picture_drift(ROOT, fresh) + regen.drift(ROOT, [piece])
    assert not found, _drifted(found)
    sidecar = regen.read_sidecar(ROOT)
    assert sidecar is not None
    # the numbers the picture shows, straight from the report's JSON
    key = report["key"]
    shown = sidecar["report"]
    assert shown["verdict"] == report["verdict"]
    assert (shown["satisfied_flown"], shown["satisfied_planned"], shown["users_total"]) == (
        key["satisfied_flown"], key["satisfied_planned"], key["users_total"])
    assert (shown["flown_duration_s"], shown["planned_duration_s"]) == (
        key["flown_duration_s"], key["planned_duration_s"])
    assert shown["legs"] == len(report["legs"])
    assert shown["served_users"] == [
        {"id": u["id"], "data_s": u["data_s"], "hold_s": u["hold_s"]}
        for u in report["users"] if u["served"]]
    assert shown["tracking_error_max_m"] == key["tracking_error_max_m"]
    assert shown["max_tilt_deg"] == key["max_tilt_deg"]


def _copy_docs(to: Path) -> None:
    for path in [ROOT / "README.md", *(ROOT / "docs").glob("*.md"),
                 ROOT / regen.SIDECAR, ROOT / regen.PICTURE]:
        target = to / path.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)


def test_check_exits_1_on_a_tampered_number(tmp_path: Path) -> None:
    docs = tmp_path / "copy"
    _copy_docs(docs)
    readme = docs / "README.md"
    text = readme.read_text(encoding="utf-8")
    block = next(m for m in regen.BLOCK.finditer(text) if m["name"] == "plan-example")
    at = block.start("body") + text[block.start("body"):].index("satisfied ") + 10
    tampered = text[:at] + str((int(text[at]) + 1) % 10) + text[at + 1:]
    readme.write_text(tampered, encoding="utf-8")
    # from another folder, as a user would run it
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "regen.py"), "--check",
                           "--root", str(docs), "--only", "plan-example"],
                          cwd=tmp_path, capture_output=True, text=True, check=False)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "README.md: plan-example" in done.stdout
    assert "docs/usage.md" not in done.stdout
    assert "python docs/regen.py" in done.stdout
    assert readme.read_text(encoding="utf-8") == tampered  # --check writes nothing
