"""One set of conventions for every command (tbsym/commands/conventions.py), read off the parser
that `tbsym` builds, and the behaviour behind them on a tiny case: ``--json`` is the summary on
stdout and nothing else, ``-q`` silences the phase lines, ``compare --outputs`` takes names before
or after A B, ``report -o`` is a folder, ``modes -n``/``--count``/``--n`` are one option."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
from pathlib import Path

import pytest

from tbsym.cli import build_parser, main
from tbsym.commands.conventions import JSON_HELP

CASE_COMMANDS = ("run", "mc", "history", "modes", "ground-motion", "case")
JSON_COMMANDS = ("run", "mc", "history", "compare", "report", "modes", "case", "vehicle-modes")

TINY_CASE = (Path(__file__).parent / "data" / "tiny_train.toml").read_text(encoding="utf-8")


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {option: action for action in parser._actions for option in action.option_strings}


def positionals(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [action for action in parser._actions if not action.option_strings]


@pytest.mark.parametrize("name, parser", sorted(subcommands().items()))
def test_every_command_spells_out_quiet_json_and_case_one_way(name, parser):
    spelled = options(parser)
    out = spelled.get("--out")
    if out is not None:  # a folder everywhere, always -o/--out DIR, and such a command can be quiet
        assert out.option_strings == ["-o", "--out"] and out.metavar == "DIR" and out.dest == "out"
        assert spelled["-q"] is spelled["--quiet"], f"{name}: -o without -q/--quiet"
    assert "-o" not in spelled or spelled["-o"] is out
    if "--quiet" in spelled:
        assert spelled["--quiet"].option_strings == ["-q", "--quiet"]
    if name in JSON_COMMANDS:
        assert spelled["--json"].help.startswith(JSON_HELP), name
    else:
        assert "--json" not in spelled or spelled["--json"].help.startswith(JSON_HELP), name
    if name in CASE_COMMANDS:
        first = positionals(parser)[0]
        assert (first.dest, first.metavar, first.nargs, first.default) == ("case", "CASE", "?", None), name
    for action in parser._actions:
        # every option name is lower-case words joined by hyphens (no --n_modes, no --outDir)
        assert all(option == option.lower() and "_" not in option for option in action.option_strings), name


def test_the_commands_that_write_a_folder_are_the_documented_ones():
    writers = {name for name, parser in subcommands().items() if "--out" in options(parser)}
    assert {"run", "mc", "history", "ground-motion", "sweep", "compare", "report"} <= writers


def test_modes_count_has_one_destination_under_three_spellings():
    parser = subcommands()["modes"]
    spelled = options(parser)
    assert spelled["-n"] is spelled["--count"] is spelled["--n"]
    for spelling in ("-n", "--count", "--n"):
        assert parser.parse_args([spelling, "7"]).n_modes == "7"


def test_modes_json_is_the_same_under_each_spelling_and_counts_the_modes(capsys):
    documents = []
    for spelling in ("-n", "--count", "--n"):
        assert main(["modes", spelling, "4", "--json"]) == 0
        documents.append(json.loads(capsys.readouterr().out))
    assert documents[0] == documents[1] == documents[2]
    omegas = [mode["omega"] for mode in documents[0]["modes"]]
    assert len(omegas) == 4 and omegas == sorted(omegas)
    assert omegas[0] == pytest.approx(11.42, abs=0.01)  # the paper's bridge, 1st vertical (README)
    for mode in documents[0]["modes"]:
        assert mode["hz"] == pytest.approx(mode["omega"] / (2 * math.pi), rel=1e-12)
    assert main(["modes", "--count", "0"]) == 2
    assert "--count = '0'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """The tiny case through `tbsym run` three times: as it is ("plain"), ``-q --no-assess``
    ("quiet"), and with ``assessment.enabled = false`` in the file but ``--assess --json``
    ("json"); the exit code and the two streams of each (captured by hand: capsys is per test)."""
    root = tmp_path_factory.mktemp("conventions")
    case = root / "tiny.toml"
    case.write_text(TINY_CASE, encoding="utf-8")
    off = root / "off.toml"
    off.write_text(TINY_CASE.replace("vehicles = []", "enabled = false"), encoding="utf-8")
    streams = {}

    class Terminal(io.StringIO):  # progress shows on a terminal only
        def isatty(self):
            return True

    for label, argv in (("plain", [str(case)]), ("quiet", [str(case), "-q", "--no-assess"]),
                        ("json", [str(off), "--assess", "--json"])):
        out, err = io.StringIO(), Terminal()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["run", *argv, "-o", str(root / label)])
        streams[label] = (code, out.getvalue(), err.getvalue())
    return root, streams


def test_run_json_is_the_summary_alone_on_stdout_and_matches_the_files(tiny_runs):
    root, streams = tiny_runs
    code, out, err = streams["json"]
    assert code == 0
    document = json.loads(out)  # stdout holds the JSON and nothing else
    written = json.loads((root / "json" / "summary.json").read_text(encoding="utf-8"))
    assert document["outputs"] == written["outputs"]
    assert document["directory"] == str(root / "json")
    assert document["assessment"] == json.loads((root / "json" / "assessment.json").read_text(encoding="utf-8"))
    loco = document["outputs"]["locomotive.lateral_acceleration"]
    assert loco["unit"] == "m/s^2" and 0 < loco["max_sd"] and 0 <= loco["t_max"] <= 0.2 + 1e-9
    # the combined variance is the sum of the sources' (independent), so its SD bounds each source's
    assert loco["max_sd"] >= max(loco["max_sd_by_source"].values()) * (1 - 1e-6)
    assert f"wrote {root / 'json'}" in err


def test_every_long_phase_has_a_line_on_stderr_and_quiet_silences_them(tiny_runs):
    root, streams = tiny_runs
    code, out, err = streams["plain"]
    assert code == 0
    for phase in ("building the model …", "PEM: ", "assessing running safety and ride comfort …",
                  "drawing figures…", "writing results.nc …"):  # figures: the figures module's notice
        assert f"tbsym run: {phase}" in err, phase
    assert out.splitlines()[-1] == f"wrote {root / 'plain'}" and "locomotive.lateral_acceleration" in out
    code, out, err = streams["quiet"]
    assert code == 0 and "tbsym run:" not in err and out == f"wrote {root / 'quiet'}\n"


def test_progress_lines_stay_off_a_redirected_stderr(tmp_path, capsys):
    """A captured (not a terminal) stderr gets no phase line: a bad input found only once the
    model is built, an irregularity profile that misses the route, is still one line there."""
    case = tmp_path / "tiny.toml"
    case.write_text(TINY_CASE, encoding="utf-8")
    profile = tmp_path / "bridge_only.csv"  # the train starts 50 m before the bridge (lead_in)
    profile.write_text("x,ry,rtheta,rz\n" + "".join(f"{x},0,0,0\n" for x in range(0, 400, 10)), encoding="utf-8")
    assert main(["history", str(case), "--irregularity", str(profile), "-o", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "bridge_only.csv" in captured.err and captured.out == ""
    assert not (tmp_path / "out").exists()


def test_the_assessment_follows_the_case_key_unless_a_switch_overrides_it(tiny_runs):
    root, streams = tiny_runs
    assert all(code == 0 for code, _, _ in streams.values())
    assert (root / "plain" / "assessment.json").is_file()  # the case's default: assessed
    assert not (root / "quiet" / "assessment.json").exists()  # --no-assess
    # assessment.enabled = false in the file, --assess on the command line: assessed, with the
    # default vehicle 1 whose 24 wheel forces (8 wheels × P, Q, Q − c·P) join the outputs
    assert (root / "json" / "assessment.json").is_file()
    document = json.loads(streams["json"][1])
    assert sum(".w" in name for name in document["outputs"]) == 24
    plain = json.loads((root / "plain" / "summary.json").read_text(encoding="utf-8"))
    assert set(plain["outputs"]) == set(json.loads((root / "quiet" / "summary.json").read_text())["outputs"])


def test_compare_takes_outputs_before_or_after_the_two_directories(tiny_runs, capsys):
    root, _ = tiny_runs
    a, b = str(root / "plain"), str(root / "quiet")
    name = "locomotive.lateral_acceleration"
    orders = ([a, b, "--outputs", name], ["--outputs", name, a, b], [a, "--outputs", name, b],
              ["--outputs", f"{name},bridge_midpoint.vertical_displacement", a, b])
    documents = []
    for argv in orders:
        assert main(["compare", *argv, "--json"]) == 0, argv
        documents.append(json.loads(capsys.readouterr().out))
    for document in documents[:3]:
        assert list(document["outputs"]) == [name]
        # the same case run twice: the same numbers
        assert document["outputs"][name]["curve_difference"] == pytest.approx(0.0, abs=1e-12)
    assert list(documents[3]["outputs"]) == [name, "bridge_midpoint.vertical_displacement"]
    assert main(["compare", a, "--outputs", name]) == 2
    assert "expected two" in capsys.readouterr().err


def test_report_out_is_a_folder(tmp_path, capsys):
    afile = tmp_path / "report.md"
    afile.write_text("not a folder\n", encoding="utf-8")
    assert main(["report", str(tmp_path), "-o", str(afile)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "expected a folder" in error and afile.read_text() == "not a folder\n"


def test_the_sweep_table_leaves_out_exactly_the_assessment_wheel_forces():
    from tbsym.commands.sweep import WHEEL_FORCE_KINDS
    from tbsym.solve.model.assessment_spec import CONTACT_KINDS, contact_output_name

    assert WHEEL_FORCE_KINDS == tuple(f".{kind}" for kind in CONTACT_KINDS)
    assert contact_output_name(0, "w11L", CONTACT_KINDS[0]).endswith(WHEEL_FORCE_KINDS)
    assert not any(name.endswith(WHEEL_FORCE_KINDS) for name in
                   ("locomotive.lateral_acceleration", "bridge_midpoint.vertical_displacement"))


def test_the_command_leaves_with_its_exit_code_its_whole_output_and_its_exit_handlers_run(tmp_path):
    # `python -m tbsym` ends as the installed `tbsym` does (cli.console_main): no interpreter
    # teardown, but the exit code, every line on a pipe and the registered exit handlers kept
    import subprocess
    import sys

    marker = tmp_path / "exit handler ran"
    program = ("import atexit, pathlib, runpy, sys; "
               f"atexit.register(pathlib.Path({str(marker)!r}).touch); "
               "sys.argv = ['tbsym'] + sys.argv[1:]; runpy.run_module('tbsym', run_name='__main__')")
    done = subprocess.run([sys.executable, "-c", program, "case", "--json"], capture_output=True, text=True,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["case"]["name"] == "sect61"  # the whole summary, flushed before the exit
    assert marker.exists()
    bad = subprocess.run([sys.executable, "-m", "tbsym", "case", str(tmp_path / "missing.toml")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "missing.toml" in bad.stderr and "Traceback" not in bad.stderr
