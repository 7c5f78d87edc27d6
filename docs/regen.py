"""Regenerate what the docs quote from runs of the tools, or check that it has not drifted.

    python docs/regen.py            # rewrite every piece that drifted (and the picture)
    python docs/regen.py --check    # compare only: exit 1 listing what drifted, write nothing

A generated piece of a doc sits between two markers, each on a line of its own; the
text between them belongs to this script:

    <!-- regen: plan-example -->
    ...
    <!-- /regen -->

The pieces (`PIECES`), each made by running the real command on missions/example.yaml
from the repository root:

- `plan-example` (README.md, docs/usage.md): what `plan-mission missions/example.yaml
  -o mission.plan` prints, less the line with the solver's run time (it differs from run
  to run) and the line naming the files written;
- `timing-example` (docs/timing.md): the paper-timing order against the ruckig one, from
  the summary that run writes;
- `validate-example` (docs/validate.md): what `validate-mission missions/example.yaml
  -o report.html` says, from the report's JSON;
- `report-picture`: docs/figures/report-example.png, the top of that report's HTML in
  headless Chromium at 1200 x 2250 px, and its sidecar docs/figures/report-example.json:
  the key numbers the picture shows (from the report's JSON), a fingerprint of the
  report's text, and which Chromium took it and when;
- `report-caption` (docs/validate.md): the caption under the picture, from the sidecar.

Same code, same output: the picture is taken again only when the sidecar's numbers or
fingerprint differ from a fresh run, when it is missing, or with --screenshot; so the
date in the sidecar is the date of the picture. --check never needs Chromium: it compares
the sidecar, not the pixels. tests/test_docs.py calls these functions and fails when
the docs drift.

Only the standard library is imported here (the tools run in subprocesses), so that
importing this file is instant.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import hashlib
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import textwrap
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = "missions/example.yaml"  # relative to ROOT, as the tools print it
PICTURE = "docs/figures/report-example.png"
SIDECAR = "docs/figures/report-example.json"
WINDOW_PX = (1200, 2250)
WIDTH = 88  # the docs' line length for generated paragraphs
FIX = "run `python docs/regen.py` and commit what it changes"

PLAN_DOCS = ("README.md", "docs/usage.md")
TIMING_DOCS = ("docs/timing.md",)
VALIDATE_DOCS = ("docs/validate.md",)
CAPTION_DOCS = ("docs/validate.md",)
# every name a marker may carry; `report-picture` is files, not a marker
PIECES = ("plan-example", "timing-example", "validate-example", "report-picture",
          "report-caption")
PLAN_PIECES = frozenset({"plan-example", "timing-example"})
VALIDATE_PIECES = frozenset({"validate-example", "report-picture"})  # need a flight

# markers count only on lines of their own, so that a doc can name them in its text
BLOCK = re.compile(r"^<!-- regen: (?P<name>[\w-]+) -->\n(?P<body>.*?)\n?^<!-- /regen -->$",
                   re.DOTALL | re.MULTILINE)
OPENING = re.compile(r"^<!-- regen: (?P<name>[\w-]+) -->$", re.MULTILINE)
SOLVER_TIME = re.compile(r"^solver: .* in [0-9.]+ s$")
EMBEDDED_IMAGE = re.compile(r"data:image/[\w+.-]+;base64,[A-Za-z0-9+/=]+")


class RegenError(Exception):
    """A command failed or a doc cannot take its piece; the message says which."""


@dataclass(frozen=True)
class Piece:
    """The text between the markers `name` in each of `docs` (paths under the root)."""

    name: str
    docs: tuple[str, ...]
    text: str


@dataclass(frozen=True)
class PlanRun:
    """What `plan-mission missions/example.yaml` printed (filtered) and wrote."""

    stdout: str
    summary: dict[str, Any]


# --- running the tools ---------------------------------------------------------------

def _tool(module: str, args: Sequence[str], ok: Sequence[int] = (0,)) -> str:
    """Run `python -m planner.cli.<module> args` from the repository root, on this
    checkout's code; its stdout, or RegenError with the end of its stderr."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    done = subprocess.run([sys.executable, "-m", f"planner.cli.{module}", *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, check=False)
    if done.returncode not in ok:
        tail = "\n".join(done.stderr.strip().splitlines()[-5:])
        raise RegenError(f"planner.cli.{module} {' '.join(args)} exited with "
                         f"{done.returncode}:\n{tail}")
    return done.stdout


