"""`tbsym compare`: both readings against results whose differences are known by construction,
and the errors for results that cannot be compared."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import pytest

from tbsym.commands import compare as compare_command
from tbsym.errors import InputError
from tbsym.solve.io.compare import (
    CURVE_READING,
    MAXIMA_READING,
    compare_datasets,
    compare_directories,
)
from tbsym.solve.io.results import RandomResponse, to_dataset, write_results

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SOURCES = ("earthquake", "irregularity")
OUTPUTS = (
    "locomotive.lateral_acceleration",
    "locomotive.vertical_acceleration",
    "bridge_midpoint.lateral_displacement",
)
UNITS = ("m/s^2", "m/s^2", "m")
# Per output, the factor by which the scaled copy's SD exceeds the reference's.
SD_FACTORS = np.array([1.25, 0.9, 1.05])


def response(
    time=None, variance=None, outputs=OUTPUTS, units=UNITS, sources=SOURCES, method="pem"
) -> RandomResponse:
    time = np.linspace(0.0, 8.0, 161) if time is None else time
    if variance is None:
        centres = np.array([[2.0, 3.5, 5.0], [4.0, 6.0, 3.0]])[: len(sources), : len(outputs), np.newaxis]
        heights = np.array([1.0, 0.4])[: len(sources), np.newaxis, np.newaxis]  # one clear peak each
        variance = 0.05 + heights * np.exp(-(((time - centres) / 1.0) ** 2))
    return RandomResponse(
        time=time, sources=sources, outputs=outputs, units=units, variance=variance,
        mean=np.zeros((len(outputs), time.size)), method=method,
    )


def write_dataset_only(result: RandomResponse, directory):
    """results.nc without the figures, for the error cases (faster than write_results)."""
    directory.mkdir(parents=True)
    to_dataset(result).to_netcdf(directory / "results.nc", engine="scipy")
    return directory


@pytest.fixture(scope="module")
def directories(tmp_path_factory):
    root = tmp_path_factory.mktemp("compare")
    reference = response()
    scaled = response(variance=reference.variance * SD_FACTORS[np.newaxis, :, np.newaxis] ** 2)
    write_results(reference, root / "reference")
    write_results(scaled, root / "scaled")
    return root / "reference", root / "scaled", reference


def run_cli(argv: list[str]) -> int:
    """`tbsym compare ARGV` through the CLI once the lead registers it, else through the module
    with the CLI's error handling."""
    from tbsym import cli

    if "compare" in cli.COMMANDS:
        return cli.main(["compare", *argv])
    parser = argparse.ArgumentParser(prog="tbsym compare")
    compare_command.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return compare_command.run(args)
    except InputError as error:
        print(f"tbsym compare: error: {error}", file=sys.stderr)
        return 2


def test_a_result_against_itself_differs_by_nothing(directories):
    reference, _, _ = directories
    comparison, _, _ = compare_directories(reference, reference)
    assert [row.output for row in comparison.rows] == list(OUTPUTS)
    for row in comparison.rows:
        assert row.curve_difference == 0.0 and row.maxima_difference == 0.0
    assert comparison.notes == ()


def test_a_scaled_copy_gives_the_scale_factor_in_both_readings(directories):
    reference, scaled, _ = directories
    comparison, _, _ = compare_directories(scaled, reference)
    for row, factor in zip(comparison.rows, SD_FACTORS):
        assert row.curve_difference == pytest.approx(abs(factor - 1.0), rel=1e-12)
        assert row.maxima_difference == pytest.approx(factor - 1.0, rel=1e-12)
        assert row.t_max_a == row.t_max_b
    # B is the reference: swapping the roles divides by the other maximum.
    swapped, _, _ = compare_directories(reference, scaled)
    for row, factor in zip(swapped.rows, SD_FACTORS):
        assert row.maxima_difference == pytest.approx(1.0 / factor - 1.0, rel=1e-12)
        assert row.curve_difference == pytest.approx(abs(factor - 1.0) / factor, rel=1e-12)


def test_the_two_readings_differ_when_the_curves_differ_away_from_the_peak():
    time = np.linspace(0.0, 8.0, 161)  # contains t = 2 s and t = 6 s
    peak = np.exp(-(((time - 2.0) / 0.5) ** 2))
    late = np.exp(-(((time - 6.0) / 0.5) ** 2))  # ≈ 1e-28 at the peak and vice versa
    one = dict(outputs=OUTPUTS[:1], units=UNITS[:1], sources=SOURCES[:1])
    b = to_dataset(response(time=time, variance=(peak**2)[np.newaxis, np.newaxis], **one))
    a = to_dataset(response(time=time, variance=((peak + 0.2 * late) ** 2)[np.newaxis, np.newaxis], **one))
    (row,) = compare_datasets(a, b).rows
    assert row.curve_difference == pytest.approx(0.2, rel=1e-12)
    assert row.maxima_difference == pytest.approx(0.0, abs=1e-12)


