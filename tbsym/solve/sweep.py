"""Parameter studies: a base case swept along axes of case fields, one PEM run per case.

Sweep files (TOML)::

    name = "wave_passage"                 # optional; default the file's stem
    description = "..."                   # optional
    base = "sect62"                       # a built-in case name, or a case file path relative to
                                          # the sweep file; or an inline [base] table (a case)
    mode = "product"                      # "product" (Cartesian, default) or "list" (zip)
    [axes]                                # dotted case-field path -> list of values
    "excitation.earthquake.apparent_velocity" = [600, 1200, 1800, "inf"]
    "train.speed_kmh" = [100, 180, 260]
    "excitation.sources" = [["earthquake"], ["irregularity"], ["earthquake", "irregularity"]]
    [figures]                             # optional
    psd_time = 8.0                        # s: the time of the PSD figures (default: see below)
    omega_max = 40.0                      # rad/s: upper end of the PSD figures' frequency axis

Every case is the base with the axis values written into it (``train.speed_kmh`` replaces a base
``train.speed`` and vice versa), validated by :func:`tbsym.solve.case.case_from_dict`. An axis
naming a field the case does not have, an empty axis, unequal lengths in list mode, repeated
values: one-line :class:`InputError` naming the axis.

On disk (``OUT`` = ``--out``)::

    OUT/cases/<label>-<digest>/   case.toml and the result of `tbsym run` (results.nc written last)
    OUT/sweep.nc                  the combined Dataset (layout below)
    OUT/figures/*.png             the figures the axes allow (see :func:`tbsym.solve.sweep_figures.plot_sweep`;
                                  a warning names each one left out and why)

``digest`` is a hash of the case's resolved parameters (the case table without its ``[case]``
name and description; integers hashed as floats, ``"inf"`` as infinity): the same physics gets
the same directory whatever the sweep, so sweeps sharing an ``OUT`` share finished cases.
A case is finished when its ``results.nc`` exists and records that digest; finished cases are
skipped, so re-running a killed or failed sweep computes only what is missing. ``OUT`` must be on
a file system every worker can write (any LocalCluster; a shared disk for a remote cluster); one
sweep at a time writes into an ``OUT`` (a lock file says so).

Execution: each pending case is one task (:func:`run_case_task`) on Dask distributed — a
LocalCluster of ``workers`` single-threaded processes, or the scheduler at ``scheduler``. Without
Dask (ImportError), or with ``serial=True``, the same task runs in-process, one case after the
other; the numbers agree to rounding, not bit for bit: a worker's BLAS runs single-threaded and
may sum in another order (relative differences of order 1e-7 of an SD in single precision, 1e-13
in double; the tests compare serial and Dask sweeps to 1e-9 in double). On an interrupt (Ctrl-C) the pending tasks are cancelled and a
LocalCluster is shut down before the KeyboardInterrupt goes on; its workers never receive the
terminal's SIGINT themselves.

Independent sources (Eq. 41): when a case with several sources has all its one-source versions
(the same case up to ``excitation.sources``) in the sweep, those run on its time step (their
``analysis.dt`` is set to it unless the case sets one) and the case itself is written as their
merge (:func:`merge_case_task`, in-process after the tasks) instead of running again: Fig. 13's
three excitation cases cost two runs per speed. A test checks the merge against the case's own run.

Layout of ``sweep.nc`` (netCDF3, scipy engine). Case dimensions: in product mode one dimension
per axis, named by the field's last component (``apparent_velocity``, ``speed_kmh``, ``sources``;
the whole path with ``_`` for ``.`` when two axes share it), its coordinate the axis values
(numbers as floats, ``inf`` included; lists of names joined by ``+``; anything else as JSON text)
with the field path in the attribute ``field``; in list mode one dimension ``case`` with the axes
as coordinates along it. Then, with C the case dimensions:

- ``max_sd`` and ``t_max`` (C…, source, output): maximum over time of the SD (the output's unit)
  and its time (s); ``source`` is the union of the cases' sources plus ``combined``; NaN where a
  case lacks a source;
- ``sd`` (C…, source, output, step) with coordinate ``time`` (C…, step), s. Cases at different
  speeds have different time axes (the duration and the step follow the speed) that share no
  common grid, and interpolating would change the maxima; so each case keeps its own time axis,
  indexed by ``step`` and padded with NaN past its end. ``ds.sd.sel(...).plot(x="time")`` plots one;
- ``psd_at`` (C…, source, output, frequency) with coordinate ``omega`` (C…, frequency), rad/s,
  NaN-padded likewise: the two-sided PSD (unit² per rad/s) at the time ``psd_at_time``
  (C…, output), s — the kept PSD time nearest to ``[figures] psd_time``, or by default to the
  time of that case's maximum combined SD of that output (the full S(ω, t) of a case stays in
  its ``results.nc``);
- ``wall_time_s`` (C…), s; ``case_dir`` (C…) the case directory under ``OUT/cases``;
  ``unit`` (output);
- attributes: ``sweep_name``, ``sweep_toml`` (the sweep file), ``sweep_mode``, ``axes`` (JSON: dimension
  → field path), ``base_source`` and ``base_toml`` (the base case), ``tbsym_version``,
  ``psd_convention``, ``time_layout``, ``figures_omega_max`` (rad/s).

Only numpy is imported at module level; xarray, matplotlib, Dask and tqdm when needed.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import logging
import math
import os
import re
import shutil
import time as clock
import tomllib
import traceback
import uuid
import warnings
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Sequence

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.files import read_toml, staged_file
from tbsym.solve.case import CASES_DIR, Case, case_from_dict, resolve_vehicle_entry
from tbsym.solve.runner import default_step
from tbsym.solve.toml_writer import toml_text

if TYPE_CHECKING:
    import xarray

SWEEPS_DIR = Path(__file__).resolve().parents[1] / "data" / "sweeps"
MODES = ("product", "list")
SWEEP_KEYS = ("name", "description", "base", "mode", "axes", "figures")
FIGURE_KEYS = ("psd_time", "omega_max")
CASES_SUBDIR = "cases"
CASE_FILE = "case.toml"
SWEEP_FILE = "sweep.nc"
FIGURES_SUBDIR = "figures"
LOCK_FILE = ".tbsym-sweep.lock"
COMBINED = "combined"
DIGEST_LENGTH = 12
LABEL_LENGTH = 80
DEFAULT_PSD_OMEGA_MAX = 40.0  # rad/s: past the 5th lateral bridge mode (22.6 rad/s), as Figs. 9–10
CONNECT_TIMEOUT_S = 5.0  # connecting to --scheduler; with the worker wait below, well under 10 s
WORKER_WAIT_S = 4.0  # an existing cluster must have a worker by then
WORKER_STOP_S = 1.0  # an interrupted sweep's own workers: time to stop before they are terminated
# Writing one of a pair replaces the other: a case has one speed.
EXCLUSIVE_FIELDS = {("train", "speed"): ("train", "speed_kmh"), ("train", "speed_kmh"): ("train", "speed")}
RESERVED_DIMS = ("case", "source", "output", "step", "frequency")
# What the readers of sweep.nc (report, figures, the summary table) use.
SWEEP_VARIABLES = ("source", "output", "max_sd", "t_max", "sd", "time", "psd_at", "omega", "psd_at_time",
                   "wall_time_s", "case_dir", "unit")
# Attributes a case's results.nc carries so that the sweep recognises it.
DIGEST_ATTRIBUTE = "sweep_case_digest"
TIME_LAYOUT = (
    "per-case time axes: sd is indexed by step, its time coordinate has the case dimensions, "
    "NaN past each case's end"
)
_INFINITY_WORDS = ("inf", "+inf", "infinity", "+infinity")


# --------------------------------------------------------------------------------------------
# The sweep: axes and cases
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Axis:
    """One swept case field. ``path`` its dotted field path, ``values`` as written in the sweep
    file, ``labels`` short texts for directory names and legends, ``dim`` its dimension name in
    ``sweep.nc``, ``coordinate`` the coordinate values (floats, or strings)."""

    path: str
    values: tuple
    labels: tuple[str, ...]
    dim: str
    coordinate: np.ndarray

    @property
    def numeric(self) -> bool:
        """True when the values are numbers (m/s, km/h, … as the field says; inf allowed)."""
        return self.coordinate.dtype.kind == "f"


@dataclass(frozen=True)
class SweepCase:
    """One case of a sweep: ``position`` its index along every axis (product mode) or its row
    (list mode, a 1-tuple), ``values`` the axis values by path, ``data`` the resolved case table,
    ``label`` e.g. ``apparent_velocity=600``, ``digest`` the hash of its parameters, ``name`` its
    directory under ``OUT/cases``, ``text`` the TOML of ``data``."""

    position: tuple[int, ...]
    values: dict
    data: dict
    label: str
    digest: str
    name: str
    text: str
    parts: tuple[str, ...] = ()  # names of its one-source cases when it is their merge


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its axes, its cases in C order of ``shape``, and figure options
    (``psd_time`` s or None, ``omega_max`` rad/s)."""

    name: str
    description: str
    mode: str
    base: dict
    base_source: str
    axes: tuple[Axis, ...]
    cases: tuple[SweepCase, ...]
    psd_time: float | None
    omega_max: float
    text: str = ""
    source: str = "<memory>"

    @property
    def dims(self) -> tuple[str, ...]:
        """The case dimensions of ``sweep.nc``."""
        return tuple(axis.dim for axis in self.axes) if self.mode == "product" else ("case",)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(axis.values) for axis in self.axes) if self.mode == "product" else (len(self.cases),)