def plan_run() -> PlanRun:
    """Run plan-mission on the example into a temporary folder."""
    with tempfile.TemporaryDirectory(prefix="regen-") as tmp:
        plan = Path(tmp) / "mission.plan"
        out = _tool("plan", [EXAMPLE, "-o", str(plan)])
        summary = json.loads(plan.with_name("mission.summary.json").read_text(encoding="utf-8"))
    lines = [line for line in out.splitlines()
             if tmp not in line and not SOLVER_TIME.match(line)]
    return PlanRun("\n".join(lines) + "\n", summary)


@contextlib.contextmanager
def validate_run() -> Iterator[tuple[dict[str, Any], Path]]:
    """Run validate-mission on the example; yield the report's JSON and its HTML file,
    which lives as long as the context."""
    with tempfile.TemporaryDirectory(prefix="regen-") as tmp:
        html = Path(tmp) / "report.html"
        _tool("validate", [EXAMPLE, "-o", str(html)], ok=(0, 1))  # 1: the mission fails
        report = html.with_suffix(".json")
        if not report.exists():
            raise RegenError(f"validate-mission {EXAMPLE} wrote no {report.name}")
        yield json.loads(report.read_text(encoding="utf-8")), html


# --- the pieces ----------------------------------------------------------------------

def plan_pieces(run: PlanRun) -> list[Piece]:
    """plan-example and timing-example."""
    s = run.summary
    paper = s.get("paper_timing_order")
    if paper is None:
        raise RegenError(f"{EXAMPLE}: the summary has no paper_timing_order")
    promised, flown = len(paper["order"]), paper["satisfied_when_flown"]
    finish = (f"all {promised} finish" if flown == promised
              else f"only {flown} of those {promised} finish")
    profile = s["profile"]["name"]
    timing = (f"**One number.** On `{EXAMPLE}` ({profile} profile, c_U = "
              f"{s['speed_m_s']:g} m/s), the order planned with paper timing serves "
              f"{promised} of the {len(s['users'])} users on paper, but flown with the real "
              f"(ruckig) times {finish} in time. Planned with ruckig timing, the mission "
              f"serves {s['satisfied']}, all of them in time (`plan-mission` prints both; "
              "the summary has them as `satisfied` and "
              "`paper_timing_order.satisfied_when_flown`).")
    return [Piece("plan-example", PLAN_DOCS, "```\n" + run.stdout + "```"),
            Piece("timing-example", TIMING_DOCS, _fill(timing))]


def _conditions(report: dict[str, Any]) -> str:
    c = report["conditions"]
    wind = c["wind"]
    parts = [] if wind["speed_m_s"] == 0 else [
        f"wind {wind['speed_m_s']:g} m/s from {wind['from_deg']:g} deg"]
    if c.get("turbulence"):
        parts.append(f"{c['turbulence']} turbulence")
    return ", ".join(parts) or "still air"


