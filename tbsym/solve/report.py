"""``tbsym report DIR``: the toolkit's numbers beside every number and trend the paper prints in
Sects. 6.2–6.3 (``docs/paper.md``), as a Markdown page with the sweeps' figures.

``DIR`` holds the output directories of ``tbsym sweep`` (``DIR/sweep.nc`` and/or
``DIR/*/sweep.nc``). Each sweep serves the studies its axes allow, recognised by its axes and not
by its name:

- *wave-passage table* and Figs. 7–10: one varying axis ``excitation.earthquake.apparent_velocity``
  holding 600, 1800 and ∞ m/s (``wave_passage.toml``);
- Figs. 11–12: one varying apparent-velocity axis with ≥ 3 finite values (``wave_velocity.toml``);
- Fig. 13: the speed (``train.speed_kmh`` or ``train.speed``) against ``excitation.sources``
  (``train_speed.toml``);
- Fig. 14: the speed against the apparent velocity (``train_speed_velocity.toml``).

Every number in the report is computed from the sweep results; the only numbers written here
are the paper's printed values (the targets of docs/paper.md). A sweep whose cases are not the
paper's Sect. 6.2 configuration (``tbsym/data/cases/sect62.toml`` up to the swept fields — a
reduced test case, say) is marked **placeholder** with the fields that differ: its numbers show
the machinery, not the paper's model. Studies with no sweep are listed with the command that
computes them.

A table entry of a deck acceleration that differs carries, beside the readings it depends on, the
stationary bridge-alone estimate of :mod:`tbsym.solve.wave_passage_check` for the sweep's base case
(bridge and earthquake; about a second), its range over the readings of docs/model.md (Rayleigh β ×0.5…×2,
ωf/ωg 0.1…0.2, the printed β taken literally) and whether any of them reaches the paper's value.

Verdict rules (the paper's words made testable; stated in the report beside each verdict):

- table entries match when the toolkit's value is within ±10 percentage points of the printed one;
- a PSD peak is a local maximum of at least 5 % of the curve's largest value; a peak is "at" a
  frequency when within 3 % of it (the locomotive's 3.6 rad/s: within 0.3 rad/s);
- "grows gradually" / "grows": no decrease between neighbouring axis values larger than 1 % of
  the curve's maximum; "almost monotonically": Spearman rank correlation ≥ 0.7 with the axis;
- "varies strongly" against "barely varies": the relative range (max − min)/max over the speeds
  of the earthquake-only curve is below 0.3 times that of the irregularity and 'both' curves;
  "alike": their Pearson correlation over the speeds is ≥ 0.9;
- "grows quickly": the largest value is ≥ 1.5 times the smallest; "little": less than the
  passenger's ratio.
"""

from __future__ import annotations

import functools
import json
import math
import os
import tomllib
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.files import staged_file
from tbsym.solve.sweep import COMBINED, FIGURES_SUBDIR, SWEEP_FILE, sweep_axes, varying_axes

if TYPE_CHECKING:
    import xarray

REPORT_FILE = "report.md"
VE_PATH = "excitation.earthquake.apparent_velocity"
SPEED_PATHS = ("train.speed_kmh", "train.speed")
SOURCES_PATH = "excitation.sources"
PAPER_CASE = Path(__file__).resolve().parents[1] / "data" / "cases" / "sect62.toml"

LOCOMOTIVE_LATERAL = "locomotive.lateral_acceleration"
LOCOMOTIVE_VERTICAL = "locomotive.vertical_acceleration"
PASSENGER_LATERAL = "passenger.lateral_acceleration"
PASSENGER_VERTICAL = "passenger.vertical_acceleration"
BRIDGE_LATERAL = "bridge_midpoint.lateral_acceleration"
BRIDGE_VERTICAL = "bridge_midpoint.vertical_acceleration"

# The paper's printed values (docs/paper.md §4). Sect. 6.2 table: max_t SD(ve) / max_t SD(∞) − 1,
# both excitations acting (the reading of docs/paper.md §4, found to match), as fractions.
PAPER_WAVE_PASSAGE = {
    (LOCOMOTIVE_LATERAL, 600.0): -0.191,
    (LOCOMOTIVE_LATERAL, 1800.0): -0.045,
    (LOCOMOTIVE_VERTICAL, 600.0): -0.048,
    (LOCOMOTIVE_VERTICAL, 1800.0): -0.020,
    (BRIDGE_LATERAL, 600.0): -0.323,
    (BRIDGE_LATERAL, 1800.0): -0.113,
    (BRIDGE_VERTICAL, 600.0): -0.389,
    (BRIDGE_VERTICAL, 1800.0): -0.237,
}
PAPER_LOCOMOTIVE_LATERAL_FREQUENCY = 3.6  # rad/s, Fig. 9
PAPER_BRIDGE_LATERAL_FREQUENCIES = {1: 15.38, 3: 17.55, 5: 22.63}  # rad/s, order of the lateral mode
PAPER_BRIDGE_VERTICAL_FREQUENCY = 11.42  # rad/s, first vertical mode
PAPER_FIG10_MODES = {600.0: {1, 3, 5}, 1200.0: {1, 3}, 1800.0: {1, 3}, math.inf: {1}}
PAPER_FIG12_PEAKS = {BRIDGE_LATERAL: 1000.0, BRIDGE_VERTICAL: 600.0}  # m/s
PAPER_FIG14_DIP = (220.0, 260.0)  # km/h

TABLE_TOLERANCE = 0.10  # ±10 percentage points
PEAK_FLOOR = 0.05
PEAK_RELATIVE_WINDOW = 0.03
LOCOMOTIVE_PEAK_WINDOW = 0.3  # rad/s
GROWTH_TOLERANCE = 0.01
MONOTONE_RANK = 0.7
BARELY_RATIO = 0.3
ALIKE_CORRELATION = 0.9
QUICK_GROWTH = 1.5

MATCHES, DIFFERS, HOLDS, FAILS, MISSING = "matches", "differs", "holds", "does not hold", "not computed"

# Readings (docs/model.md §20) an entry depends on; a differing entry lists them with the values in effect.
READINGS = {
    "ground": "train.ground: off-bridge ground, moving with the free field (docs/model.md §3 reading) or rigid as "
              "in the paper (entry spikes)",
    "damping": "bridge.rayleigh_beta: 0.1583e-2 read for the printed 0.1583 (docs/model.md §4)",
    "coherence": "excitation.earthquake.coherence: Eq. 9 read as a coherence with a square root (docs/model.md §5)",
    "filter": "ωf/ωg of the Clough–Penzien filter: 0.1 of the printed 0.1…0.2 (docs/model.md §5)",
    "steady_start": "analysis.steady_start: irregularity responses started in their steady state (docs/model.md §8)",
    "sources": "excitation.sources: docs/paper.md §4 reads the table with both excitations; the locomotive's "
               "vertical entries need the irregularities",
}
ENTRY_READINGS = {
    "bridge_midpoint": ("damping", "coherence", "filter", "ground"),
    "locomotive": ("sources", "ground", "steady_start", "coherence", "damping", "filter"),
    "passenger": ("sources", "ground", "steady_start", "coherence", "damping", "filter"),
}


