"""The sweeps a report draws on: found in a directory, one chosen per study by its axes, and their numbers read.

``DIR`` holds the output directories of ``tbsym sweep`` (``DIR/sweep.nc`` and/or
``DIR/*/sweep.nc``); :func:`classify` recognises a study by a sweep's axes, not by its name. A sweep
whose cases are not the paper's Sect. 6.2 configuration (``tbsym/data/cases/sect62.toml`` up to
the swept fields) is a placeholder: :func:`configuration_differences` lists the fields that differ.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.config.case import case_from_dict
from tbsym.solve.paper.paper_targets import PAPER_CASE
from tbsym.solve.study.sweep_dataset import COMBINED, SWEEP_FILE, read_sweep, sweep_axes, varying_axes

if TYPE_CHECKING:
    import xarray

VE_PATH = "excitation.earthquake.apparent_velocity"
SPEED_PATHS = ("train.speed_kmh", "train.speed")
SOURCES_PATH = "excitation.sources"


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
# fields that do not change the numbers; `resolved` restates the others (every default filled in)
NEUTRAL_FIELDS = ("name", "text", "source", "outputs", "points", "psd_times", "psd_decimation", "assessment",
                  "resolved")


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
    return choose_studies(find_sweeps(directory))


def choose_studies(found: list[tuple[Path, "xarray.Dataset"]]) -> dict[str, Study]:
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


def max_sd_of(study: Study, output: str, source: str = COMBINED, **where) -> float:
    return float(study.dataset["max_sd"].sel(source=source, output=output, **where))


def has_output(study: Study, output: str, source: str = COMBINED) -> bool:
    ds = study.dataset
    return output in ds["output"].values and source in ds["source"].values


def psd_of(study: Study, output: str, ve: float) -> tuple[np.ndarray, np.ndarray, float]:
    ds = study.dataset
    at = ds.sel({study.ve: ve})
    return (at["omega"].values, at["psd_at"].sel(source=COMBINED, output=output).values,
            float(at["psd_at_time"].sel(output=output)))


def axis_values(study: Study, dim: str) -> list[float]:
    return [float(v) for v in study.dataset[dim].values]


def finite_series(study: Study, dim: str, output: str, source: str = COMBINED, **where):
    x = np.array(axis_values(study, dim))
    y = np.array([max_sd_of(study, output, source, **{dim: v}, **where) for v in x])
    keep = np.isfinite(x)
    return x[keep], y[keep]


def speeds_kmh(study: Study) -> np.ndarray:
    return np.array(axis_values(study, study.speed)) * study.speed_factor