def test_command_prints_the_table_and_writes_json_and_png(directories, tmp_path, capsys):
    reference, scaled, _ = directories
    out = tmp_path / "comparison"
    assert run_cli([str(scaled), str(reference), "--out", str(out), "--outputs", OUTPUTS[2], OUTPUTS[0]]) == 0
    printed = capsys.readouterr().out
    assert CURVE_READING in printed and MAXIMA_READING in printed
    assert f"{100 * (SD_FACTORS[0] - 1):.2f} %" in printed

    document = json.loads((out / "compare.json").read_text(encoding="utf-8"))
    assert document["reference"] == "b"
    assert document["readings"]["curve_difference"] == CURVE_READING
    assert document["readings"]["maxima_difference"] == MAXIMA_READING
    assert list(document["outputs"]) == [OUTPUTS[2], OUTPUTS[0]]
    entry = document["outputs"][OUTPUTS[2]]
    assert entry["maxima_difference"] == pytest.approx(SD_FACTORS[2] - 1.0, rel=1e-12)
    assert entry["unit"] == "m"
    assert (out / "compare.png").read_bytes().startswith(PNG_SIGNATURE)
    assert sorted(path.name for path in out.iterdir()) == ["compare.json", "compare.png"]


def test_one_source_can_be_compared_and_a_missing_one_is_named(directories):
    reference, scaled, _ = directories
    comparison, _, _ = compare_directories(scaled, reference, source="earthquake")
    assert comparison.rows[1].maxima_difference == pytest.approx(SD_FACTORS[1] - 1.0, rel=1e-12)
    with pytest.raises(InputError, match="--source 'wind': not a source of A"):
        compare_directories(scaled, reference, source="wind")


def test_mismatched_time_lengths_are_a_one_line_error_naming_both(tmp_path, capsys):
    a = write_dataset_only(response(time=np.linspace(0.0, 8.0, 161)), tmp_path / "a")
    b = write_dataset_only(response(time=np.linspace(0.0, 8.0, 81)), tmp_path / "b")
    with pytest.raises(InputError) as caught:
        compare_directories(a, b)
    message = str(caught.value)
    assert "\n" not in message
    assert "time axes differ" in message and "161 steps" in message and "81 steps" in message
    assert run_cli([str(a), str(b)]) == 2
    error_output = capsys.readouterr().err
    assert error_output.count("\n") == 1 and "161 steps" in error_output


def test_mismatched_time_values_name_the_step_and_small_jitter_is_accepted(tmp_path):
    time = np.linspace(0.0, 8.0, 161)
    shifted = time.copy()
    shifted[40:] += 1e-3
    a = write_dataset_only(response(time=shifted), tmp_path / "a")
    b = write_dataset_only(response(time=time), tmp_path / "b")
    with pytest.raises(InputError, match=r"time axes differ at step 40 of 161: A .* t = 2\.001 s, B .* t = 2 s"):
        compare_directories(a, b)
    same_values = response(time=time).variance
    jittered = write_dataset_only(response(time=time + 1e-12, variance=same_values), tmp_path / "jittered")
    comparison, _, _ = compare_directories(jittered, b)
    assert all(row.curve_difference == 0.0 for row in comparison.rows)


def test_outputs_that_cannot_be_compared_are_named(tmp_path):
    a = write_dataset_only(response(), tmp_path / "a")
    other = (
        "passenger.lateral_acceleration",
        "passenger.vertical_acceleration",
        "bridge_midpoint.vertical_displacement",
    )
    b = write_dataset_only(response(outputs=other), tmp_path / "b")
    with pytest.raises(InputError, match="no common outputs: A .*locomotive.lateral_acceleration.*; B .*passenger"):
        compare_directories(a, b)
    with pytest.raises(InputError, match="--outputs bridge_midpoint.vertical_displacement: not an output of A"):
        compare_directories(a, b, outputs=["bridge_midpoint.vertical_displacement"])

    metres = write_dataset_only(response(units=("m/s^2", "m", "m")), tmp_path / "metres")
    with pytest.raises(InputError, match="'locomotive.vertical_acceleration': unit 'm/s\\^2' in A .* but 'm' in B"):
        compare_directories(a, metres)


def test_a_directory_without_results_is_an_error(tmp_path, directories):
    reference, _, _ = directories
    with pytest.raises(InputError, match="no results.nc"):
        compare_directories(tmp_path, reference)


def test_partly_overlapping_outputs_and_sources_are_noted():
    full = to_dataset(response())
    fewer = to_dataset(response(outputs=OUTPUTS[:2], units=UNITS[:2], sources=SOURCES[:1]))
    comparison = compare_datasets(full, fewer)
    assert [row.output for row in comparison.rows] == list(OUTPUTS[:2])
    assert any(OUTPUTS[2] in note for note in comparison.notes)
    assert any("the sources differ" in note for note in comparison.notes)