def readings_in_effect(base_toml: str) -> dict[str, str]:
    """The value of every reading of READINGS in the base case."""
    from tbsym.solve.case import case_from_dict

    case = case_from_dict(tomllib.loads(base_toml), "base")
    lateral = case.earthquake.lateral
    return {
        "ground": case.ground,
        "damping": f"{case.bridge.rayleigh_beta:g}",
        "coherence": f"{case.earthquake.coherence:g}",
        "filter": f"{lateral.omega_f / lateral.omega_g:g}",
        "steady_start": str(case.steady_start).lower(),
        "sources": "+".join(case.sources),
    }


COMMANDS = {
    "wave_table": "tbsym sweep wave_passage --out DIR/wave_passage",
    "ve_trend": "tbsym sweep wave_velocity --out DIR/wave_velocity",
    "speed_sources": "tbsym sweep train_speed --out DIR/train_speed",
    "speed_ve": "tbsym sweep train_speed_velocity --out DIR/train_speed_velocity",
}
STUDY_TITLES = {
    "wave_table": "Sect. 6.2 wave passage, ve = 600, 1800, ∞ m/s (table, Figs. 7–10)",
    "ve_trend": "Sect. 6.2 ve from 400 to 4000 m/s (Figs. 11–12)",
    "speed_sources": "Sect. 6.3 speed × excitation case at ve = 600 m/s (Fig. 13)",
    "speed_ve": "Sect. 6.3 speed × ve (Fig. 14)",
}
# Case fields that do not change the numbers of the outputs both have (the assessment only adds outputs).
NEUTRAL_FIELDS = ("name", "text", "source", "outputs", "points", "psd_times", "psd_decimation", "assessment")


# --------------------------------------------------------------------------------------------
# Finding the studies
# --------------------------------------------------------------------------------------------


@dataclass
class Study:
    """A sweep serving one study: ``kind`` (a key of STUDY_TITLES), its directory and Dataset,
    the names of its axes' dimensions, and how its configuration departs from the paper's
    (``differences`` empty: the paper's Sect. 6.2 case up to the swept fields)."""

    kind: str
    directory: Path
    dataset: "xarray.Dataset"
    ve: str | None = None
    speed: str | None = None
    sources: str | None = None
    differences: list[str] = field(default_factory=list)

    @property
    def placeholder(self) -> bool:
        return bool(self.differences)

    @property
    def speed_factor(self) -> float:
        """Multiplier from the speed axis to km/h."""
        return 3.6 if sweep_axes(self.dataset).get(self.speed) == "train.speed" else 1.0


def find_sweeps(directory: str | Path) -> list[tuple[Path, "xarray.Dataset"]]:
    """Every sweep output in ``DIR`` and its subdirectories one level down, by path."""
    from tbsym.solve.sweep import read_sweep

    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: no such directory; expected a directory of `tbsym sweep` outputs")
    found = [directory] if (directory / SWEEP_FILE).is_file() else []
    found += sorted(path.parent for path in directory.glob(f"*/{SWEEP_FILE}"))
    if not found:
        raise InputError(f"{directory}: no {SWEEP_FILE} in it or its subdirectories; run `tbsym sweep ... "
                         f"--out {directory}/<name>` first")
    return [(path, read_sweep(path)) for path in found]


def classify(dataset: "xarray.Dataset") -> dict[str, dict[str, str]]:
    """The studies ``dataset`` serves: kind → the dimension names of its ve, speed and sources axes."""
    axes = sweep_axes(dataset)
    by_path = {path: name for name, path in axes.items()}
    varying = set(varying_axes(dataset))
    if dataset.attrs.get("sweep_mode") == "list":
        return {}
    ve = by_path.get(VE_PATH)
    speed = next((by_path[p] for p in SPEED_PATHS if p in by_path), None)
    sources = by_path.get(SOURCES_PATH)
    kinds: dict[str, dict[str, str]] = {}
    if varying == {ve}:
        values = dataset[ve].values.astype(float)
        if all(np.any(values == v) for v in (600.0, 1800.0, math.inf)):
            kinds["wave_table"] = {"ve": ve}
        if np.unique(values[np.isfinite(values)]).size >= 3:
            kinds["ve_trend"] = {"ve": ve}
    if speed is not None and varying == {speed, sources}:
        kinds["speed_sources"] = {"speed": speed, "sources": sources}
    if speed is not None and ve is not None and varying == {speed, ve}:
        kinds["speed_ve"] = {"speed": speed, "ve": ve}
    return kinds


def configuration_differences(dataset: "xarray.Dataset", paper_case: Path = PAPER_CASE) -> list[str]:
    """The case fields in which the sweep's base departs from the paper's Sect. 6.2 case, the
    swept fields aside (both sides lose them and take the same defaults); empty when none."""
    from tbsym.solve.case import case_from_dict

    base = tomllib.loads(dataset.attrs["base_toml"])
    paper = tomllib.loads(paper_case.read_text(encoding="utf-8"))
    for path in sweep_axes(dataset).values():
        for table in (base, paper):
            _drop(table, path)
            if path in SPEED_PATHS:
                _drop(table, SPEED_PATHS[1 - SPEED_PATHS.index(path)])
    mine, theirs = case_from_dict(base, "base"), case_from_dict(paper, "paper")
    differences: list[str] = []
    for item in fields(mine):
        if item.name not in NEUTRAL_FIELDS:
            _differences(getattr(mine, item.name), getattr(theirs, item.name), item.name, differences)
    return differences


def _differences(a, b, path: str, out: list[str]) -> None:
    """``path = a (paper: b)`` for every leaf where two values differ, dataclasses recursed."""
    if is_dataclass(a) and type(a) is type(b):
        for item in fields(a):
            _differences(getattr(a, item.name), getattr(b, item.name), f"{path}.{item.name}", out)
    elif repr(a) != repr(b):
        out.append(f"{path} = {_short(a)} (paper: {_short(b)})")


def _drop(table: dict, path: str) -> None:
    parts = path.split(".")
    for part in parts[:-1]:
        table = table.get(part, {})
        if not isinstance(table, dict):
            return
    table.pop(parts[-1], None)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 90 else text[:87] + "..."


