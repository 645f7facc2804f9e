"""The README as a newcomer uses it: its first lines are the two set-up commands, every command in
its shell blocks parses, and its Python example runs (on a tiny case in place of
examples/quick.toml) and writes and reads back what it says."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shlex
from pathlib import Path

import pytest

from tbsym.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")

# the shared tiny case with the assessment's defaults (the README's example reads assessment.json)
TINY_CASE = (ROOT / "tests" / "data" / "tiny_train.toml").read_text(encoding="utf-8").replace(
    "[assessment]\nvehicles = []\n", "")
assert "[assessment]" not in TINY_CASE


def blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def test_the_first_lines_are_the_two_set_up_commands_in_a_virtual_environment():
    first = README.split("\n", 2)[2]
    assert first.startswith("```bash\n")
    commands = blocks("bash")[0].strip().splitlines()
    assert len(commands) == 2
    venv = "python -m venv .venv && . .venv/bin/activate && pip install -e "
    assert all(command.startswith(venv) for command in commands)
    assert commands[0].endswith("&& tbsym run -o results/sect61")
    assert commands[1] == venv + "'.[test]' && python -m pytest"
    assert "Python ≥ 3.11" in README
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert 'requires-python = ">=3.11"' in pyproject


def test_every_command_in_the_text_parses():
    """The shell blocks' commands and every inline `tbsym …` written out in full (no [optional]
    parts or … placeholders): the conventions the README teaches are the parser's."""
    parser = build_parser()
    inline = re.findall(r"`(tbsym [^`]+)`", " ".join(README.split()))  # spans may wrap lines
    lines = [line for block in blocks("bash") for command in block.splitlines() for line in command.split("&&")]
    lines += [part for span in inline for part in span.split("&&")]
    commands = [line.strip() for line in lines
                if line.strip().startswith("tbsym ") and not re.search(r"[\[…|]", line)
                and len(line.split()) > 2]  # `tbsym history` alone names the command in the prose
    assert len(commands) >= 10
    for command in commands:
        with contextlib.redirect_stderr(io.StringIO()) as error:
            try:
                parser.parse_args(shlex.split(command)[1:])
            except SystemExit:
                pytest.fail(f"README: `{command}`: {error.getvalue().strip()}")


def test_one_text_for_the_distributed_install():
    hint = "pip install -e '.[distributed]'"
    assert hint in README and "tbsym[distributed]" not in README
    source = (ROOT / "tbsym" / "solve" / "study" / "sweep_execution.py").read_text(encoding="utf-8")
    assert hint in source and "tbsym[distributed]" not in source


def test_the_python_example_runs_and_reads_its_results_back(tmp_path, monkeypatch):
    (code,) = [block for block in blocks("python") if "write_assessed_results" in block]
    assert "read_results" in code and "examples/quick.toml" in code
    (tmp_path / "examples").mkdir()
    (tmp_path / "examples" / "quick.toml").write_text(TINY_CASE, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    for folder in ("quick", "quick_again"):
        assert (tmp_path / "results" / folder / "results.nc").is_file(), folder
        assert (tmp_path / "results" / folder / "assessment.json").is_file(), folder
    summary = json.loads((tmp_path / "results" / "quick" / "summary.json").read_text(encoding="utf-8"))
    row = summary["outputs"]["locomotive.lateral_acceleration"]
    lines = printed.getvalue().splitlines()
    assert lines[0] == f"max SD {row['max_sd']:.3g} m/s² at t = {row['t_max']:.2f} s"
    safety = json.loads((tmp_path / "results" / "quick" / "assessment.json").read_text(encoding="utf-8"))
    assert lines[1] == f"P(Q/P > 0.8 during the run): {safety['train']['p_derailment']['max_over_wheels']}"
    # the same case computed twice and written by write_assessed_results: the same numbers
    again = json.loads((tmp_path / "results" / "quick_again" / "summary.json").read_text(encoding="utf-8"))
    assert again["outputs"]["locomotive.lateral_acceleration"]["max_sd"] == pytest.approx(row["max_sd"], rel=1e-6)
    table = printed.getvalue().split("\n", 2)[2]  # the comparison of the two: no difference
    assert "locomotive.lateral_acceleration" in table and "0.00 %" in table