def builtin_sweeps() -> list[str]:
    """Names of the sweep files shipped in ``tbsym/data/sweeps``."""
    return sorted(path.stem for path in SWEEPS_DIR.glob("*.toml"))


def load_sweep(name_or_path: str | Path) -> Sweep:
    """Read and validate a sweep file, or a built-in sweep by name (:func:`builtin_sweeps`)."""
    path = Path(name_or_path)
    if not path.is_file() and path.suffix != ".toml" and (SWEEPS_DIR / f"{name_or_path}.toml").is_file():
        path = SWEEPS_DIR / f"{name_or_path}.toml"
    text, data = read_toml(path, "sweep", f"; built-in sweeps are {', '.join(builtin_sweeps()) or 'none'}")
    return sweep_from_dict(data, str(path), base_dir=path.parent, text=text)


def sweep_from_dict(data: dict, where: str = "<sweep>", base_dir: str | Path = ".", text: str = "") -> Sweep:
    """Validate a parsed sweep file into a :class:`Sweep`; every case is built by
    ``case_from_dict``. ``base_dir``: where a relative ``base`` path is looked up.
    Raises a one-line InputError naming ``where`` and the offending key or axis."""
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a table")
    unknown = [key for key in data if key not in SWEEP_KEYS]
    if unknown:
        raise InputError(f"{where}: {unknown[0]}: unknown key; allowed {', '.join(SWEEP_KEYS)}")
    name = data.get("name", Path(where).stem)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise InputError(f"{where}: {key} = {value!r}: expected a string")
    mode = data.get("mode", "product")
    if mode not in MODES:
        raise InputError(f"{where}: mode = {mode!r}: expected one of {', '.join(MODES)}")
    base, base_source = _base_case(data.get("base", "sect61"), where, Path(base_dir))
    psd_time, omega_max = _figure_options(data.get("figures", {}), where)

    raw_axes = data.get("axes")
    if raw_axes is None:
        raise InputError(f"{where}: no [axes] table; expected one naming at least one case field and its "
                         'values, e.g. [axes] "train.speed_kmh" = [100, 180, 260]')
    if not isinstance(raw_axes, dict) or not raw_axes:
        raise InputError(f"{where}: axes = {raw_axes!r}: expected a table of at least one "
                         '"dotted.field.path" = [values]')
    paths = list(raw_axes)
    _check_paths(paths, where)
    for path, values in raw_axes.items():
        if not isinstance(values, list):
            raise InputError(f'{where}: axes."{path}" = {values!r}: expected a list of values')
        if not values:
            raise InputError(f'{where}: axes."{path}" = []: empty axis; expected at least one value')
    if mode == "list":
        lengths = {path: len(values) for path, values in raw_axes.items()}
        if len(set(lengths.values())) > 1:
            listed = ", ".join(f'"{p}" has {n}' for p, n in lengths.items())
            raise InputError(f"{where}: mode = \"list\" needs axes of equal length; {listed}")

    # The base alone, then every axis value alone: an error names the base or the one axis value.
    _validate(base, f"{where}: base ({base_source})")
    for path, values in raw_axes.items():
        for value in values:
            _validate(_with(base, {path: value}, where), f'{where}: axes."{path}" = {_show(value)}')

    dims = _dimension_names(paths)
    axes = tuple(_axis(path, values, dims[path], where, mode) for path, values in raw_axes.items())
    if mode == "product":
        positions = list(itertools.product(*(range(len(axis.values)) for axis in axes)))
    else:
        positions = [(i,) * len(axes) for i in range(len(axes[0].values))]

    drafts = []
    for position in positions:
        values = {axis.path: axis.values[i] for axis, i in zip(axes, position)}
        label = "_".join(f"{axis.dim}={axis.labels[i]}" for axis, i in zip(axes, position))
        resolved = _with(base, values, where)
        drafts.append((position, values, label, resolved, _validate(resolved, f"{where}: case {label}")))
    parts = _source_parts([(resolved, case) for _, _, _, resolved, case in drafts])
    for composite, members in parts.items():
        # The one-source cases run on the step of the case with all their sources, so that case is
        # their merge (Eq. 41) instead of a run of its own: the sweep computes each source once.
        step = drafts[composite][4].dt or default_step(drafts[composite][4])
        for member in members:
            resolved, case = drafts[member][3], drafts[member][4]
            if case.dt is None:
                resolved.setdefault("analysis", {})["dt"] = step

    cases = []
    seen: dict[str, str] = {}
    for position, values, label, resolved, _ in drafts:
        digest = parameter_digest(resolved)
        if digest in seen:
            raise InputError(f"{where}: cases {seen[digest]} and {label} are the same case; "
                             "expected distinct axis values")
        seen[digest] = label
        meta = resolved.get("case", {})
        described = f"case {label} of the sweep {name}"
        if meta.get("description"):
            described += f"; base: {meta['description']}"
        resolved["case"] = {**meta, "name": f"{name} {label}", "description": described}
        case_where = f"{where}: case {label}"
        _validate(resolved, case_where)
        case_text = (f"# case {label} of the sweep {name} ({where}); base {base_source}\n"
                     + toml_text(resolved))
        cases.append(SweepCase(
            position=position if mode == "product" else (position[0],),
            values=values, data=resolved, label=label, digest=digest,
            name=f"{_sanitise(label)[:LABEL_LENGTH]}-{digest}", text=case_text,
        ))
    names = [case.name for case in cases]
    for composite, members in parts.items():
        cases[composite] = dataclasses.replace(cases[composite], parts=tuple(names[m] for m in members))
    if not text:  # a sweep built in memory records itself as a file would
        try:
            text = toml_text(data)
        except InputError:
            text = json.dumps(_json_value(data), default=str)
    return Sweep(
        name=name, description=description, mode=mode, base=base, base_source=base_source, axes=axes,
        cases=tuple(cases), psd_time=psd_time, omega_max=omega_max, text=text, source=where,
    )