def studies(directory: str | Path) -> dict[str, Study]:
    """One sweep per study kind: the paper's configuration preferred, then the most cases along
    the study's axes (a 10-value ve sweep serves Figs. 11–12 better than the 4-value table)."""
    return _choose_studies(find_sweeps(directory))


def _choose_studies(found: list[tuple[Path, "xarray.Dataset"]]) -> dict[str, Study]:
    chosen: dict[str, Study] = {}
    for path, dataset in found:
        differences = configuration_differences(dataset)
        for kind, names in classify(dataset).items():
            study = Study(kind, path, dataset, differences=differences, **names)
            cases = int(np.prod([dataset.sizes[dim] for dim in names.values()]))
            if kind not in chosen:
                chosen[kind] = study
                continue
            old = chosen[kind]
            old_cases = int(np.prod([old.dataset.sizes[dim] for dim in classify(old.dataset)[kind].values()]))
            if (old.placeholder, -old_cases) > (study.placeholder, -cases):
                chosen[kind] = study
    return chosen


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------


@dataclass
class Row:
    """One number or trend: what the paper says, what the toolkit gives, the verdict, a note;
    ``values`` the raw numbers (for JSON)."""

    quantity: str
    paper: str
    toolkit: str
    verdict: str
    note: str = ""
    values: dict = field(default_factory=dict)


@dataclass
class Section:
    """A group of rows from one study; ``figures`` (caption, path) pairs."""

    title: str
    kind: str
    study: Study | None
    rows: list[Row]
    figures: list[tuple[str, Path]] = field(default_factory=list)
    rule: str = ""


def _maximum(study: Study, output: str, source: str = COMBINED, **where) -> float:
    return float(study.dataset["max_sd"].sel(source=source, output=output, **where))


def _has(study: Study, output: str, source: str = COMBINED) -> bool:
    ds = study.dataset
    return output in ds["output"].values and source in ds["source"].values


def relative_change(a: float, b: float) -> float:
    """a / b − 1 (a fraction)."""
    return a / b - 1.0 if b != 0 else math.nan


def curve_difference(sd_a: np.ndarray, sd_b: np.ndarray) -> float:
    """max_t |a − b| / max_t b on a shared time axis (NaN padding ignored)."""
    keep = np.isfinite(sd_a) & np.isfinite(sd_b)
    return float(np.max(np.abs(sd_a[keep] - sd_b[keep])) / np.max(sd_b[keep]))


def wave_table(study: Study | None) -> Section:
    """The Sect. 6.2 table: toolkit beside paper, ±10 pp."""
    rows = []
    rule = ("max_t SD(ve) / max_t SD(∞) − 1 of the combined SD (the reading of docs/paper.md §4); "
            f"matches within ±{TABLE_TOLERANCE * 100:g} percentage points. Also shown: the curve reading "
            "max_t |SD(ve) − SD(∞)| / max_t SD(∞) and the earthquake-only change.")
    for (output, ve), printed in PAPER_WAVE_PASSAGE.items():
        quantity = f"{output}, ve = {ve:g} m/s vs ∞"
        paper = f"{printed * 100:+.1f} %"
        if study is None or not _has(study, output):
            rows.append(Row(quantity, paper, "—", MISSING, "no sweep" if study is None else "output not in the sweep"))
            continue
        ds, dim = study.dataset, study.ve
        value = relative_change(_maximum(study, output, **{dim: ve}), _maximum(study, output, **{dim: math.inf}))
        sd = ds["sd"].sel(source=COMBINED, output=output)
        times = ds["time"]
        same_time = np.array_equal(times.sel({dim: ve}).values, times.sel({dim: math.inf}).values, equal_nan=True)
        curve = curve_difference(sd.sel({dim: ve}).values, sd.sel({dim: math.inf}).values) if same_time else math.nan
        quake = math.nan
        if _has(study, output, "earthquake"):
            quake = relative_change(_maximum(study, output, "earthquake", **{dim: ve}),
                                    _maximum(study, output, "earthquake", **{dim: math.inf}))
        gap = value - printed
        verdict = MATCHES if abs(gap) <= TABLE_TOLERANCE + 1e-12 else DIFFERS
        note = f"{gap * 100:+.1f} pp; curve reading {curve * 100:.1f} %; earthquake only {quake * 100:+.1f} %"
        values = {"paper": printed, "toolkit": value, "curve_reading": curve, "earthquake_only": quake}
        if verdict == DIFFERS:
            effect = readings_in_effect(ds.attrs["base_toml"])
            note += "; readings it depends on (values here): " + ", ".join(
                f"{r} = {effect[r]}" for r in ENTRY_READINGS[output.partition('.')[0]])
            check = stationary_check(ds.attrs["base_toml"], output, float(ve), printed)
            if check is not None:
                estimate = check["estimate"]
                note += (f"; {check['note']}. This sweep's value lies {abs(value - estimate) * 100:.1f} pp from "
                         f"the estimate (train, modulation, max over time), the paper's "
                         f"{abs(printed - estimate) * 100:.1f} pp")
                values["stationary"] = {k: v for k, v in check.items() if k != "note"}
        rows.append(Row(quantity, paper, f"{value * 100:+.1f} %", verdict, note, values))
    return Section("Sect. 6.2 — wave-passage table", "wave_table", study, rows, rule=rule)


@functools.lru_cache(maxsize=2)
def bridge_model(base_toml: str):
    """The base case's :class:`~tbsym.solve.bridge.BridgeModel` (built once per base)."""
    from tbsym.solve.bridge import build_bridge
    from tbsym.solve.case import case_from_dict

    return build_bridge(case_from_dict(tomllib.loads(base_toml), "base").bridge)


def _percent(fraction: float) -> str:
    return f"{fraction * 100:+.1f} %"


