"""Compare the SD curves of two results, B being the reference (``tbsym compare A B``).

Two readings of "the difference between two SD curves", both reported for every output:

- curve difference ``max_t |a(t) − b(t)| / max_t b(t)``: the largest deviation over the record
  relative to the reference's peak (the reading of docs/paper.md §1, used for Sect. 6.1's PEM against
  Monte Carlo);
- maxima difference ``max_t a / max_t b − 1``: signed, the relative change of the peak SD (the
  reading of docs/paper.md §4, found to match the paper's Sect. 6.2 wave-passage table).

Both are fractions (0.107 = 10.7 %). The two results must share their time axis; their frequency
grids may differ (a grid-convergence check compares exactly that).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.io.figure_style import is_wheel_force

if TYPE_CHECKING:
    import xarray

COMBINED = "combined"
CURVE_READING = "max_t |a(t) - b(t)| / max_t b(t)"
MAXIMA_READING = "max_t a(t) / max_t b(t) - 1"
# Two time axes are the same when every pair of times agrees to this fraction of the smallest step.
TIME_TOLERANCE_STEP_FRACTION = 1e-6
COMPARE_JSON = "compare.json"
COMPARE_FIGURE = "compare.png"
_LISTED_NAMES = 8


@dataclass(frozen=True)
class OutputComparison:
    """One output: the peak SD (unit) of A and B and its time (s), and both readings
    (fractions; ``None`` when B's SD is zero throughout and A's is not)."""

    output: str
    unit: str
    max_sd_a: float
    t_max_a: float
    max_sd_b: float
    t_max_b: float
    curve_difference: float | None
    maxima_difference: float | None


@dataclass(frozen=True)
class Comparison:
    """The comparison of result A against the reference B for one source (default "combined")."""

    label_a: str
    label_b: str
    description_a: str
    description_b: str
    source: str
    rows: tuple[OutputComparison, ...]
    notes: tuple[str, ...]

    def to_json(self) -> dict:
        """The content of ``compare.json``."""
        return {
            "a": self.label_a,
            "b": self.label_b,
            "a_description": self.description_a,
            "b_description": self.description_b,
            "reference": "b",
            "source": self.source,
            "readings": {
                "curve_difference": CURVE_READING,
                "maxima_difference": MAXIMA_READING,
                "values": "fractions (0.107 = 10.7 %); null when B's SD is zero throughout and A's is not",
            },
            "units": {"max_sd_a": "the output's unit", "max_sd_b": "the output's unit", "t_max_a": "s", "t_max_b": "s"},
            "outputs": {
                row.output: {key: value for key, value in asdict(row).items() if key != "output"} for row in self.rows
            },
            "notes": list(self.notes),
        }

    def table(self) -> str:
        """The terminal table: one line per output, both readings in %, B the reference."""
        lines = [
            f"A: {self.label_a} ({self.description_a})",
            f"B: {self.label_b} ({self.description_b}), the reference",
            f"source: {self.source}",
            f"curve diff = {CURVE_READING};  maxima diff = {MAXIMA_READING}",
        ]
        width = max(len("output"), *(len(row.output) for row in self.rows))
        unit_width = max(len("unit"), *(len(row.unit) for row in self.rows))
        header = (
            f"{'output':<{width}}  {'unit':<{unit_width}}  {'max SD A':>10}  {'t A (s)':>8}  "
            f"{'max SD B':>10}  {'t B (s)':>8}  {'curve diff':>10}  {'maxima diff':>11}"
        )
        lines += ["", header, "-" * len(header)]
        for row in self.rows:
            lines.append(
                f"{row.output:<{width}}  {row.unit:<{unit_width}}  {row.max_sd_a:>10.4g}  {row.t_max_a:>8.3f}  "
                f"{row.max_sd_b:>10.4g}  {row.t_max_b:>8.3f}  {_percent(row.curve_difference, False):>10}  "
                f"{_percent(row.maxima_difference, True):>11}"
            )
        lines += [f"note: {note}" for note in self.notes]
        return "\n".join(lines)


def _percent(value: float | None, signed: bool) -> str:
    if value is None:
        return "inf"
    return f"{100.0 * value:+.2f} %" if signed else f"{100.0 * value:.2f} %"


def check_time_axes(time_a: np.ndarray, time_b: np.ndarray, label_a: str = "A", label_b: str = "B") -> None:
    """InputError saying how the time axes (s) differ unless they have the same length and agree
    within :data:`TIME_TOLERANCE_STEP_FRACTION` of the smallest time step."""
    time_a, time_b = np.asarray(time_a, dtype=float), np.asarray(time_b, dtype=float)
    if time_a.size != time_b.size:
        raise InputError(
            f"time axes differ: A ({label_a}) has {time_a.size} steps over [{time_a[0]:.6g}, {time_a[-1]:.6g}] s, "
            f"B ({label_b}) has {time_b.size} steps over [{time_b[0]:.6g}, {time_b[-1]:.6g}] s"
        )
    # A single time has no step to measure against: take 1 s.
    smallest_step = float(np.min(np.diff(time_b))) if time_b.size > 1 else 1.0
    tolerance = TIME_TOLERANCE_STEP_FRACTION * smallest_step
    deviation = np.abs(time_a - time_b)
    if np.any(deviation > tolerance):
        step = int(np.argmax(deviation > tolerance))
        raise InputError(
            f"time axes differ at step {step} of {time_a.size}: A ({label_a}) t = {time_a[step]:.9g} s, "
            f"B ({label_b}) t = {time_b[step]:.9g} s (tolerance {tolerance:.3g} s)"
        )


def compare_datasets(
    a: "xarray.Dataset",
    b: "xarray.Dataset",
    outputs: Sequence[str] | None = None,
    source: str = COMBINED,
    label_a: str = "A",
    label_b: str = "B",
) -> Comparison:
    """Compare the SD curves of ``source`` in result A against the reference B for ``outputs``
    (default every output both have, in A's order). InputError naming what differs: time axes,
    no common output, an output or source missing from either, an output's unit."""
    check_time_axes(a["time"].values, b["time"].values, label_a, label_b)
    outputs_a, outputs_b = _names(a, "output"), _names(b, "output")
    notes = []
    if outputs is None:
        outputs = [name for name in outputs_a if name in outputs_b]
        if not outputs:
            raise InputError(
                f"no common outputs: A ({label_a}) has {_listing(outputs_a)}; B ({label_b}) has {_listing(outputs_b)}"
            )
        only = [name for name in outputs_a if name not in outputs_b]
        only += [name for name in outputs_b if name not in outputs_a]
        if only:
            notes.append(f"not in both, left out: {_listing(only)}")
    else:
        outputs = list(dict.fromkeys(outputs))
        for present, label, letter in ((outputs_a, label_a, "A"), (outputs_b, label_b, "B")):
            missing = [name for name in outputs if name not in present]
            if missing:
                raise InputError(
                    f"--outputs {_listing(missing)}: not an output of {letter} ({label}); it has {_listing(present)}"
                )
    for dataset, label, letter in ((a, label_a, "A"), (b, label_b, "B")):
        present = _names(dataset, "source")
        if source not in present:
            raise InputError(f"--source {source!r}: not a source of {letter} ({label}); it has {_listing(present)}")
    sources_a = [name for name in _names(a, "source") if name != COMBINED]
    sources_b = [name for name in _names(b, "source") if name != COMBINED]
    if source == COMBINED and sorted(sources_a) != sorted(sources_b):
        notes.append(f"the sources differ: A has {_listing(sources_a)}, B has {_listing(sources_b)}")

    rows = []
    for output in outputs:
        unit_a, unit_b = str(a["unit"].sel(output=output).values), str(b["unit"].sel(output=output).values)
        if unit_a != unit_b:
            raise InputError(f"output {output!r}: unit {unit_a!r} in A ({label_a}) but {unit_b!r} in B ({label_b})")
        rows.append(_compare_curves(a, b, output, source, unit_a))
    return Comparison(label_a, label_b, _describe(a), _describe(b), source, tuple(rows), tuple(notes))


def _compare_curves(a, b, output: str, source: str, unit: str) -> OutputComparison:
    time = b["time"].values
    curve_a = a["sd"].sel(source=source, output=output).values
    curve_b = b["sd"].sel(source=source, output=output).values
    peak_a, peak_b = int(np.argmax(curve_a)), int(np.argmax(curve_b))
    max_a, max_b = float(curve_a[peak_a]), float(curve_b[peak_b])
    largest_deviation = float(np.max(np.abs(curve_a - curve_b)))
    if max_b > 0.0:
        curve_difference, maxima_difference = largest_deviation / max_b, max_a / max_b - 1.0
    else:
        curve_difference = 0.0 if largest_deviation == 0.0 else None
        maxima_difference = 0.0 if max_a == 0.0 else None
    return OutputComparison(output, unit, max_a, float(time[peak_a]), max_b, float(time[peak_b]),
                            curve_difference, maxima_difference)


def compare_directories(
    directory_a, directory_b, outputs: Sequence[str] | None = None, source: str = COMBINED
) -> tuple[Comparison, "xarray.Dataset", "xarray.Dataset"]:
    """Read the results in the two directories and compare them (:func:`compare_datasets`);
    returns the comparison and both datasets."""
    from tbsym.solve.io.results import read_results

    a, b = read_results(directory_a), read_results(directory_b)
    comparison = compare_datasets(a, b, outputs, source, str(directory_a), str(directory_b))
    return comparison, a, b


def write_comparison(comparison: Comparison, a: "xarray.Dataset", b: "xarray.Dataset", directory,
                     figure_outputs: Sequence[str] | None = None) -> Path:
    """Write ``DIR/compare.json`` and ``DIR/compare.png`` (one panel per output: for a PEM and a
    Monte Carlo result the paper's Figs. 5–6, PEM curve, Monte Carlo markers and χ² band, with
    the curve difference; otherwise the SD curves of A and B overlaid), each to a temporary name
    first and renamed at the end. The figure shows ``figure_outputs`` (default every compared
    output but the wheel–rail forces, unless those are all; they stay in the table and the JSON).
    Creates ``DIR``."""
    from tbsym.solve.io import comparison_figure, figures

    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise InputError(f"--out {directory}: exists and is not a directory")
    partial: list[Path] = []
    try:
        directory.mkdir(parents=True, exist_ok=True)
        figure_path = _temporary(directory, COMPARE_FIGURE, partial)
        outputs = [row.output for row in comparison.rows]
        if figure_outputs is not None:
            outputs = [name for name in outputs if name in figure_outputs]
        else:
            outputs = [name for name in outputs if not is_wheel_force(name)] or outputs
        if comparison_figure.is_pem_and_monte_carlo(a, b):
            pem, monte_carlo = (a, b) if a.attrs.get("method") == "pem" else (b, a)
            notes = {row.output: f"curve difference {_percent(row.curve_difference, False)}" for row in comparison.rows}
            comparison_figure.plot_pem_against_monte_carlo(pem, monte_carlo, outputs, figure_path,
                                                           comparison.source, notes)
        else:
            figures.plot_sd([a, b], outputs, figure_path,
                            labels=[f"A: {comparison.description_a}", f"B: {comparison.description_b}"],
                            sources=(comparison.source,))
        json_path = _temporary(directory, COMPARE_JSON, partial)
        with open(json_path, "w", encoding="utf-8") as handle:
            json.dump(comparison.to_json(), handle, indent=1, ensure_ascii=False)
            handle.write("\n")
        os.replace(figure_path, directory / COMPARE_FIGURE)
        os.replace(json_path, directory / COMPARE_JSON)
        partial.clear()
    except OSError as error:
        raise InputError(f"--out {directory}: cannot write ({error.strerror or error})") from None
    finally:
        for path in partial:
            path.unlink(missing_ok=True)
    return directory


def _temporary(directory: Path, name: str, partial: list[Path]) -> Path:
    handle, path = tempfile.mkstemp(prefix=f".{name}.", suffix=".partial", dir=directory)
    os.close(handle)
    partial.append(Path(path))
    return Path(path)


def _names(dataset, dimension: str) -> list[str]:
    return [str(name) for name in dataset[dimension].values]


def _listing(names: Sequence[str]) -> str:
    shown = ", ".join(names[:_LISTED_NAMES])
    more = len(names) - _LISTED_NAMES
    return f"{shown}, … (+{more} more)" if more > 0 else (shown or "none")


def _describe(dataset) -> str:
    method = str(dataset.attrs.get("method", "unknown method"))
    if method == "monte_carlo":
        parts = ["Monte Carlo"]
        if "n_samples" in dataset.attrs:
            parts.append(f"{int(dataset.attrs['n_samples'])} samples")
        if "seed" in dataset.attrs:
            parts.append(f"seed {dataset.attrs['seed']}")
        return ", ".join(parts)
    return "PEM" if method == "pem" else method