def _base_case(base, where: str, base_dir: Path) -> tuple[dict, str]:
    """The base case table and where it came from; vehicle files it names are made absolute from
    its own folder (the sweep file's for an inline base), as ``tbsym run`` resolves them."""
    if isinstance(base, dict):
        return _with_vehicle_paths(base, base_dir), "inline [base]"
    if not isinstance(base, str) or not base:
        raise InputError(f"{where}: base = {base!r}: expected a case name, a case file path or a [base] table")
    candidate = base_dir / base
    builtin = CASES_DIR / f"{base}.toml"
    if candidate.is_file():
        path = candidate
    elif not base.endswith(".toml") and "/" not in base and builtin.is_file():
        path = builtin
    else:
        names = ", ".join(sorted(p.stem for p in CASES_DIR.glob("*.toml")))
        raise InputError(f"{where}: base = {base!r}: no such case file (looked in {base_dir}) and not a "
                         f"built-in case; built-in cases are {names}")
    try:
        return _with_vehicle_paths(tomllib.loads(path.read_text(encoding="utf-8")), path.parent), str(path)
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{where}: base = {base!r}: cannot read {path}: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{where}: base = {base!r}: {path} is not valid TOML: {error}") from None


def _with_vehicle_paths(data: dict, base_dir: Path) -> dict:
    train = data.get("train")
    vehicles = train.get("vehicles") if isinstance(train, dict) else None
    if not isinstance(vehicles, list) or not all(isinstance(v, str) for v in vehicles):
        return data  # case validation names what is wrong
    return {**data, "train": {**train, "vehicles": [resolve_vehicle_entry(v, base_dir) for v in vehicles]}}


def _figure_options(table, where: str) -> tuple[float | None, float]:
    if not isinstance(table, dict):
        raise InputError(f"{where}: figures = {table!r}: expected a table with {', '.join(FIGURE_KEYS)}")
    for key in table:
        if key not in FIGURE_KEYS:
            raise InputError(f"{where}: figures.{key}: unknown key; allowed {', '.join(FIGURE_KEYS)}")
    psd_time = table.get("psd_time")
    if psd_time is not None and not (_is_number(psd_time) and math.isfinite(psd_time) and psd_time >= 0):
        raise InputError(f"{where}: figures.psd_time = {psd_time!r}: expected a time >= 0 (s)")
    omega_max = table.get("omega_max", DEFAULT_PSD_OMEGA_MAX)
    if not (_is_number(omega_max) and math.isfinite(omega_max) and omega_max > 0):
        raise InputError(f"{where}: figures.omega_max = {omega_max!r}: expected a frequency > 0 (rad/s)")
    return (None if psd_time is None else float(psd_time)), float(omega_max)


def _check_paths(paths: list[str], where: str) -> None:
    for path in paths:
        parts = path.split(".")
        if not path or any(not part for part in parts):
            raise InputError(f'{where}: axes."{path}": expected a dotted case-field path such as '
                             '"train.speed_kmh"')
    for a, b in itertools.permutations(paths, 2):
        if b.startswith(a + "."):
            raise InputError(f'{where}: axes."{a}" and axes."{b}": one field contains the other; '
                             "sweep either the table or its fields")
    fields = {tuple(p.split(".")) for p in paths}
    for one, other in EXCLUSIVE_FIELDS.items():
        if one in fields and other in fields:
            raise InputError(f'{where}: axes."{".".join(one)}" and axes."{".".join(other)}": '
                             "both set the train speed; sweep one of them")