@functools.lru_cache(maxsize=16)
def stationary_check(base_toml: str, output: str, velocity: float, printed: float) -> dict | None:
    """The stationary bridge-alone estimate of a deck-acceleration table entry (module
    :mod:`tbsym.solve.wave_passage_check`) under the base case's bridge and earthquake, its range
    over the readings of docs/model.md, and whether any reading reaches ``printed`` (a fraction) within
    the table's tolerance; None for a vehicle output. Keys: estimate, low, high, literal
    (fractions), closest (label), readings_reaching (labels within tolerance of ``printed``),
    beta_reaching (s or None: the β at which the estimate equals ``printed``), zeta_reaching (–,
    the first mode's damping ratio there), note (the sentences for the report)."""
    from tbsym.solve import wave_passage_check as check
    from tbsym.solve.case import case_from_dict

    case = case_from_dict(tomllib.loads(base_toml), "base")
    point, _, measure = output.partition(".")
    direction, _, quantity = measure.partition("_")
    where = case.points.get(point, {})
    if "x" not in where or direction not in check.FOUNDATION_COLUMN or quantity not in check.QUANTITY_POWER:
        return None
    bridge = bridge_model(base_toml)
    x = float(where["x"])
    _, spectrum, sensitivity = check.case_wave_passage_check(case, x, direction, [velocity], bridge=bridge,
                                                             quantity=quantity)
    estimate, low, high = sensitivity.base[velocity], sensitivity.low[velocity], sensitivity.high[velocity]
    literal = sensitivity.literal[velocity]
    label, closest = sensitivity.closest(velocity, printed)
    reached = [name for name, change in sensitivity.variants.items()
               if abs(change[velocity] - printed) <= TABLE_TOLERANCE + 1e-12]
    literal_reaches = abs(literal - printed) <= TABLE_TOLERANCE + 1e-12
    beta = check.damping_reaching(bridge, spectrum, x, direction, velocity, printed, case.earthquake.band,
                                  quantity=quantity)
    zeta = check.first_mode_damping_ratio(bridge, direction, beta) if beta is not None else math.nan
    scales = check.DAMPING_SCALES
    ratios = check.FILTER_RATIOS
    note = (f"stationary bridge-alone estimate (tbsym.solve.wave_passage_check: the bridge's modes and "
            f"quasi-static field under stationary Clough–Penzien wave passage; no train, no modulation, no "
            f"time stepping): {_percent(estimate)}; over the readings β ×{min(scales):g}…×{max(scales):g} and "
            f"ωf/ωg {min(ratios):g}…{max(ratios):g}: {_percent(low)} … {_percent(high)}; the printed "
            f"β = {check.PRINTED_BETA:g} s taken literally: {_percent(literal)}. ")
    if abs(estimate - printed) <= TABLE_TOLERANCE + 1e-12:
        note += (f"With the readings in effect the estimate is within ±{TABLE_TOLERANCE * 100:g} pp of the "
                 f"paper's {_percent(printed)}: the difference lies in what the estimate leaves out (the train, "
                 "the modulation, the max over time), not in the bridge or a reading")
    elif reached or literal_reaches:
        names = reached + ([f"β = {check.PRINTED_BETA:g} s"] if literal_reaches else [])
        note += (f"The docs/model.md reading(s) {', '.join(names)} bring the estimate within "
                 f"±{TABLE_TOLERANCE * 100:g} pp of the paper's {_percent(printed)}: re-run the sweep with them")
    else:
        note += (f"No docs/model.md reading brings the estimate within ±{TABLE_TOLERANCE * 100:g} pp of the paper's "
                 f"{_percent(printed)} (closest {_percent(closest)}, {label}); the lateral–vertical coherence "
                 "and the off-bridge ground do not enter a one-direction deck response of the bridge alone, so "
                 "the value is set by the bridge's modes and the wave-passage phases")
        if beta is not None:
            note += (f"; the estimate reaches {_percent(printed)} only at β ≈ {beta:.3g} s (first {direction} "
                     f"mode damped {zeta * 100:.1f} %), outside the readings")
    values = {"estimate": estimate, "low": low, "high": high, "literal": literal, "closest": label,
              "readings_reaching": reached + (["literal β"] if literal_reaches else []),
              "beta_reaching": beta, "zeta_reaching": zeta}
    return values | {"note": note}


def spectral_peaks(omega: np.ndarray, psd: np.ndarray, floor: float = PEAK_FLOOR) -> np.ndarray:
    """Frequencies (rad/s, ascending) of the local maxima of ``psd`` over ``omega`` that reach
    ``floor`` times its largest value; NaN padding ignored."""
    keep = np.isfinite(omega) & np.isfinite(psd)
    omega, psd = omega[keep], psd[keep]
    if psd.size < 3 or np.max(psd) <= 0:
        return np.array([])
    inner = (psd[1:-1] > psd[:-2]) & (psd[1:-1] >= psd[2:]) & (psd[1:-1] >= floor * np.max(psd))
    return omega[1:-1][inner]


@functools.lru_cache(maxsize=4)
def bridge_modes(base_toml: str) -> tuple[tuple[float, ...], tuple[str, ...]]:
    """Natural frequencies (rad/s) and labels ("lateral", "vertical", …) of the base case's bridge."""
    from tbsym.solve.bridge import build_bridge
    from tbsym.solve.case import case_from_dict

    bridge = build_bridge(case_from_dict(tomllib.loads(base_toml), "base").bridge)
    return tuple(float(w) for w in bridge.omega), tuple(bridge.mode_labels)


def bridge_frequencies(base_toml: str, label: str, count: int = 5) -> np.ndarray:
    """The first ``count`` bridge frequencies (rad/s) of modes labelled ``label``."""
    omega, labels = bridge_modes(base_toml)
    return np.array([w for w, name in zip(omega, labels) if name == label][:count])


def model_facts(study: Study | None) -> Section:
    """The frequencies the trends refer to, from the base case's bridge and locomotive."""
    from tbsym.solve.case import case_from_dict
    from tbsym.solve.vehicle import load_vehicle, natural_frequencies

    base_toml = study.dataset.attrs["base_toml"] if study is not None else PAPER_CASE.read_text(encoding="utf-8")
    case = case_from_dict(tomllib.loads(base_toml), "base")
    lateral = bridge_frequencies(base_toml, "lateral")
    vertical = bridge_frequencies(base_toml, "vertical")
    rows = []
    for order, printed in PAPER_BRIDGE_LATERAL_FREQUENCIES.items():
        mine = float(lateral[order - 1]) if len(lateral) >= order else math.nan
        rows.append(_frequency_row(f"bridge, lateral mode {order} (rad/s)", printed, mine))
    rows.append(_frequency_row("bridge, vertical mode 1 (rad/s)", PAPER_BRIDGE_VERTICAL_FREQUENCY,
                               float(vertical[0]) if vertical.size else math.nan))
    locomotive = next((v for v in case.vehicles if Path(v).stem == "locomotive" or v == "locomotive"), None)
    if locomotive is not None:
        lowest = float(natural_frequencies(load_vehicle(locomotive))[0])
        rows.append(_frequency_row("locomotive, lowest natural frequency, wheelsets held (rad/s)",
                                   PAPER_LOCOMOTIVE_LATERAL_FREQUENCY, lowest, tolerance=0.05))
    return Section("Model facts (from the base case the trends use)", "facts", study, rows,
                   rule="matches within 0.5 % (the locomotive: 0.05 rad/s, the paper prints two digits)")


