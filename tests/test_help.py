"""Every console script's --help: the example files it names exist, and its exit codes
include 130 (Ctrl-C). The commands are read from pyproject.toml, so a new one is covered."""

from __future__ import annotations

import importlib
import re
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]


def _help(entry: str, capsys: pytest.CaptureFixture[str]) -> str:
    module, func = entry.split(":")
    main = getattr(importlib.import_module(module), func)
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_names_only_missions_that_exist(name: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(SCRIPTS[name], capsys)
    assert text.startswith(f"usage: {name}")
    named = re.findall(r"missions/[\w.\-/]+", text)
    missing = [p for p in named if not (REPO / p).is_file()]
    assert not missing, f"{name} --help names {missing}; missions/ holds " \
        f"{sorted(p.name for p in (REPO / 'missions').iterdir())}"


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_lists_every_exit_code(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(SCRIPTS[name], capsys)
    codes = " ".join(text[text.index("exit codes:"):].split())
    for code in ("0", "1", "2", "130"):
        assert re.search(rf"\b{code} ", codes), (name, code)
    assert "130 interrupted (Ctrl-C" in codes


def test_the_examples_use_the_missions_that_exist(capsys: pytest.CaptureFixture[str]) -> None:
    """plan-mission and validate-mission start from a file in missions/."""
    for name in ("plan-mission", "validate-mission"):
        assert f"{name} missions/example.yaml" in _help(SCRIPTS[name], capsys)