def _with(base: dict, values: dict, where: str) -> dict:
    """A deep copy of ``base`` with every ``path → value`` written in, creating missing tables."""
    data = _deep_copy(base)
    for path, value in values.items():
        parts = path.split(".")
        table = data
        for depth, part in enumerate(parts[:-1]):
            inner = table.setdefault(part, {})
            if not isinstance(inner, dict):
                prefix = ".".join(parts[: depth + 1])
                raise InputError(f'{where}: axes."{path}": the case field {prefix} = {_show(inner)} is '
                                 "not a table, so it has no field " + ".".join(parts[depth + 1:]))
            table = inner
        other = EXCLUSIVE_FIELDS.get(tuple(parts))
        if other is not None and len(parts) == 2:
            table.pop(other[1], None)
        table[parts[-1]] = _deep_copy(value)
    return data


def _validate(data: dict, where: str) -> "Case":
    try:
        return case_from_dict(_deep_copy(data), where)
    except InputError as error:
        raise InputError(str(error)) from None


def _source_parts(cases: list[tuple[dict, "Case"]]) -> dict[int, list[int]]:
    """For every case with several sources whose one-source versions (the same case up to
    ``excitation.sources``) are all in the sweep: its index → their indices, in its source order."""
    keys = []
    for data, case in cases:
        rest = _deep_copy(data)
        rest.pop("case", None)
        rest.get("excitation", {}).pop("sources", None)
        keys.append((parameter_digest(rest), case.sources))
    index = {key: i for i, key in enumerate(keys)}
    parts = {}
    for i, (physics, sources) in enumerate(keys):
        members = [index.get((physics, (source,))) for source in sources]
        if len(sources) > 1 and None not in members:
            parts[i] = members
    return parts


def _dimension_names(paths: list[str]) -> dict[str, str]:
    short = {path: _identifier(path.split(".")[-1]) for path in paths}
    counts = {name: list(short.values()).count(name) for name in short.values()}
    names = {}
    for path in paths:
        name = short[path]
        if counts[name] > 1 or name in RESERVED_DIMS:
            name = _identifier(path.replace(".", "_"))
        names[path] = name
    return names


def _axis(path: str, values: list, dim: str, where: str, mode: str) -> Axis:
    labels = tuple(_value_label(value, index) for index, value in enumerate(values))
    if all(_as_float(value) is not None for value in values):
        coordinate = np.array([_as_float(value) for value in values], dtype=float)
    elif all(isinstance(value, str) for value in values) or all(_is_name_list(value) for value in values):
        coordinate = np.array(["+".join(v) if isinstance(v, list) else v for v in values], dtype=object)
    else:
        coordinate = np.array([json.dumps(_json_value(v), sort_keys=True) for v in values], dtype=object)
    if mode == "product":
        keys = [float(c) if coordinate.dtype.kind == "f" else str(c) for c in coordinate]
        repeated = sorted({labels[i] for i, key in enumerate(keys) if keys.count(key) > 1})
        if repeated:
            raise InputError(f'{where}: axes."{path}": the value {repeated[0]} repeats; expected distinct values')
    return Axis(path=path, values=tuple(values), labels=labels, dim=dim, coordinate=coordinate)


def parameter_digest(data: dict) -> str:
    """Hex digest of a resolved case table's parameters: everything but the ``[case]`` table
    (name, description), integers as floats, ``"inf"`` as infinity; so 600 and 600.0 are one case."""
    canonical = {key: value for key, value in data.items() if key != "case"}
    text = json.dumps(_canonical(canonical), sort_keys=True, allow_nan=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:DIGEST_LENGTH]


def _canonical(value):
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str) and value.strip().lower() in _INFINITY_WORDS:
        return math.inf
    return value


def _deep_copy(value):
    if isinstance(value, dict):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_deep_copy(v) for v in value]
    return value


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _as_float(value) -> float | None:
    if _is_number(value):
        return float(value)
    if isinstance(value, str) and value.strip().lower() in _INFINITY_WORDS:
        return math.inf
    return None


def _is_name_list(value) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def _value_label(value, index: int) -> str:
    number = _as_float(value)
    if number is not None:
        return "inf" if math.isinf(number) else f"{number:g}"
    if isinstance(value, str):
        return value
    if _is_name_list(value):
        return "+".join(value)
    return f"v{index}"