def _frequency_row(quantity: str, printed: float, mine: float, tolerance: float | None = None) -> Row:
    if not math.isfinite(mine):
        return Row(quantity, f"{printed:g}", "—", MISSING, "the model has fewer modes")
    close = abs(mine - printed) <= (tolerance if tolerance is not None else 0.005 * printed)
    return Row(quantity, f"{printed:g}", f"{mine:.2f}", MATCHES if close else DIFFERS, values={"paper": printed,
               "toolkit": mine})


def wave_trends(table: Study | None, trend: Study | None) -> Section:
    """The trends of Sect. 6.2 (Figs. 7–12)."""
    rows: list[Row] = []
    rows.append(_bridge_more_than_locomotive(table))
    rows += _fig9(table)
    rows += _fig10(table)
    rows += _fig11(trend)
    rows += _fig12(trend)
    rule = (f"PSD peak: local maximum ≥ {PEAK_FLOOR:.0%} of the curve's largest value, 'at' a frequency within "
            f"{PEAK_RELATIVE_WINDOW:.0%} (the locomotive: {LOCOMOTIVE_PEAK_WINDOW} rad/s); PSDs at each case's "
            f"psd_at_time; 'grows': no drop larger than {GROWTH_TOLERANCE:.0%} of the maximum between neighbours")
    return Section("Sect. 6.2 — trends (Figs. 7–12)", "wave_trends", table or trend, rows, rule=rule)


def _bridge_more_than_locomotive(study: Study | None) -> Row:
    quantity = "wave passage changes the bridge's SDs more than the locomotive's"
    paper = "bridge −32 … −39 % vs locomotive −5 … −19 % (ve = 600)"
    needed = (LOCOMOTIVE_LATERAL, LOCOMOTIVE_VERTICAL, BRIDGE_LATERAL, BRIDGE_VERTICAL)
    if study is None or not all(_has(study, o) for o in needed):
        return Row(quantity, paper, "—", MISSING)
    changes = {}
    for ve in (600.0, 1800.0):
        changes[ve] = {o: abs(relative_change(_maximum(study, o, **{study.ve: ve}),
                                              _maximum(study, o, **{study.ve: math.inf}))) for o in needed}
    holds = all(min(c[BRIDGE_LATERAL], c[BRIDGE_VERTICAL]) > max(c[LOCOMOTIVE_LATERAL], c[LOCOMOTIVE_VERTICAL])
                for c in changes.values())
    text = "; ".join(
        f"ve = {ve:g}: bridge {c[BRIDGE_LATERAL]:.1%}, {c[BRIDGE_VERTICAL]:.1%} vs locomotive "
        f"{c[LOCOMOTIVE_LATERAL]:.1%}, {c[LOCOMOTIVE_VERTICAL]:.1%}" for ve, c in changes.items())
    return Row(quantity, paper, text, HOLDS if holds else FAILS, "|max SD change| against ∞, lateral and vertical "
               "acceleration; holds when both bridge changes exceed both locomotive changes at 600 and 1800 m/s",
               {str(k): v for k, v in changes.items()})


def _psd(study: Study, output: str, ve: float) -> tuple[np.ndarray, np.ndarray, float]:
    ds = study.dataset
    at = ds.sel({study.ve: ve})
    return (at["omega"].values, at["psd_at"].sel(source=COMBINED, output=output).values,
            float(at["psd_at_time"].sel(output=output)))


def _values_of(study: Study, dim: str) -> list[float]:
    return [float(v) for v in study.dataset[dim].values]


def _label_ve(ve: float) -> str:
    return "∞" if math.isinf(ve) else f"{ve:g}"


def _fig9(study: Study | None) -> list[Row]:
    first_q = "Fig. 9: first peak of the locomotive's lateral-acceleration PSD at 3.6 rad/s for every ve"
    second_q = "Fig. 9: its second peak moves with ve and sits at a peak of the bridge midpoint's PSD"
    if study is None or not _has(study, LOCOMOTIVE_LATERAL):
        return [Row(first_q, "3.6 rad/s", "—", MISSING), Row(second_q, "moves; coincides", "—", MISSING)]
    firsts, seconds, coincide, texts = {}, {}, {}, []
    for ve in _values_of(study, study.ve):
        omega, psd, at = _psd(study, LOCOMOTIVE_LATERAL, ve)
        peaks = spectral_peaks(omega, psd)
        firsts[ve] = float(peaks[0]) if peaks.size else math.nan
        seconds[ve] = float(peaks[1]) if peaks.size > 1 else math.nan
        if _has(study, BRIDGE_LATERAL) and math.isfinite(seconds[ve]):
            bridge_peaks = spectral_peaks(*_psd(study, BRIDGE_LATERAL, ve)[:2])
            coincide[ve] = bool(bridge_peaks.size) and bool(
                np.min(np.abs(bridge_peaks - seconds[ve])) <= PEAK_RELATIVE_WINDOW * seconds[ve])
        texts.append(f"ve = {_label_ve(ve)}: {firsts[ve]:.2f}, {seconds[ve]:.2f} rad/s (t = {at:.3g} s)")
    first_ok = all(abs(f - PAPER_LOCOMOTIVE_LATERAL_FREQUENCY) <= LOCOMOTIVE_PEAK_WINDOW for f in firsts.values())
    finite = [s for s in seconds.values() if math.isfinite(s)]
    moves = len(finite) >= 2 and (max(finite) - min(finite)) > PEAK_RELATIVE_WINDOW * min(finite)
    second_ok = moves and len(coincide) == len(seconds) and all(coincide.values())
    return [
        Row(first_q, "3.6 rad/s", "; ".join(t.split(",")[0] + " rad/s" for t in texts),
            HOLDS if first_ok else FAILS, values={"first_peaks": {str(k): v for k, v in firsts.items()}}),
        Row(second_q, "moves with ve; coincides", "; ".join(texts), HOLDS if second_ok else FAILS,
            f"moves: {'yes' if moves else 'no'}; at a bridge midpoint PSD peak: "
            + ", ".join(f"{_label_ve(k)} {'yes' if v else 'no'}" for k, v in coincide.items()),
            {"second_peaks": {str(k): v for k, v in seconds.items()}}),
    ]