def validate_piece(report: dict[str, Any]) -> Piece:
    """validate-example: what the report of the example says, as a list."""
    k = report["key"]
    total, served = k["users_total"], k["users_served"]
    sat_f, sat_p = k["satisfied_flown"], k["satisfied_planned"]
    users = f"{sat_f} of {total} users satisfied when flown, " + (
        "as planned" if sat_f == sat_p else f"{sat_p} planned")
    if served < total:
        users += f"; the plan does not serve the other {total - served}"
    saturation = ("no saturation" if k["saturation_share_pct"] == 0 else
                  f"motors saturated {k['saturation_share_pct']:.1f} % of the time "
                  f"(longest {k['longest_saturation_s']:.2f} s)")
    legs = report["legs"]
    status = Counter(leg["status"] for leg in legs)
    legs_line = (f"all {len(legs)} legs `ok`" if set(status) == {"ok"} else
                 f"{len(legs)} legs: " + ", ".join(f"{n} `{s}`" for s, n in status.items()))
    timed = [leg for leg in legs if leg["flown_s"] is not None and leg["planned_s"] > 0]
    if timed:
        worst = max(timed, key=lambda leg: abs(leg["flown_s"] / leg["planned_s"] - 1))
        off_pct = 100 * abs(worst["flown_s"] / worst["planned_s"] - 1)
        legs_line += (f", each timed one within {off_pct:.2f} % of its planned duration "
                      f"(the furthest: {worst['label']}, {worst['flown_s']:.2f} s flown "
                      f"against {worst['planned_s']:.2f} s planned, lag "
                      f"{worst['lag_s']:.2f} s; from the report's rounded times)")
    leads = sorted(round(u["flown_arrive_s"] - u["planned_arrive_s"], 2)
                   for u in report["users"] if u["served"] and u["flown_arrive_s"] is not None)
    items = [
        users,
        f"mission {k['planned_duration_s']:.2f} s planned, {k['flown_duration_s']:.2f} s "
        "flown to the last arrival",
        f"tracking error max {k['tracking_error_max_m']:.2f} m, RMS "
        f"{k['tracking_error_rms_m']:.2f} m; highest tilt {k['max_tilt_deg']:.1f}°; "
        f"{saturation}; highest speed {k['max_speed_m_s']:.2f} m/s",
        legs_line,
    ]
    if leads:
        span = (f"{leads[0]:+.2f} s" if leads[0] == leads[-1]
                else f"{leads[0]:+.2f} to {leads[-1]:+.2f} s")
        items.append(f"the served users' flown arrivals are {span} from the planned ones "
                     "(the lateness of the legs before them: see *flown arrival* above)")
    items += [f"reason: {reason}" for reason in report["reasons"]]
    head = (f"`validate-mission {EXAMPLE} -o report.html` ({_conditions(report)}, "
            f"{report['airframe']}, {report['profile']['name']} profile at "
            f"{report['profile']['max_speed_m_s']:g} m/s) gives "
            f"**{report['verdict'].upper()}**:")
    lines = [_fill(head), ""]
    lines += [_fill(item + (";" if n < len(items) else "."), "- ", "  ")
              for n, item in enumerate(items, 1)]
    return Piece("validate-example", VALIDATE_DOCS, "\n".join(lines))


def caption_piece(sidecar: dict[str, Any]) -> Piece:
    """report-caption: the caption under the picture, from its sidecar."""
    r, shot = sidecar["report"], sidecar["screenshot"]
    w, h = shot["window_px"]
    times = "\N{MULTIPLICATION SIGN}"
    text = (f"*The top of the report of `{r['input']}` in {r['conditions']} (verdict, key "
            f"numbers, users, legs), rendered by headless {shot['chromium']} at "
            f"{w} {times} {h} px on {shot['date']} by `python docs/regen.py`; the numbers "
            f"it shows are in [{Path(SIDECAR).name}](figures/{Path(SIDECAR).name}).*")
    return Piece("report-caption", CAPTION_DOCS, _fill(text))


def _fill(text: str, first: str = "", rest: str = "") -> str:
    return textwrap.fill(text, WIDTH, initial_indent=first, subsequent_indent=rest,
                         break_on_hyphens=False, break_long_words=False)


# --- the picture and its sidecar -----------------------------------------------------

def report_numbers(report: dict[str, Any], html: str) -> dict[str, Any]:
    """The key numbers the picture of the report shows, and a fingerprint of the report's
    text and layout (its HTML without the embedded images), so that a report whose words
    or columns changed with the same numbers still counts as a new picture."""
    k = report["key"]
    return {
        "input": report["input"],
        "conditions": _conditions(report),
        "verdict": report["verdict"],
        "users_total": k["users_total"],
        "satisfied_flown": k["satisfied_flown"],
        "satisfied_planned": k["satisfied_planned"],
        "flown_duration_s": k["flown_duration_s"],
        "planned_duration_s": k["planned_duration_s"],
        "legs": len(report["legs"]),
        "served_users": [{"id": u["id"], "data_s": u["data_s"], "hold_s": u["hold_s"]}
                         for u in report["users"] if u["served"]],
        "tracking_error_max_m": k["tracking_error_max_m"],
        "max_tilt_deg": k["max_tilt_deg"],
        "html_text_sha256": hashlib.sha256(
            EMBEDDED_IMAGE.sub("data:", html).encode()).hexdigest(),
    }