def _json_value(value):
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _json_value(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return value


def _show(value) -> str:
    return json.dumps(_json_value(value), ensure_ascii=False) if not isinstance(value, float) else f"{value:g}"


def _identifier(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_]", "_", text)
    return name if name[:1].isalpha() or name[:1] == "_" else f"axis_{name}"


def _sanitise(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", text)


# --------------------------------------------------------------------------------------------
# One case: the task
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CaseTask:
    """What a worker needs to run one case: its resolved table and TOML text, its digest and
    the directory to write (absolute)."""

    name: str
    label: str
    digest: str
    data: dict
    text: str
    directory: str


@dataclass(frozen=True)
class CaseOutcome:
    """A task's report: ``error`` None when the case finished (its result is on disk),
    ``wall_time_s`` (s), the warnings the run raised, the worker's host name."""

    name: str
    label: str
    wall_time_s: float
    warnings: tuple[str, ...] = ()
    error: str | None = None
    details: str = ""
    host: str = ""


def run_case_task(task: CaseTask) -> CaseOutcome:
    """Run one case by PEM and write its result directory (``case.toml``, then the result of
    :func:`~tbsym.solve.results.write_results`, atomic, ``results.nc`` last). Never raises for
    the case's own failures: they come back in :attr:`CaseOutcome.error`."""
    import socket

    from tbsym.solve.runner import run_pem_case

    start = clock.perf_counter()
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            case = case_from_dict(_deep_copy(task.data), f"case {task.label}", task.text)
            response = run_pem_case(case)
        _write_case(task, response)
        error, details = None, ""
    except Exception as exception:  # reported per case; the other cases go on
        error = f"{type(exception).__name__}: {exception}".splitlines()[0]
        details = traceback.format_exc()
    return CaseOutcome(
        name=task.name, label=task.label, wall_time_s=clock.perf_counter() - start,
        warnings=tuple(dict.fromkeys(str(w.message) for w in caught)), error=error, details=details,
        host=socket.gethostname(),
    )


def _write_case(task: CaseTask, response) -> None:
    """The case directory: ``case.toml``, then the result (``results.nc`` last) with the digest."""
    from tbsym.solve.results import write_results

    response.attrs[DIGEST_ATTRIBUTE] = task.digest
    response.attrs["sweep_case_label"] = task.label
    directory = Path(task.directory)
    directory.mkdir(parents=True, exist_ok=True)
    _atomic_write_text(directory / CASE_FILE, task.text)
    write_results(response, directory)


def merge_case_task(task: CaseTask, part_directories: Sequence[Path | None]) -> CaseOutcome:
    """Write the result of a case with several sources as the merge of its finished one-source
    cases (:func:`~tbsym.solve.runner.merge_source_runs`); an error outcome when a part is missing."""
    from tbsym.solve.results import read_results
    from tbsym.solve.runner import merge_source_runs

    start = clock.perf_counter()
    if any(directory is None for directory in part_directories):
        return CaseOutcome(task.name, task.label, 0.0,
                           error="not computed: a one-source case it merges did not finish")
    try:
        parts = [read_results(directory) for directory in part_directories]
        response = merge_source_runs(parts, task.text, {
            "merged_from": " ".join(Path(directory).name for directory in part_directories),
            "parts_wall_time_s": float(sum(float(part.attrs.get("wall_time_s", math.nan)) for part in parts)),
            "case_name": task.data.get("case", {}).get("name", task.label),
        })
        response.wall_time_s = clock.perf_counter() - start
        _write_case(task, response)
        error, details = None, ""
    except Exception as exception:  # reported per case, as a computed case's failure
        error = f"{type(exception).__name__}: {exception}".splitlines()[0]
        details = traceback.format_exc()
    return CaseOutcome(task.name, task.label, clock.perf_counter() - start, error=error, details=details)


def finished(directory: str | Path, digest: str) -> bool:
    """True when ``directory`` holds a complete result (``results.nc``, written last) of the
    case with this parameter digest."""
    path = Path(directory) / "results.nc"
    if not path.is_file():
        return False
    from scipy.io import netcdf_file

    from tbsym.solve.netcdf_files import ENGINE_ERRORS

    try:
        with netcdf_file(path, "r") as handle:  # memory-mapped: only the header is read
            recorded = getattr(handle, DIGEST_ATTRIBUTE, None)
    except ENGINE_ERRORS:  # unreadable: not finished
        return False
    if isinstance(recorded, bytes):
        recorded = recorded.decode("utf-8", "replace")
    return recorded == digest


def finished_directory(cases_dir: Path, case: SweepCase) -> Path | None:
    """The directory holding a finished result of ``case``: its own, or one of another sweep
    with the same parameters (same digest)."""
    own = cases_dir / case.name
    if finished(own, case.digest):
        return own
    for other in sorted(cases_dir.glob(f"*-{case.digest}")):
        if other != own and finished(other, case.digest):
            return other
    return None


def _atomic_write_text(path: Path, text: str) -> None:
    with staged_file(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


# --------------------------------------------------------------------------------------------
# Running a sweep
# --------------------------------------------------------------------------------------------


class SweepFailed(Exception):
    """Some cases failed; the finished ones are on disk and a re-run computes only the rest."""

    def __init__(self, failures: list[CaseOutcome], out: Path):
        self.failures = failures
        self.out = out
        first = failures[0]
        super().__init__(
            f"{len(failures)} case(s) failed (first: {first.label}: {first.error}); the finished cases are "
            f"kept in {out / CASES_SUBDIR}, re-run the sweep to compute the rest"
        )


@dataclass
class SweepRun:
    """What :func:`run_sweep` did: the case directory of every case (in sweep order), which
    were computed and which skipped as finished, the executor used ("serial", "local cluster,
    N workers" or "scheduler ADDRESS"), the task outcomes, the files written and the wall time (s)."""

    sweep: Sweep
    out: Path
    directories: list[Path]
    computed: list[str]
    skipped: list[str]
    executor: str
    outcomes: list[CaseOutcome] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    on_case: Callable[[CaseOutcome, int, int], None] | None = None,
    on_start: Callable[[int, int, str], None] | None = None,
    figures: bool = True,
) -> SweepRun:
    """Run every unfinished case of ``sweep`` into ``OUT/cases`` and write ``OUT/sweep.nc`` and
    the figures.

    ``scheduler``: address of a running Dask scheduler (else a LocalCluster of ``workers``
    single-threaded processes, default one per CPU, at most one per pending case).
    ``serial``: run in-process without Dask (also the fallback when Dask is not installed).
    ``on_start(n_pending, n_total, executor)`` is called once before the first task,
    ``on_case(outcome, n_done, n_total)`` after every case (skipped cases count as done).
    Raises InputError for a bad ``scheduler``/``workers`` or an ``OUT`` in use, and
    :class:`SweepFailed` (after every case has had its chance) if any case failed.
    """
    start = clock.perf_counter()
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InputError(f"--workers = {workers!r}: expected an integer >= 1")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory; expected the sweep's output directory")
    cases_dir = out / CASES_SUBDIR
    created = not out.exists()
    try:
        cases_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"{out}: cannot create the output directory ({error.strerror or error})") from None

    with _exclusive(out):
        _remove_partial_writes(cases_dir)
        directories: list[Path] = []
        tasks: list[CaseTask] = []
        merges: list[tuple[CaseTask, tuple[str, ...]]] = []
        skipped: list[str] = []
        for case in sweep.cases:
            done = finished_directory(cases_dir, case)
            if done is not None:
                directories.append(done)
                skipped.append(case.name)
                continue
            directory = cases_dir / case.name
            directories.append(directory)
            task = CaseTask(case.name, case.label, case.digest, case.data, case.text, str(directory.resolve()))
            if case.parts:
                merges.append((task, case.parts))
            else:
                tasks.append(task)

        total = len(sweep.cases)
        executor = "nothing to compute"
        outcomes: list[CaseOutcome] = []
        done_count = len(skipped)

        def report(outcome: CaseOutcome) -> None:
            nonlocal done_count
            done_count += 1
            outcomes.append(outcome)
            if on_case is not None:
                on_case(outcome, done_count, total)

        if tasks:
            try:
                run_tasks, executor = _executor(scheduler, workers, serial, len(tasks))
            except InputError:
                if created:  # leave no empty OUT behind a scheduler that cannot be reached
                    _remove_empty_output(out)
                raise
            if on_start is not None:
                on_start(len(tasks) + len(merges), total, executor)
            run_tasks(tasks, report)
        elif on_start is not None:
            on_start(len(merges), total, executor)
        by_name = {case.name: case for case in sweep.cases}
        for task, parts in merges:  # after their parts: reading and adding, in-process
            report(merge_case_task(task, [finished_directory(cases_dir, by_name[part]) for part in parts]))

        failures = [outcome for outcome in outcomes if outcome.error is not None]
        for outcome in outcomes:
            if outcome.error is None and not finished(cases_dir / outcome.name, _digest_of(sweep, outcome.name)):
                failures.append(CaseOutcome(
                    outcome.name, outcome.label, outcome.wall_time_s, outcome.warnings,
                    error=f"the worker on {outcome.host} finished, but {cases_dir / outcome.name} holds no result "
                          "here: OUT must be on a file system the workers share",
                ))
        if failures:
            raise SweepFailed(failures, out)

        dataset = combine(sweep, directories)
        files = [write_sweep_dataset(dataset, out / SWEEP_FILE)]
        if figures:
            from tbsym.solve.sweep_figures import plot_sweep

            files += plot_sweep(dataset, out / FIGURES_SUBDIR)
    return SweepRun(
        sweep=sweep, out=out, directories=directories,
        computed=[outcome.name for outcome in outcomes], skipped=skipped, executor=executor,
        outcomes=outcomes, files=files, wall_time_s=clock.perf_counter() - start,
    )


def _digest_of(sweep: Sweep, name: str) -> str:
    return next(case.digest for case in sweep.cases if case.name == name)


@contextlib.contextmanager
def _exclusive(out: Path):
    """Hold an advisory lock on ``OUT`` (released when the process ends, however it ends)."""
    import fcntl

    handle = open(out / LOCK_FILE, "a+")
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError(f"{out}: another sweep is writing into this directory; wait for it or use "
                             "another --out") from None
        yield
    finally:
        handle.close()


def _remove_empty_output(out: Path) -> None:
    """Remove ``OUT`` if it holds nothing but the lock and an empty ``cases``."""
    cases_dir = out / CASES_SUBDIR
    if cases_dir.is_dir() and not any(cases_dir.iterdir()) and {p.name for p in out.iterdir()} <= {
            CASES_SUBDIR, LOCK_FILE}:
        cases_dir.rmdir()
        (out / LOCK_FILE).unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            out.rmdir()


def _remove_partial_writes(cases_dir: Path) -> None:
    """Staging directories of writes a killed sweep left behind (nobody else writes here: the
    lock is ours)."""
    for stale in itertools.chain(cases_dir.glob(".*.tbsym-partial-*"), cases_dir.glob("*/.tbsym-partial-*")):
        shutil.rmtree(stale, ignore_errors=True)
    for stale in cases_dir.glob(f"*/.{CASE_FILE}.*"):
        with contextlib.suppress(OSError):
            stale.unlink()


def _executor(scheduler: str | None, workers: int | None, serial: bool, n_tasks: int):
    """``(run(tasks, report), description)``: Dask when available and not ``serial``."""
    if serial:
        if scheduler is not None:
            raise InputError("--serial and --scheduler exclude each other")
        return _run_serial, "serial, in-process"
    try:
        import distributed  # noqa: F401
    except ImportError:
        if scheduler is not None:
            raise InputError(f"--scheduler {scheduler}: Dask is not installed; "
                             "pip install 'tbsym[distributed]'") from None
        return _run_serial, "serial, in-process (Dask not installed)"
    if scheduler is not None:
        client = _connect(scheduler)
        return _dask_runner(client, None), f"Dask scheduler {scheduler}"
    n_workers = min(workers or os.cpu_count() or 1, n_tasks)
    return _dask_runner(None, n_workers), f"Dask LocalCluster, {n_workers} worker process(es)"


def _run_serial(tasks: list[CaseTask], report: Callable[[CaseOutcome], None]) -> None:
    for task in tasks:
        report(run_case_task(task))


def _connect(address: str):
    """A Client of the scheduler at ``address`` with a worker; InputError within about 10 s
    when it cannot be reached or has no workers. A TCP/TLS address is probed with a plain socket
    first, so that an unreachable one never leaves a half-made Client behind."""
    from distributed import Client
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme == "tcp":
            host, port = parse_host_port(location, 8786)
    except ValueError as error:
        raise InputError(f"--scheduler {address}: not a scheduler address ({error}); "
                         "expected e.g. tcp://host:8786") from None
    if scheme == "tcp":
        address = f"tcp://{location}" if ":" in location.rsplit("]", 1)[-1] else f"tcp://{location}:{port}"
        _probe(address, host, port)
    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except Exception as error:  # OSError (timeout, refused), or a peer that is not a scheduler
        raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler within "
                         f"{CONNECT_TIMEOUT_S:g} s ({type(error).__name__}: "
                         f"{str(error).splitlines()[0][:160] if str(error) else 'no message'})") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except Exception:
        with contextlib.suppress(Exception):
            client.close(timeout=2)
        raise InputError(f"--scheduler {address}: the scheduler has no workers (none joined within "
                         f"{WORKER_WAIT_S:g} s); start `dask worker {address}`") from None
    return client