def _fig10(study: Study | None) -> list[Row]:
    quantity = "Fig. 10: bridge midpoint lateral-acceleration PSD peaks at the lateral bridge modes"
    paper = "ve = 600: 1st, 3rd, 5th; 1200 and 1800: 1st, 3rd; ∞: 1st alone"
    lowered_q = "Fig. 10: wave passage lowers the PSD peak"
    if study is None or not _has(study, BRIDGE_LATERAL):
        return [Row(quantity, paper, "—", MISSING), Row(lowered_q, "peak(∞) above peak(600)", "—", MISSING)]
    modes = bridge_frequencies(study.dataset.attrs["base_toml"], "lateral")
    found, texts, ok = {}, [], True
    for ve in _values_of(study, study.ve):
        omega, psd, _ = _psd(study, BRIDGE_LATERAL, ve)
        peaks = spectral_peaks(omega, psd)
        orders = {order + 1 for order, w in enumerate(modes)
                  if peaks.size and np.min(np.abs(peaks - w)) <= PEAK_RELATIVE_WINDOW * w}
        found[ve] = sorted(orders)
        texts.append(f"ve = {_label_ve(ve)}: modes {', '.join(map(str, sorted(orders))) or 'none'} "
                     f"(peaks {', '.join(f'{p:.1f}' for p in peaks)} rad/s)")
        expected = PAPER_FIG10_MODES.get(ve)
        if expected is not None:
            ok &= orders == expected if math.isinf(ve) else expected <= orders
    peak = {ve: float(np.nanmax(_psd(study, BRIDGE_LATERAL, ve)[1])) for ve in (600.0, math.inf)}
    return [
        Row(quantity, paper, "; ".join(texts), HOLDS if ok else FAILS,
            f"lateral modes of this bridge: {', '.join(f'{w:.2f}' for w in modes)} rad/s; holds when each printed "
            "set is among the peaks (∞: exactly the 1st)", {"modes": {str(k): v for k, v in found.items()}}),
        Row(lowered_q, "peak(∞) above peak(600)", f"peak(600) = {peak[600.0]:.3g}, peak(∞) = {peak[math.inf]:.3g}",
            HOLDS if peak[math.inf] > peak[600.0] else FAILS, values={str(k): v for k, v in peak.items()}),
    ]


def grows(x: np.ndarray, y: np.ndarray, tolerance: float = GROWTH_TOLERANCE) -> bool:
    """No drop between neighbouring x (sorted) larger than ``tolerance`` times max y."""
    order = np.argsort(x)
    steps = np.diff(np.asarray(y, dtype=float)[order])
    return bool(np.all(steps >= -tolerance * np.nanmax(y)))


def _finite_series(study: Study, dim: str, output: str, source: str = COMBINED, **where):
    x = np.array(_values_of(study, dim))
    y = np.array([_maximum(study, output, source, **{dim: v}, **where) for v in x])
    keep = np.isfinite(x)
    return x[keep], y[keep]


def _fig11(study: Study | None) -> list[Row]:
    rows = []
    for output in (LOCOMOTIVE_LATERAL, LOCOMOTIVE_VERTICAL, PASSENGER_LATERAL, PASSENGER_VERTICAL):
        quantity = f"Fig. 11: max SD of {output} grows gradually with ve"
        if study is None or not _has(study, output):
            rows.append(Row(quantity, "grows", "—", MISSING, "" if study is None else "output not in the sweep"))
            continue
        x, y = _finite_series(study, study.ve, output)
        rows.append(Row(quantity, "grows", _series_text(x, y, "ve (m/s)"), HOLDS if grows(x, y) else FAILS,
                        values={"ve": x.tolist(), "max_sd": y.tolist()}))
    return rows


def _fig12(study: Study | None) -> list[Row]:
    rows = []
    for output, printed in PAPER_FIG12_PEAKS.items():
        quantity = f"Fig. 12: max SD of {output} peaks at ve = {printed:g} m/s"
        if study is None or not _has(study, output):
            rows.append(Row(quantity, f"peak at {printed:g} m/s", "—", MISSING))
            continue
        x, y = _finite_series(study, study.ve, output)
        at = float(x[int(np.argmax(y))])
        note = "" if np.any(x == printed) else f"the sweep has no case at {printed:g} m/s"
        rows.append(Row(quantity, f"peak at {printed:g} m/s", f"peak at {at:g} m/s; " + _series_text(x, y, "ve (m/s)"),
                        HOLDS if at == printed else FAILS, note, {"ve": x.tolist(), "max_sd": y.tolist()}))
    return rows


def _series_text(x, y, label: str) -> str:
    return f"{label} → max SD: " + ", ".join(f"{a:g}: {b:.3g}" for a, b in sorted(zip(x, y)))


def spearman(x, y) -> float:
    """Spearman rank correlation of two samples."""
    from scipy.stats import spearmanr

    return float(spearmanr(x, y).statistic)


def relative_range(y) -> float:
    y = np.asarray(y, dtype=float)
    return float((np.max(y) - np.min(y)) / np.max(y))


def speed_trends(by_sources: Study | None, by_ve: Study | None) -> Section:
    """The trends of Sect. 6.3 (Figs. 13–14) and the speed half of conclusion 3."""
    rows = _fig13(by_sources) + _fig14(by_ve)
    rule = (f"'barely varies': relative range below {BARELY_RATIO} times the others'; 'alike': Pearson "
            f"correlation ≥ {ALIKE_CORRELATION}; 'grows quickly': max/min ≥ {QUICK_GROWTH}; 'almost monotonically': "
            f"Spearman ≥ {MONOTONE_RANK}; a dip: a drop between neighbouring speeds within {PAPER_FIG14_DIP[0]:g}–"
            f"{PAPER_FIG14_DIP[1]:g} km/h")
    return Section("Sect. 6.3 — train speed (Figs. 13–14)", "speed", by_sources or by_ve, rows, rule=rule)


def _speeds(study: Study) -> np.ndarray:
    return np.array(_values_of(study, study.speed)) * study.speed_factor


def _fig13(study: Study | None) -> list[Row]:
    rows = []
    for output in (LOCOMOTIVE_LATERAL, BRIDGE_VERTICAL):
        quantity = (f"Fig. 13: {output}: 'irregularity' and 'both' vary strongly with speed and alike; "
                    "'earthquake' barely varies")
        paper = "strong, alike; barely"
        if study is None or not _has(study, output):
            rows.append(Row(quantity, paper, "—", MISSING))
            continue
        ds = study.dataset
        cases = {str(v): v for v in ds[study.sources].values}
        needed = {"earthquake": "earthquake", "irregularity": "irregularity", "both": "earthquake+irregularity"}
        if not all(label in cases for label in needed.values()):
            rows.append(Row(quantity, paper, "—", MISSING, f"the sources axis has {', '.join(cases)}"))
            continue
        speeds = _speeds(study)
        curves = {name: ds["max_sd"].sel(source=COMBINED, output=output, **{study.sources: label}).values
                  for name, label in needed.items()}
        ranges = {name: relative_range(y) for name, y in curves.items()}
        alike = float(np.corrcoef(curves["irregularity"], curves["both"])[0, 1])
        holds = (ranges["earthquake"] < BARELY_RATIO * min(ranges["irregularity"], ranges["both"])
                 and alike >= ALIKE_CORRELATION)
        text = (f"relative range over {speeds.min():g}–{speeds.max():g} km/h: earthquake {ranges['earthquake']:.2f}, "
                f"irregularity {ranges['irregularity']:.2f}, both {ranges['both']:.2f}; correlation "
                f"irregularity–both {alike:.3f}")
        rows.append(Row(quantity, paper, text, HOLDS if holds else FAILS, _ve_note(study),
                        {"speed_kmh": speeds.tolist(), **{k: v.tolist() for k, v in curves.items()}}))
    return rows


