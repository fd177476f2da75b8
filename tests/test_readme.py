"""The README's examples run: its Python block, and every command of its "Your own scan" table
names a real command and option of the command line (the table is what a new user copies)."""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from deburr_lab.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _section(title):
    start = README.index(f"## {title}")
    end = README.find("\n## ", start + 1)
    return README[start:end]


def test_the_python_example_runs(monkeypatch, capsys):
    block = re.search(r"```python\n(.*?)```", _section("Your own scan"), re.S).group(1)
    monkeypatch.chdir(ROOT)
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "profiles," in out and "burrs" in out


def _table_commands():
    cmds = re.findall(r"`(deburr-lab [^`]+)`", _section("Your own scan"))
    assert len(cmds) >= 7, cmds
    return cmds


@pytest.mark.parametrize("command", _table_commands())
def test_every_command_in_the_readme_parses(command):
    # the parser accepts the command as written: no renamed command or option slipped by
    words = shlex.split(command.split(" (")[0])[1:]
    if words[0] not in {"profile", "scan", "report", "inspect", "batch", "export"}:
        pytest.fail(f"unknown command in the README: {command}")
    build_parser().parse_args(words)