def _probe(address: str, host: str, port: int) -> None:
    """InputError unless a Dask scheduler answers at the TCP ``address`` within
    CONNECT_TIMEOUT_S. A bare comm (no Client) asks for its identity, in a thread with an overall
    timeout (name resolution included): a refused, silent or foreign peer never leaves a
    half-made Client behind, whose finaliser would wait another 10 s."""
    import asyncio
    import socket
    from concurrent.futures import ThreadPoolExecutor
    from concurrent.futures import TimeoutError as Timeout

    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=CONNECT_TIMEOUT_S)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), CONNECT_TIMEOUT_S)
        finally:
            comm.abort()

    def probe():
        # A refusal is final: say so at once rather than let Dask retry until its timeout.
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
        return asyncio.run(identity())

    pool = ThreadPoolExecutor(max_workers=1)
    try:
        reply = pool.submit(probe).result(timeout=CONNECT_TIMEOUT_S + 1.0)
    except Timeout:
        raise InputError(f"--scheduler {address}: no answer within {CONNECT_TIMEOUT_S:g} s; "
                         "is a Dask scheduler running there?") from None
    except Exception as error:  # OSError (refused, unknown host, timed out), or a foreign peer's bytes
        reason = (str(error).splitlines() or [""])[0][:160] or type(error).__name__
        if isinstance(error, (OSError, asyncio.TimeoutError)):
            raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler ({reason})") from None
        raise InputError(f"--scheduler {address}: the peer does not speak Dask's protocol, not a scheduler "
                         f"({type(error).__name__}: {reason})") from None
    finally:
        pool.shutdown(wait=False)
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise InputError(f"--scheduler {address}: the peer is not a Dask scheduler "
                         f"(it says it is {reply.get('type') if isinstance(reply, dict) else type(reply).__name__})")