def _ve_note(study: Study) -> str:
    axes = sweep_axes(study.dataset)
    if VE_PATH in axes.values():
        return ""
    base = tomllib.loads(study.dataset.attrs["base_toml"])
    ve = base.get("excitation", {}).get("earthquake", {}).get("apparent_velocity", 1000.0)
    return f"at ve = {ve} m/s (the paper: 600)"


def _fig14(study: Study | None) -> list[Row]:
    rows = []
    checks = (
        (PASSENGER_LATERAL, "grows quickly"), (PASSENGER_VERTICAL, "grows quickly"),
        (BRIDGE_LATERAL, "grows almost monotonically, little"), (BRIDGE_VERTICAL, "grows almost monotonically, little"),
        (LOCOMOTIVE_LATERAL, f"not always growing; dips between {PAPER_FIG14_DIP[0]:g} and {PAPER_FIG14_DIP[1]:g} km/h"),
        (LOCOMOTIVE_VERTICAL, f"not always growing; dips between {PAPER_FIG14_DIP[0]:g} and {PAPER_FIG14_DIP[1]:g} km/h"),
    )
    passenger_growth = {}
    for output, paper in checks:
        quantity = f"Fig. 14: max SD of {output} against speed, ve = 600, 1800, ∞"
        if study is None or not _has(study, output):
            rows.append(Row(quantity, paper, "—", MISSING, "" if study is None else "output not in the sweep"))
            continue
        speeds = _speeds(study)
        texts, verdicts, values = [], [], {}
        for ve in _values_of(study, study.ve):
            y = study.dataset["max_sd"].sel(source=COMBINED, output=output, **{study.ve: ve}).values
            order = np.argsort(speeds)
            s, y = speeds[order], y[order]
            growth = float(np.max(y) / np.min(y))
            rank = spearman(s, y)
            values[str(ve)] = y.tolist()
            if output.startswith("passenger"):
                passenger_growth.setdefault(ve, []).append(growth)
                ok = rank >= MONOTONE_RANK and growth >= QUICK_GROWTH
                texts.append(f"ve = {_label_ve(ve)}: ×{growth:.2f}, Spearman {rank:.2f}")
            elif output.startswith("bridge"):
                reference = min(passenger_growth.get(ve, [math.inf]))
                ok = rank >= MONOTONE_RANK and growth < reference
                texts.append(f"ve = {_label_ve(ve)}: ×{growth:.2f}, Spearman {rank:.2f}")
            else:
                drops = [(a, b) for a, b, ya, yb in zip(s[:-1], s[1:], y[:-1], y[1:])
                         if yb < ya and a >= PAPER_FIG14_DIP[0] - 1e-9 and b <= PAPER_FIG14_DIP[1] + 1e-9]
                ok = not grows(s, y, 0.0) and bool(drops)
                texts.append(f"ve = {_label_ve(ve)}: drops at "
                             + (", ".join(f"{a:g}→{b:g}" for a, b, ya, yb in zip(s[:-1], s[1:], y[:-1], y[1:]) if yb < ya)
                                or "none") + " km/h")
            verdicts.append(ok)
        rows.append(Row(quantity, paper, "; ".join(texts), HOLDS if all(verdicts) else FAILS,
                        values={"speed_kmh": np.sort(speeds).tolist(), "max_sd": values}))
    return rows


def conclusions(sections: dict[str, Section]) -> Section:
    """Conclusions 2 and 3 of the paper, from the rows they rest on."""
    table = sections["wave_table"].rows
    computed = [row for row in table if row.verdict != MISSING]
    rows = []
    if computed:
        changes = [abs(row.values["toolkit"]) for row in computed]
        marked = min(changes) > 0.01
        rows.append(Row("2. wave passage matters (every table entry changes)", "−2.0 … −38.9 %",
                        f"|change| {min(changes):.1%} … {max(changes):.1%}", HOLDS if marked else FAILS,
                        "holds when every computed entry changes by more than 1 %"))
    else:
        rows.append(Row("2. wave passage matters", "−2.0 … −38.9 %", "—", MISSING))
    fig13 = [row for row in sections["speed"].rows if row.quantity.startswith("Fig. 13")]
    if fig13 and all(row.verdict != MISSING for row in fig13):
        verdict = HOLDS if all(row.verdict == HOLDS for row in fig13) else FAILS
        rows.append(Row("3. speed matters little for earthquake-induced, much for irregularity-induced responses",
                        "yes", "see Fig. 13 rows", verdict))
    else:
        rows.append(Row("3. speed matters little for earthquake-induced responses", "yes", "—", MISSING))
    return Section("Conclusions the paper draws (2, 3)", "conclusions", None, rows)


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------


FIGURE_FILES = {
    "wave_table": (("Figs. 7–8: SD over time for each ve", "sd_by_{ve}.png"),
                   ("Figs. 9–10: PSD at a time for each ve", "psd_by_{ve}.png")),
    "ve_trend": (("Figs. 11–12: max SD against ve", "max_sd_vs_{ve}.png"),),
    "speed_sources": (("Fig. 13: max SD against speed, three excitation cases", "max_sd_vs_{speed}_by_{sources}.png"),),
    "speed_ve": (("Fig. 14: max SD against speed for each ve", "max_sd_vs_{speed}_by_{ve}.png"),),
}