def read_sidecar(root: Path) -> dict[str, Any] | None:
    path = root / SIDECAR
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None


def png_size(path: Path) -> tuple[int, int]:
    """Width and height of a PNG file, in pixels, from its header."""
    head = path.read_bytes()[:24]
    if head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise RegenError(f"{path}: not a PNG file")
    width, height = struct.unpack(">II", head[16:24])
    return width, height


def _chromium() -> str:
    found = os.environ.get("CHROMIUM") or shutil.which("chromium")
    if not found:
        raise RegenError("the picture needs Chromium: install it (Debian: apt-get install "
                         "chromium) or give its path in CHROMIUM")
    return found


def screenshot(html: Path, png: Path) -> str:
    """Take the top of `html` in headless Chromium at WINDOW_PX into `png`; the Chromium
    version line."""
    exe = _chromium()
    version = subprocess.run([exe, "--version"], capture_output=True, text=True,
                             check=True, timeout=60).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="regen-chromium-") as profile:
        shot = Path(profile) / "shot.png"
        done = subprocess.run(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
             "--hide-scrollbars", f"--window-size={WINDOW_PX[0]},{WINDOW_PX[1]}",
             f"--screenshot={shot}", html.resolve().as_uri()],
            capture_output=True, text=True, check=False, timeout=300)
        if done.returncode != 0 or not shot.exists():
            tail = "\n".join(done.stderr.strip().splitlines()[-5:])
            raise RegenError(f"chromium exited with {done.returncode}:\n{tail}")
        if png_size(shot) != WINDOW_PX:
            raise RegenError(f"chromium made a {png_size(shot)} px picture, not {WINDOW_PX}")
        _write(png, shot.read_bytes())
    return version


def _write(path: Path, data: str | bytes) -> None:
    """Replace `path` whole or not at all."""
    tmp = path.with_name(f".{path.name}.regen")
    if isinstance(data, str):
        tmp.write_text(data, encoding="utf-8")
    else:
        tmp.write_bytes(data)
    os.replace(tmp, path)


def _sidecar_text(sidecar: dict[str, Any]) -> str:
    return json.dumps(sidecar, indent=2, ensure_ascii=False) + "\n"


def _numbers_drift(old: dict[str, Any] | None, fresh: dict[str, Any]) -> list[str]:
    if old is None:
        return ["missing"]
    return [f"{key}: {old.get(key)!r} -> {value!r}" for key, value in fresh.items()
            if old.get(key) != value] + [f"{key}: no longer shown" for key in old
                                          if key not in fresh]


def picture_drift(root: Path, fresh: dict[str, Any]) -> list[str]:
    """How the picture and its sidecar under `root` differ from a fresh run's numbers."""
    sidecar = read_sidecar(root)
    found = [f"{SIDECAR}: {d}" for d in
             _numbers_drift(None if sidecar is None else sidecar.get("report"), fresh)]
    if not (root / PICTURE).exists():
        found.append(f"{PICTURE}: missing")
    return found


# --- markers in the docs -------------------------------------------------------------

def _docs(root: Path) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def marker_problems(root: Path) -> list[str]:
    """Markers under `root` that no piece fills or that are not closed."""
    found = []
    for path in _docs(root):
        text = path.read_text(encoding="utf-8")
        names = [m["name"] for m in OPENING.finditer(text)]
        closed = [m["name"] for m in BLOCK.finditer(text)]
        where = path.relative_to(root)
        found += [f"{where}: unknown piece {name!r}" for name in set(names) - set(PIECES)]
        if names != closed:
            found.append(f"{where}: a `<!-- regen: NAME -->` marker without its "
                         "`<!-- /regen -->`")
    return found


def _replaced(text: str, piece: Piece, where: str) -> str:
    hits = [m for m in BLOCK.finditer(text) if m["name"] == piece.name]
    if not hits:
        raise RegenError(f"{where}: no `<!-- regen: {piece.name} -->` ... "
                         "`<!-- /regen -->` markers")
    out, at = [], 0
    for m in hits:
        out += [text[at:m.start("body")], piece.text]
        at = m.end("body")
        if text[at] != "\n":  # an empty block: keep the closing marker on its own line
            out.append("\n")
    return "".join(out) + text[at:]


