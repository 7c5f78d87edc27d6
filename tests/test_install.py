"""A plain (not editable) install works away from the repository: the wheel ships aircraft/.

The slow test builds the wheel from a copy of the sources, installs it into a fresh
virtual environment without its dependencies (a .pth file lends it this environment's,
so nothing is downloaded but the build backend), and flies the check from another
directory. The fast one keeps pyproject.toml's explicit package list complete.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package_and_airframe_directory() -> None:
    """The list is explicit (aircraft/ is mapped to planner.aircraft, which `find` cannot
    do): a sub-package or airframe directory missing from it would be missing from the
    wheel, and only from the wheel."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert cfg["package-dir"] == {"planner.aircraft": "aircraft"}
    on_disk = {".".join(p.parent.relative_to(REPO).parts)
               for p in (REPO / "planner").rglob("__init__.py")}
    airframes = {".".join(("planner", *d.relative_to(REPO).parts))
                 for d in [REPO / "aircraft", *(REPO / "aircraft").rglob("*")]
                 if d.is_dir() and d.name != "__pycache__"}
    assert sorted(cfg["packages"]) == sorted(on_disk | airframes)
    assert cfg["package-data"]["planner.aircraft"] == ["**/*.xml"]


def _copy_sources(dest: Path) -> Path:
    """What the wheel is built from, without caches (numba's, Python's) or builds."""
    dest.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc", "*.pyc")
    for name in ("planner", "aircraft"):
        shutil.copytree(REPO / name, dest / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, dest / name)
    return dest


def _run(args: list[str | Path], cwd: Path, env: dict[str, str] | None = None,
         timeout_s: float = 900) -> subprocess.CompletedProcess[str]:
    r = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=timeout_s)
    assert r.returncode == 0, f"{args}: exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    return r


@pytest.mark.slow
def test_wheel_installed_elsewhere_flies_the_check(tmp_path: Path) -> None:
    src = _copy_sources(tmp_path / "src")
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", dist, src], tmp_path)
    (wheel,) = dist.glob("uav_mission_planner-*.whl")

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], tmp_path)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps",
          "--no-index", wheel], tmp_path)
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp_path).stdout.strip())
    # the dependencies: this environment's, after the venv's own (which has planner)
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "zz-test-dependencies.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))

    run = tmp_path / "elsewhere"
    run.mkdir()
    shutil.copy2(REPO / "missions" / "example.yaml", run / "example.yaml")
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PLANNER_AIRCRAFT_DIR")}
    where = _run([python, "-c", "import planner, planner.flight as f; "
                  "print(planner.__file__); print(f.aircraft_dir())"], run, env).stdout.split()
    assert where == [str(site / "planner" / "__init__.py"), str(site / "planner" / "aircraft")]

    bin_dir = venv / "bin"
    _run([bin_dir / "validate-mission", "example.yaml", "-o", "r.html", "-q"], run, env)
    assert (run / "r.html").is_file() and (run / "r.json").is_file()
    _run([bin_dir / "plan-mission", "example.yaml", "-o", "m.plan", "-q", "--within-envelope"],
         run, env)
    assert (run / "m.plan").is_file() and (run / "m.summary.json").is_file()
    assert not (site / "aircraft").exists()  # nothing at the top of site-packages