def _dask_runner(client, n_workers: int | None):
    def run(tasks: list[CaseTask], report: Callable[[CaseOutcome], None]) -> None:
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        own = client
        futures: dict = {}
        try:
            if own is None:
                # Started with SIGINT held: a Ctrl-C meanwhile would leave a half-started cluster
                # for Dask's exit hook to trip over, so it is acted on once the cluster stands. The
                # cluster's threads, and so its worker processes, inherit the blocked SIGINT: a
                # Ctrl-C at the terminal reaches this process alone, which shuts the cluster down.
                # The resource tracker unblocks SIGINT in the thread that starts it: started here,
                # it is not started again in Dask's loop thread.
                from multiprocessing import resource_tracker

                resource_tracker.ensure_running()
                with _sigint_held():
                    cluster = LocalCluster(
                        n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        # the scheduler's HTTP server on a free port: the default 8787 of another
                        # Dask cluster on this machine would make it warn
                        scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR,
                    )
                    own = Client(cluster, set_as_default=False)
            token = uuid.uuid4().hex[:8]
            futures = {own.submit(run_case_task, task, key=f"tbsym-case-{task.name}-{token}", pure=False): task
                       for task in tasks}
            for future in as_completed(futures, loop=own.loop):
                task = futures[future]
                try:
                    outcome = future.result()
                except Exception as error:  # the worker died (KilledWorker) or the task was lost
                    outcome = CaseOutcome(task.name, task.label, math.nan,
                                          error=f"{type(error).__name__}: {str(error).splitlines()[0][:200]}")
                report(outcome)
        finally:
            # A second Ctrl-C must not cut the shutdown short: a cluster closed halfway leaves
            # worker processes and their semaphores behind.
            with _sigint_held():
                _shut_down(own, cluster, futures)

    return run


def _shut_down(client, cluster, futures: dict) -> None:
    """Close what :func:`_dask_runner` opened. An interrupted sweep's unfinished tasks are
    cancelled first, so that a shared scheduler does not go on with them, and the workers of our
    own cluster are stopped at once, their running cases with them."""
    unfinished = [future for future in futures if not future.done()]
    if client is not None:
        if unfinished:
            with contextlib.suppress(Exception):
                client.cancel(unfinished, force=True)
        with contextlib.suppress(Exception):
            client.close(timeout=10)
    if cluster is not None:
        with contextlib.suppress(Exception):
            if unfinished:
                cluster.sync(_stop_workers, cluster)
            cluster.close(timeout=10)


async def _stop_workers(cluster) -> None:
    """Close the nannies of ``cluster`` at once: a worker busy with a case is given
    WORKER_STOP_S instead of Dask's 5 s before it is terminated."""
    import asyncio

    await asyncio.gather(*(nanny.close(timeout=WORKER_STOP_S, reason="tbsym sweep interrupted")
                           for nanny in list(cluster.workers.values())), return_exceptions=True)