def drift(root: Path, pieces: Sequence[Piece]) -> list[str]:
    """'doc: piece' for each piece whose text in a doc under `root` is not `piece.text`."""
    found = []
    for piece in pieces:
        for doc in piece.docs:
            text = (root / doc).read_text(encoding="utf-8")
            try:
                if _replaced(text, piece, doc) != text:
                    found.append(f"{doc}: {piece.name}")
            except RegenError as e:
                found.append(str(e))
    return found


def apply(root: Path, pieces: Sequence[Piece]) -> list[str]:
    """Write each piece into its docs under `root`; the docs changed."""
    changed = []
    for doc in sorted({doc for piece in pieces for doc in piece.docs}):
        text = old = (root / doc).read_text(encoding="utf-8")
        for piece in pieces:
            if doc in piece.docs:
                text = _replaced(text, piece, doc)
        if text != old:
            _write(root / doc, text)
            changed.append(doc)
    return changed


# --- the command ---------------------------------------------------------------------

def _regenerate(root: Path, only: set[str], check: bool, force_picture: bool) -> list[str]:
    """What drifted (check) or what was rewritten (otherwise)."""
    found: list[str] = []
    if only == set(PIECES) and (problems := marker_problems(root)):
        if not check:
            raise RegenError("; ".join(problems))
        found += problems
    pieces: list[Piece] = []
    if only & PLAN_PIECES:
        pieces += [p for p in plan_pieces(plan_run()) if p.name in only]
    if only & VALIDATE_PIECES:
        with validate_run() as (report, html):
            if "validate-example" in only:
                pieces.append(validate_piece(report))
            fresh = report_numbers(report, html.read_text(encoding="utf-8"))
            if "report-picture" in only:
                stale = picture_drift(root, fresh)
                if check:
                    found += stale
                elif stale or force_picture:
                    version = screenshot(html, root / PICTURE)
                    _write(root / SIDECAR, _sidecar_text({"report": fresh, "screenshot": {
                        "chromium": version, "window_px": list(WINDOW_PX),
                        "date": datetime.date.today().isoformat()}}))
                    found += [PICTURE, SIDECAR]
    if "report-caption" in only:
        sidecar = read_sidecar(root)
        if sidecar is None:
            found.append(f"{SIDECAR}: missing, so no caption")
        else:
            pieces.append(caption_piece(sidecar))
    found += drift(root, pieces) if check else apply(root, pieces)
    return found


def main(argv: Sequence[str] | None = None) -> int:
    """Exit 0 when done (or nothing drifted, with --check), 1 when something drifted or
    failed."""
    p = argparse.ArgumentParser(
        prog="python docs/regen.py",
        description="Regenerate the numbers, the picture and the caption the docs quote "
                    "from runs of plan-mission and validate-mission on missions/example.yaml.")
    p.add_argument("--check", action="store_true",
                   help="only compare; list what drifted and exit 1 if anything did; write "
                        "nothing (needs no Chromium)")
    p.add_argument("--only", nargs="+", choices=PIECES, metavar="PIECE",
                   help=f"only these pieces, of: {', '.join(PIECES)}")
    p.add_argument("--screenshot", action="store_true",
                   help="take the picture again even when its numbers have not changed")
    p.add_argument("--root", type=Path, default=ROOT,
                   help="read (and write) the docs under this folder instead of the "
                        "repository's (for tests); the tools always run from the repository")
    args = p.parse_args(argv)
    only = set(args.only or PIECES)
    try:
        found = _regenerate(args.root.resolve(), only, args.check, args.screenshot)
    except RegenError as e:
        print(f"regen: {e}", file=sys.stderr)
        return 1
    if args.check:
        if found:
            print("drifted from what the tools print now:\n" +
                  "".join(f"  {f}\n" for f in found) + FIX)
            return 1
        print("the docs are up to date")
        return 0
    print("rewrote: " + ", ".join(found) if found else "nothing to change")
    return 0


if __name__ == "__main__":
    sys.exit(main())