@dataclass
class Report:
    """Every section of the report, the studies found and those missing."""

    directory: Path
    studies: dict[str, Study]
    sections: list[Section]
    figure_notes: list[str] = field(default_factory=list)  # figures the sweeps' axes leave out, and why

    def counts(self) -> dict[str, int]:
        tally: dict[str, int] = {}
        for section in self.sections:
            for row in section.rows:
                tally[row.verdict] = tally.get(row.verdict, 0) + 1
        return tally

    def markdown(self, location: Path) -> str:
        """The page, its figure links relative to ``location``'s directory."""
        from tbsym import __version__

        lines = [
            "# tbsym against Zhang et al. (2011), Sects. 6.2–6.3",
            "",
            f"Generated by tbsym {__version__} from `{self.directory}`. Every toolkit number below is computed "
            "from the sweep results in that directory; the paper's numbers are those printed in the paper "
            "(collected in docs/paper.md).",
            "",
            "## Where the numbers come from",
            "",
            "| study | sweep | cases | configuration | wall time of the cases |",
            "|---|---|---|---|---|",
        ]
        for kind, title in STUDY_TITLES.items():
            study = self.studies.get(kind)
            if study is None:
                lines.append(f"| {title} | — | — | not computed: `{COMMANDS[kind]}` | — |")
                continue
            ds = study.dataset
            n_cases = int(np.prod([ds.sizes[d] for d in ds["case_dir"].dims]))
            config = ("the paper's (sect62 up to the swept fields)" if not study.placeholder
                      else "**placeholder** — differs from the paper's in " + "; ".join(study.differences))
            wall = float(np.nansum(ds["wall_time_s"].values))
            lines.append(f"| {title} | `{_relative(study.directory, location)}` ({ds.attrs.get('sweep_name', '')}) | "
                         f"{n_cases} | {_cell(config)} | {wall:.0f} s |")
        if any(study.placeholder for study in self.studies.values()):
            lines += ["", "> **Placeholders.** Rows from a sweep marked placeholder come from a configuration that "
                      "is not the paper's (a reduced case): they exercise the comparison, and their verdicts say "
                      "nothing about the model until the full sweeps are run (commands above)."]
        tally = self.counts()
        lines += ["", "Verdicts: " + ", ".join(f"{count} {verdict}" for verdict, count in sorted(tally.items())) + "."]
        for section in self.sections:
            lines += ["", f"## {section.title}", ""]
            if section.study is not None:
                flag = " (**placeholder**)" if section.study.placeholder else ""
                lines.append(f"From `{_relative(section.study.directory, location)}`{flag}.")
                lines.append("")
            if section.rule:
                lines += [f"Rule: {section.rule.rstrip('.')}.", ""]
            lines += ["| quantity | paper | tbsym | verdict | note |", "|---|---|---|---|---|"]
            for row in section.rows:
                lines.append(f"| {_cell(row.quantity)} | {_cell(row.paper)} | {_cell(row.toolkit)} | "
                             f"{row.verdict} | {_cell(row.note)} |")
        figures = self.figures()
        lines += ["", "## Figures", ""]
        if not figures:
            lines.append("No sweep with figures found.")
        for caption, path in figures:
            lines += [f"**{caption}** (`{_relative(path, location)}`)", "", f"![{caption}]({_relative(path, location)})", ""]
        if self.figure_notes:
            lines += ["", "Figures the sweeps' axes leave out:", ""]
            lines += [f"- {note}" for note in self.figure_notes]
        lines += ["", "## Readings the numbers depend on (docs/model.md §20)", ""]
        lines += [f"- **{key}** — {text}" for key, text in READINGS.items()]
        lines += ["", "A table entry that differs lists these with their values in the sweep; which of them "
                  "explains the difference is settled by re-running the sweep with the alternative reading "
                  "(e.g. `train.ground = \"rigid\"`) and re-reading this report."]
        return "\n".join(lines).rstrip() + "\n"

    def figures(self) -> list[tuple[str, Path]]:
        """(caption, path) of every sweep figure the studies have on disk."""
        out = []
        for kind, entries in FIGURE_FILES.items():
            study = self.studies.get(kind)
            if study is None:
                continue
            names = {"ve": study.ve, "speed": study.speed, "sources": study.sources}
            for caption, pattern in entries:
                path = study.directory / FIGURES_SUBDIR / pattern.format(**names)
                if path.is_file():
                    out.append((caption + (" (placeholder)" if study.placeholder else ""), path))
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "directory": str(self.directory),
            "studies": {kind: {"directory": str(s.directory), "placeholder": s.placeholder,
                               "differences": s.differences} for kind, s in self.studies.items()},
            "sections": [{"title": s.title, "rows": [_row_json(r) for r in s.rows]} for s in self.sections],
            "counts": self.counts(),
        }


def _row_json(row: Row) -> dict:
    from tbsym.solve.results import _json_safe

    return _json_safe({"quantity": row.quantity, "paper": row.paper, "toolkit": row.toolkit,
                       "verdict": row.verdict, "note": row.note, "values": row.values})


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _relative(path: Path, location: Path) -> str:
    return os.path.relpath(Path(path).resolve(), Path(location).resolve().parent)


def build_report(directory: str | Path) -> Report:
    """Find the sweeps in ``DIR`` and run every check. A sweep whose axes leave figures out (an
    axis of two values, say) is a :class:`~tbsym.solve.sweep_figures.SweepFigureWarning` per
    figure, naming the sweep, as when it ran."""
    import warnings

    from tbsym.solve.sweep_figures import SweepFigureWarning, figure_notes

    directory = Path(directory)
    sweeps = find_sweeps(directory)
    notes = [f"{path / SWEEP_FILE}: {note}" for path, dataset in sweeps for note in figure_notes(dataset)]
    for note in notes:
        warnings.warn(note, SweepFigureWarning, stacklevel=2)
    found = _choose_studies(sweeps)
    table, trend = found.get("wave_table"), found.get("ve_trend")
    by_sources, by_ve = found.get("speed_sources"), found.get("speed_ve")
    sections = {
        "facts": model_facts(table or trend or by_sources or by_ve),
        "wave_table": wave_table(table),
        "wave_trends": wave_trends(table, trend),
        "speed": speed_trends(by_sources, by_ve),
    }
    sections["conclusions"] = conclusions(sections)
    return Report(directory, found, list(sections.values()), notes)


def write_report(directory: str | Path, out: str | Path | None = None) -> tuple[Report, Path]:
    """Build the report of ``DIR`` and write it (default ``DIR/report.md``) through a temporary
    file; returns the report and the path."""
    report = build_report(directory)
    path = Path(out) if out is not None else Path(directory) / REPORT_FILE
    if path.is_dir():
        raise InputError(f"--out {path}: is a directory; expected a Markdown file name")
    text = report.markdown(path)
    try:
        with staged_file(path) as temporary:
            temporary.write_text(text, encoding="utf-8")
    except OSError as error:
        raise InputError(f"{path}: cannot write the report ({error.strerror or error})") from None
    return report, path


def report_json(report: Report) -> str:
    return json.dumps(report.to_json(), indent=1, ensure_ascii=False)