@contextlib.contextmanager
def _sigint_held():
    """Run the block with SIGINT blocked in this thread (threads and processes started in it
    inherit the mask) and caught, then deliver a SIGINT that came meanwhile as if it came now.
    Only the main thread receives Python's signals; elsewhere the block runs as it is."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is None:
        yield  # None: a handler not set from Python, which could not be put back
        return
    came: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: came.append(number))
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a blocked SIGINT is delivered here, to the catcher
        signal.signal(signal.SIGINT, previous)
    if came:
        signal.raise_signal(signal.SIGINT)  # with the previous handler: KeyboardInterrupt by default


# --------------------------------------------------------------------------------------------
# The combined Dataset
# --------------------------------------------------------------------------------------------


def combine(sweep: Sweep, directories: Sequence[str | Path]) -> "xarray.Dataset":
    """The Dataset of ``sweep.nc`` (layout in the module docstring) from the finished result
    directories of the sweep's cases, in the order of ``sweep.cases``."""
    import xarray as xr

    from tbsym import __version__
    from tbsym.solve.results import PSD_CONVENTION, read_results

    if len(directories) != len(sweep.cases):
        raise ValueError(f"combine: {len(directories)} directories for {len(sweep.cases)} cases")
    results = [read_results(directory) for directory in directories]
    sources = _union(str(s) for ds in results for s in ds["source"].values if str(s) != COMBINED) + [COMBINED]
    outputs = _union(str(o) for ds in results for o in ds["output"].values)
    units = {}
    for ds in results:
        for output, unit in zip(ds["output"].values, ds["unit"].values):
            units.setdefault(str(output), str(unit))
    n_steps = max(ds.sizes["time"] for ds in results)
    n_freq = max((ds.sizes["omega"] for ds in results if "psd" in ds), default=0)
    n_cases, n_sources, n_outputs = len(results), len(sources), len(outputs)

    max_sd = np.full((n_cases, n_sources, n_outputs), np.nan)
    t_max = np.full_like(max_sd, np.nan)
    sd = np.full((n_cases, n_sources, n_outputs, n_steps), np.nan)
    time = np.full((n_cases, n_steps), np.nan)
    psd_at = np.full((n_cases, n_sources, n_outputs, n_freq), np.nan)
    omega = np.full((n_cases, n_freq), np.nan)
    psd_at_time = np.full((n_cases, n_outputs), np.nan)
    wall = np.array([float(ds.attrs.get("wall_time_s", np.nan)) for ds in results])
    for i, ds in enumerate(results):
        si = [sources.index(str(s)) for s in ds["source"].values]
        oi = [outputs.index(str(o)) for o in ds["output"].values]
        nt = ds.sizes["time"]
        time[i, :nt] = ds["time"].values
        max_sd[i][np.ix_(si, oi)] = ds["max_sd"].transpose("source", "output").values
        t_max[i][np.ix_(si, oi)] = ds["t_max"].transpose("source", "output").values
        sd[i][np.ix_(si, oi, range(nt))] = ds["sd"].transpose("source", "output", "time").values
        if "psd" in ds:
            nw = ds.sizes["omega"]
            omega[i, :nw] = ds["omega"].values
            kept = ds["psd_time"].values
            psd = ds["psd"].transpose("source", "output", "omega", "psd_time").values
            for k, output in enumerate(ds["output"].values):
                wanted = sweep.psd_time if sweep.psd_time is not None else float(
                    ds["t_max"].sel(source=COMBINED, output=output))
                j = int(np.argmin(np.abs(kept - wanted)))
                psd_at_time[i, oi[k]] = kept[j]
                psd_at[i, si, oi[k], :nw] = psd[:, k, :, j]

    dims = sweep.dims
    shape = sweep.shape
    order = _case_order(sweep)

    def arranged(array):
        return array[order].reshape(*shape, *array.shape[1:])

    coords: dict[str, Any] = {}
    if sweep.mode == "product":
        for axis in sweep.axes:
            coords[axis.dim] = (axis.dim, axis.coordinate, {"field": axis.path})
    else:
        for axis in sweep.axes:
            coords[axis.dim] = ("case", axis.coordinate, {"field": axis.path})
    coords["source"] = ("source", np.array(sources, dtype=object))
    coords["output"] = ("output", np.array(outputs, dtype=object))
    coords["time"] = ((*dims, "step"), arranged(time), {"units": "s", "long_name": "time of each case's steps"})
    coords["omega"] = ((*dims, "frequency"), arranged(omega), {"units": "rad/s",
                                                               "long_name": "each case's frequency grid"})
    case_dims = (*dims, "source", "output")
    data_vars = {
        "max_sd": (case_dims, arranged(max_sd), {"long_name": "maximum of sd over time", "units_from": "unit"}),
        "t_max": (case_dims, arranged(t_max), {"long_name": "time of max_sd", "units": "s"}),
        "sd": ((*case_dims, "step"), arranged(sd), {"long_name": "standard deviation", "units_from": "unit"}),
        "psd_at": ((*case_dims, "frequency"), arranged(psd_at), {
            "long_name": "two-sided PSD at psd_at_time", "units_from": "unit, squared, per rad/s",
            "convention": PSD_CONVENTION}),
        "psd_at_time": ((*dims, "output"), arranged(psd_at_time), {
            "long_name": "time of psd_at: kept PSD time nearest to "
                         + ("the sweep's figures.psd_time" if sweep.psd_time is not None
                            else "the case's time of maximum combined sd of the output"),
            "units": "s"}),
        "wall_time_s": (dims, arranged(wall), {"long_name": "wall time of the case's run", "units": "s"}),
        "case_dir": (dims, arranged(np.array([Path(d).name for d in directories], dtype=object)),
                     {"long_name": "the case's directory under OUT/cases"}),
        "unit": ("output", np.array([units[o] for o in outputs], dtype=object), {"long_name": "SI unit of the output"}),
    }
    attrs = {
        "sweep_name": sweep.name,
        "sweep_description": sweep.description,
        "sweep_toml": sweep.text,
        "sweep_mode": sweep.mode,  # not "mode": scipy.io.netcdf_file keeps attributes as its own attributes
        "axes": json.dumps({axis.dim: axis.path for axis in sweep.axes}),
        "base_source": sweep.base_source,
        "base_toml": toml_text(sweep.base),
        "tbsym_version": __version__,
        "psd_convention": PSD_CONVENTION,
        "time_layout": TIME_LAYOUT,
        "figures_omega_max": sweep.omega_max,
    }
    return xr.Dataset(data_vars=data_vars, coords=coords, attrs=attrs)


def _case_order(sweep: Sweep) -> np.ndarray:
    """Indices of ``sweep.cases`` in C order of ``sweep.shape`` (they are already; checked)."""
    if sweep.mode == "list":
        return np.array([case.position[0] for case in sweep.cases])
    flat = np.ravel_multi_index(np.array([case.position for case in sweep.cases]).T, sweep.shape)
    order = np.empty_like(flat)
    order[flat] = np.arange(flat.size)
    return order


def _union(names: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(names))


def write_sweep_dataset(dataset: "xarray.Dataset", path: str | Path) -> Path:
    """Write ``dataset`` to ``path`` (netCDF3, scipy engine) through a temporary file: a crash
    leaves the previous file or none."""
    path = Path(path)
    with staged_file(path) as temporary:
        dataset.to_netcdf(temporary, engine="scipy")
    return path


def read_sweep(out: str | Path) -> "xarray.Dataset":
    """The Dataset of ``OUT/sweep.nc``, loaded into memory; InputError naming ``OUT`` if absent
    and naming the file when it is not a readable ``sweep.nc`` of tbsym."""
    from tbsym.solve.netcdf_files import json_attribute, read_netcdf, require_contents

    path = Path(out) / SWEEP_FILE
    if not path.is_file():
        raise InputError(f"{out}: no {SWEEP_FILE}; expected the --out directory of a finished `tbsym sweep`")
    what, expected = "tbsym sweep result", "the sweep.nc that `tbsym sweep` writes"
    dataset = read_netcdf(path, what, expected)
    require_contents(dataset, path, what, expected, attributes=("sweep_name", "axes", "base_toml"),
                     variables=SWEEP_VARIABLES)
    axes = json_attribute(dataset, "axes", path, what, expected)
    if not isinstance(axes, dict) or not axes or not all(isinstance(v, str) for v in axes.values()):
        raise InputError(f"{path}: not a {what}: its attribute axes = {dataset.attrs['axes'][:60]!r} is not a "
                         f"table of dimension → field path; expected {expected}")
    require_contents(dataset, path, what, expected, variables=list(axes))
    return dataset


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def sweep_axes(dataset: "xarray.Dataset") -> dict[str, str]:
    """Dimension (or, in list mode, coordinate) name → field path of every axis of ``dataset``."""
    return json.loads(dataset.attrs["axes"])


def varying_axes(dataset: "xarray.Dataset") -> list[str]:
    """The axes of ``dataset`` with more than one value."""
    names = sweep_axes(dataset)
    return [name for name in names if len(np.unique(dataset[name].values.astype(str))) > 1]
