"""Sweep files: read and validate a sweep into its axes and cases (each resolved and hashed).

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
    psd_time = 8.0                        # s: the time of the PSD figures (default: see sweep_dataset)
    omega_max = 40.0                      # rad/s: upper end of the PSD figures' frequency axis

Every case is the base with the axis values written into it (``train.speed_kmh`` replaces a base
``train.speed`` and vice versa), validated by :func:`tbsym.solve.config.case.case_from_dict`. An axis
naming a field the case does not have, an empty axis, unequal lengths in list mode, repeated
values: one one-line :class:`InputError` naming the sweep file and every such axis and field
(``FILE: N invalid field(s): axes."train.speed_kmh" = -5: train.speed_kmh = -5: expected …; …``).

Independent sources (Eq. 41): when a case with several sources has all its one-source versions
(the same case up to ``excitation.sources``) in the sweep, those get its time step (their
``analysis.dt`` is set to it unless the case sets one) and the case records their names in
:attr:`SweepCase.parts`, to be written as their merge (see :mod:`tbsym.solve.study.sweep`).

Only numpy is imported at module level.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tbsym.validation import Errors, InputError
from tbsym.solve.io.files import read_toml
from tbsym.solve.config.case import CASES_DIR, Case, case_from_dict, resolve_vehicle_entry
from tbsym.solve.methods.runner import default_step
from tbsym.solve.io.toml_writer import toml_text

SWEEPS_DIR = Path(__file__).resolve().parents[2] / "data" / "sweeps"
MODES = ("product", "list")
SWEEP_KEYS = ("name", "description", "base", "mode", "axes", "figures")
FIGURE_KEYS = ("psd_time", "omega_max")
DIGEST_LENGTH = 12
LABEL_LENGTH = 80
DEFAULT_PSD_OMEGA_MAX = 40.0  # rad/s: past the 5th lateral bridge mode (22.6 rad/s), as Figs. 9–10
# Writing one of a pair replaces the other: a case has one speed.
EXCLUSIVE_FIELDS = {("train", "speed"): ("train", "speed_kmh"), ("train", "speed_kmh"): ("train", "speed")}
RESERVED_DIMS = ("case", "source", "output", "step", "frequency")
_INFINITY_WORDS = ("inf", "+inf", "infinity", "+infinity")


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
    Raises one one-line InputError naming ``where`` and every offending key, axis or case field
    (the sweep's own keys and its base first, then every axis value alone, then the cases)."""
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a table")
    errors = Errors(where)
    errors.keys(data, SWEEP_KEYS, "")
    name = data.get("name", Path(where).stem)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            errors.add(f"{key} = {value!r}: expected a string")
    mode = errors.choice(data, "mode", "", "product", MODES)
    found = errors.delegate(_base_case, data.get("base", "sect61"), Path(base_dir))
    base, base_source = found if found is not None else (None, "")
    psd_time, omega_max = _figure_options(data.get("figures", {}), errors)
    axes = _axes(data.get("axes"), mode, errors)
    # The base alone, then every axis value alone: an error names the base or the one axis value.
    if base is not None and errors.delegate(_validate, base, prefix=f"base ({base_source})") is not None \
            and axes is not None:
        for axis in axes:
            for value in axis.values:
                errors.delegate(_validate_value, base, axis.path, value, prefix=f'axes."{axis.path}" = {_show(value)}')
    errors.raise_if_any()

    if mode == "product":
        positions = list(itertools.product(*(range(len(axis.values)) for axis in axes)))
    else:
        positions = [(i,) * len(axes) for i in range(len(axes[0].values))]
    drafts = []
    for position in positions:
        values = {axis.path: axis.values[i] for axis, i in zip(axes, position)}
        label = "_".join(f"{axis.dim}={axis.labels[i]}" for axis, i in zip(axes, position))
        resolved = errors.delegate(_with, base, values, prefix=f"case {label}")
        case = None if resolved is None else errors.delegate(_validate, resolved, prefix=f"case {label}")
        drafts.append((position, values, label, resolved, case))
    errors.raise_if_any()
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
            errors.add(f"cases {seen[digest]} and {label} are the same case; expected distinct axis values")
            continue
        seen[digest] = label
        meta = resolved.get("case", {})
        described = f"case {label} of the sweep {name}"
        if meta.get("description"):
            described += f"; base: {meta['description']}"
        resolved["case"] = {**meta, "name": f"{name} {label}", "description": described}
        if errors.delegate(_validate, resolved, prefix=f"case {label}") is None:
            continue
        case_text = (f"# case {label} of the sweep {name} ({where}); base {base_source}\n"
                     + toml_text(resolved))
        cases.append(SweepCase(
            position=position if mode == "product" else (position[0],),
            values=values, data=resolved, label=label, digest=digest,
            name=f"{_sanitise(label)[:LABEL_LENGTH]}-{digest}", text=case_text,
        ))
    errors.raise_if_any()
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


def _axes(raw_axes, mode: str, errors: Errors) -> tuple[Axis, ...] | None:
    """The ``[axes]`` table as axes, or None with what is wrong recorded in ``errors``."""
    if raw_axes is None:
        errors.add("no [axes] table; expected one naming at least one case field and its "
                   'values, e.g. [axes] "train.speed_kmh" = [100, 180, 260]')
        return None
    if not isinstance(raw_axes, dict) or not raw_axes:
        errors.add(f"axes = {raw_axes!r}: expected a table of at least one "
                   '"dotted.field.path" = [values]')
        return None
    before = len(errors)
    paths = list(raw_axes)
    _check_paths(paths, errors)
    for path, values in raw_axes.items():
        if not isinstance(values, list):
            errors.add(f'axes."{path}" = {values!r}: expected a list of values')
        elif not values:
            errors.add(f'axes."{path}" = []: empty axis; expected at least one value')
    if len(errors) > before:
        return None
    if mode == "list":
        lengths = {path: len(values) for path, values in raw_axes.items()}
        if len(set(lengths.values())) > 1:
            listed = ", ".join(f'"{p}" has {n}' for p, n in lengths.items())
            errors.add(f"mode = 'list': expected axes of equal length; {listed}")
    dims = _dimension_names(paths)
    axes = tuple(errors.delegate(_axis, path, values, dims[path], mode) for path, values in raw_axes.items())
    return None if len(errors) > before else axes


def _base_case(base, base_dir: Path) -> tuple[dict, str]:
    """The base case table and where it came from; vehicle files it names are made absolute from
    its own folder (the sweep file's for an inline base), as ``tbsym run`` resolves them."""
    if isinstance(base, dict):
        return _with_vehicle_paths(base, base_dir), "inline [base]"
    if not isinstance(base, str) or not base:
        raise InputError(f"base = {base!r}: expected a case name, a case file path or a [base] table")
    candidate = base_dir / base
    builtin = CASES_DIR / f"{base}.toml"
    if candidate.is_file():
        path = candidate
    elif not base.endswith(".toml") and "/" not in base and builtin.is_file():
        path = builtin
    else:
        names = ", ".join(sorted(p.stem for p in CASES_DIR.glob("*.toml")))
        raise InputError(f"base = {base!r}: no such case file (looked in {base_dir}) and not a "
                         f"built-in case; built-in cases are {names}")
    try:
        return _with_vehicle_paths(tomllib.loads(path.read_text(encoding="utf-8")), path.parent), str(path)
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"base = {base!r}: cannot read {path}: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"base = {base!r}: {path} is not valid TOML: {error}") from None


def _with_vehicle_paths(data: dict, base_dir: Path) -> dict:
    train = data.get("train")
    vehicles = train.get("vehicles") if isinstance(train, dict) else None
    if not isinstance(vehicles, list) or not all(isinstance(v, str) for v in vehicles):
        return data  # case validation names what is wrong
    return {**data, "train": {**train, "vehicles": [resolve_vehicle_entry(v, base_dir) for v in vehicles]}}


def _figure_options(table, errors: Errors) -> tuple[float | None, float]:
    """``psd_time`` (s or None) and ``omega_max`` (rad/s) of the ``[figures]`` table; the defaults
    in place of bad ones, which go to ``errors``."""
    table = errors.keys(table, FIGURE_KEYS, "figures")
    psd_time = errors.number(table, "psd_time", "figures", None, minimum=0.0, why="(s)")
    omega_max = errors.number(table, "omega_max", "figures", DEFAULT_PSD_OMEGA_MAX, minimum=0.0,
                              include_minimum=False, why="(rad/s)")
    return (None if psd_time is None else float(psd_time)), float(omega_max)


def _check_paths(paths: list[str], errors: Errors) -> None:
    for path in paths:
        parts = path.split(".")
        if not path or any(not part for part in parts):
            errors.add(f'axes."{path}": expected a dotted case-field path such as "train.speed_kmh"')
    for a, b in itertools.permutations(paths, 2):
        if b.startswith(a + "."):
            errors.add(f'axes."{a}" and axes."{b}": one field contains the other; '
                       "sweep either the table or its fields")
    fields = {tuple(p.split(".")) for p in paths}
    for one, other in EXCLUSIVE_FIELDS.items():
        if one in fields and other in fields and one < other:
            errors.add(f'axes."{".".join(one)}" and axes."{".".join(other)}": '
                       "both set the train speed; sweep one of them")


def _with(base: dict, values: dict) -> dict:
    """A deep copy of ``base`` with every ``path → value`` written in, creating missing tables."""
    data = deep_copy(base)
    for path, value in values.items():
        parts = path.split(".")
        table = data
        for depth, part in enumerate(parts[:-1]):
            inner = table.setdefault(part, {})
            if not isinstance(inner, dict):
                prefix = ".".join(parts[: depth + 1])
                # the caller names the axis value or the case this is
                raise InputError(f"the case field {prefix} = {_show(inner)} is not a table, so it has no "
                                 f"field {'.'.join(parts[depth + 1:])}")
            table = inner
        other = EXCLUSIVE_FIELDS.get(tuple(parts))
        if other is not None and len(parts) == 2:
            table.pop(other[1], None)
        table[parts[-1]] = deep_copy(value)
    return data


def _validate(data: dict) -> "Case":
    """The case ``data`` validated (its InputError lists its bad fields, without a file)."""
    return case_from_dict(deep_copy(data), "")


def _validate_value(base: dict, path: str, value) -> "Case":
    """The base with one axis value written in, validated."""
    return _validate(_with(base, {path: value}))


def _source_parts(cases: list[tuple[dict, "Case"]]) -> dict[int, list[int]]:
    """For every case with several sources whose one-source versions (the same case up to
    ``excitation.sources``) are all in the sweep: its index → their indices, in its source order."""
    keys = []
    for data, case in cases:
        rest = deep_copy(data)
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


def _axis(path: str, values: list, dim: str, mode: str) -> Axis:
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
            raise InputError(f'axes."{path}": the value {repeated[0]} repeats; expected distinct values')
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


def deep_copy(value):
    if isinstance(value, dict):
        return {k: deep_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [deep_copy(v) for v in value]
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
