"""Case files: a TOML description of one train–bridge analysis, validated into typed objects.

Sections (every key optional; absent keys take the paper's Sect. 6.1 values, all of them in
:mod:`tbsym.solve.model.defaults` or, for the bridge, :class:`~tbsym.solve.model.bridge.BridgeSpec`)::

    [case]                     name, description
    [bridge]                   see BridgeSpec.from_dict ([bridge.deck], [bridge.pier]), or model = folder /
                               opensees = script.py (tbsym.solve.model.bridge_import)
    [train]                    vehicles = [...] names or .toml paths (from the case file's folder),
                               front first; [] is the bridge alone
                               speed (m/s) or speed_kmh, lead_in (m), ground = "moving" | "rigid"
    [excitation]               sources = ["earthquake", "irregularity"] (any subset)
    [excitation.earthquake]    see GroundMotion.from_dict; with ``coherency`` and/or ``sites``
                               (SpatialGroundMotion.from_dict) the full 2N × 2N cross-PSD matrix
                               of the foundations, decomposed keeping 1 − ``truncation`` of its
                               variance per frequency (default 1e-3)
    [excitation.irregularity]  see TrackIrregularity.from_dict
    [analysis]                 dt (s), duration (s), steady_start, prewarp, newmark_gamma, newmark_beta,
                               allow_negative_numerical_damping (false: newmark_gamma < ½ refused),
                               precision ("single" default: the engine's product in float32,
                               SDs agree with "double" to ~1e-6), psd_times (s), psd_decimation
    [grid]                     n_base, points_per_halfwidth (frequency grid, rad/s)
    [outputs]                  names = [...], [outputs.points] NAME = { vehicle = i } (1-based,
                               optional body = "c" | "t1" | "t2") or { x = metres }
    [assessment]               running safety and ride comfort (tbsym.solve.post.assessment):
                               enabled = true, vehicles = [1] (1-based), derailment_limit = 0.8,
                               unloading_limit = 0.6, comfort = true, [assessment.thresholds]
                               "OUTPUT" = level (the output's unit; dotted keys may be unquoted)

Validation collects every offending field with its path and raises one :class:`InputError`
listing them all (:class:`tbsym.validation.Errors`); the fields of a vehicle file it reads are
among them.

``Case.resolved`` is the case as a case file with every default filled in, in SI units (speed in
m/s, vehicles as names or resolved paths, the built-in output points written out): reading it
back gives the same case. ``tbsym case`` prints it; a case built from a dict records it, as TOML,
for its text.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from tbsym.validation import Errors, InputError
from tbsym.solve.model.assessment_spec import (
    ASSESSMENT_KEYS,
    CONTACT_KINDS,
    DEFAULT_DERAILMENT_LIMIT,
    DEFAULT_UNLOADING_LIMIT,
    Assessment,
    contact_output_name,
)
from tbsym.solve.model.bridge import BridgeSpec
from tbsym.solve.model.bridge_import import bridge_spec_from_dict
from tbsym.solve.excitation.coherency import SPATIAL_KEYS, SpatialGroundMotion
from tbsym.solve.model.defaults import CASE as DEFAULTS
from tbsym.solve.model.defaults import EARTHQUAKE as EARTHQUAKE_DEFAULTS
from tbsym.solve.model.defaults import OUTPUTS as DEFAULT_OUTPUTS
from tbsym.solve.model.defaults import SOURCES, TRUNCATION
from tbsym.solve.excitation.ground_motion import EARTHQUAKE_KEYS, GroundMotion
from tbsym.solve.excitation.modulation import Modulation
from tbsym.solve.excitation.track_irregularity import TrackIrregularity
from tbsym.solve.io.files import read_toml
from tbsym.solve.excitation.spectra import CloughPenzien
from tbsym.solve.io.toml_writer import toml_text
from tbsym.vehicle_schema import BODIES, WHEELS

CASES_DIR = Path(__file__).resolve().parents[2] / "data" / "cases"
DEFAULT_CASE = CASES_DIR / "sect61.toml"
GROUND = ("moving", "rigid")
PRECISIONS = ("single", "double")
POSITIVE = dict(minimum=0.0, include_minimum=False)  # the limits of a quantity > 0
UNLOADING_LIMITS = dict(minimum=0.0, maximum=1.0, include_minimum=False, include_maximum=False)
STEP_PER_RADIAN = 0.5  # Δt·ω_max above this draws a warning (Newmark period error ≈ (ωΔt)²/12)
#: The default Δt·ω_max of a prewarped run (analysis.prewarp with average acceleration): the
#: recurrence answers every harmonic column with the exact transfer function, so the step is set
#: by the system's own variation in time, not by the top of the band (docs/model.md §11).
PREWARPED_STEP_PER_RADIAN = 1.5



def step_per_radian(case) -> float:
    """The default (and largest quiet) Δt·ω_max of ``case``'s PEM and Monte Carlo runs."""
    prewarped = case.prewarp and (float(case.newmark_gamma), float(case.newmark_beta)) == (0.5, 0.25)
    return PREWARPED_STEP_PER_RADIAN if prewarped else STEP_PER_RADIAN


SECTION_KEYS = {
    "case": ("name", "description"),
    "train": ("vehicles", "speed", "speed_kmh", "lead_in", "ground"),
    "excitation": ("sources", "earthquake", "irregularity"),
    "analysis": ("dt", "duration", "steady_start", "prewarp", "newmark_gamma", "newmark_beta", "precision",
                 "psd_times", "psd_decimation", "allow_negative_numerical_damping"),
    "grid": ("n_base", "points_per_halfwidth"),
    "outputs": ("names", "points"),
    "assessment": ASSESSMENT_KEYS,
}


@dataclass(frozen=True)
class Case:
    """A validated case. Quantities in SI: speed m/s, times s, lengths m."""

    name: str
    bridge: BridgeSpec  # or an ImportedBridgeSpec ([bridge] model or opensees)
    vehicles: tuple[str, ...]
    speed: float
    lead_in: float
    ground: str
    sources: tuple[str, ...]
    earthquake: GroundMotion
    irregularity: TrackIrregularity
    spatial_earthquake: SpatialGroundMotion | None  # set when coherency or sites are given
    truncation: float  # variance share of the 2N × 2N matrix left out by the pseudo excitations
    dt: float | None  # None: from the highest frequency of the run
    duration: float | None  # None: until the last wheelset leaves the bridge
    steady_start: bool
    newmark_gamma: float
    newmark_beta: float
    psd_times: tuple[float, ...]
    psd_decimation: int
    precision: str  # "single" or "double": arithmetic of the engine's per-step product
    n_base: int
    points_per_halfwidth: float
    outputs: tuple[str, ...]
    points: dict = field(default_factory=dict)
    text: str = ""  # the TOML the case was read from (recorded in results)
    source: str = "<memory>"
    assessment: Assessment = field(default_factory=Assessment)  # running safety and ride comfort
    # newmark_gamma < ½ amplifies every mode: run only when asked for (checked by runner.time_axis)
    allow_negative_numerical_damping: bool = False
    # PEM columns sampled at their carrier frequency (tbsym.solve.engine.harmonic.carrier_frequency)
    prewarp: bool = True
    # the case as a case file, every default filled in (module notes); set by case_from_dict, as read
    # (dataclasses.replace leaves it as it was)
    resolved: dict = field(default_factory=dict, compare=False, repr=False)


#: Upper limits of the frequency-grid keys: a grid of more nodes would only cost memory and time
#: (the paper's case converges with 30 and 0.5).
MAX_GRID_NODES = 100_000
MAX_POINTS_PER_HALFWIDTH = 100.0


def _default_points(n_vehicles: int, length: float) -> dict:
    points = {"bridge_midpoint": {"x": length / 2}}
    if n_vehicles:
        points["locomotive"] = {"vehicle": 0, "body": "c"}
    if n_vehicles >= 6:
        points["passenger"] = {"vehicle": 5, "body": "c"}
    return points


def _flatten(table: dict, prefix: str = "") -> dict:
    """Nested tables as dotted keys: an unquoted TOML key ``a.b = 1`` is the table ``{a = {b = 1}}``."""
    flat = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def _assessment(errors: Errors, table, n_vehicles: int, outputs) -> Assessment:
    """The ``[assessment]`` table: every bad field goes to ``errors``; defaults in its place."""
    table = errors.keys(table, ASSESSMENT_KEYS, "assessment")
    flags = {key: errors.boolean(table, key, "assessment", DEFAULTS["assessment"][key])
             for key in ("enabled", "comfort")}
    numbers = table.get("vehicles", list(DEFAULTS["assessment"]["vehicles"]) if n_vehicles else [])
    if not isinstance(numbers, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in numbers) \
            or len(set(numbers)) != len(numbers):
        errors.add(f"assessment.vehicles = {numbers!r}: expected a list of distinct vehicle numbers "
                   f"1..{n_vehicles} (1 = the leading vehicle)")
        numbers = []
    if numbers and not n_vehicles:
        errors.add(f"assessment.vehicles = {numbers!r}: the train is empty (train.vehicles = []); expected []")
        numbers = []
    for number in numbers:
        if not 1 <= number <= n_vehicles:
            errors.add(f"assessment.vehicles: {number} is not a vehicle of the train; expected 1..{n_vehicles}")
    vehicles = tuple(v - 1 for v in numbers if 1 <= v <= n_vehicles)
    derailment = errors.number(table, "derailment_limit", "assessment", DEFAULT_DERAILMENT_LIMIT, **POSITIVE)
    unloading = errors.number(table, "unloading_limit", "assessment", DEFAULT_UNLOADING_LIMIT, **UNLOADING_LIMITS)
    raw = table.get("thresholds", {})
    if not isinstance(raw, dict):
        errors.add(f"assessment.thresholds = {raw!r}: expected a table of \"output\" = level")
        raw = {}
    known = set(outputs) | {contact_output_name(v, w, k) for v in vehicles for w in WHEELS for k in CONTACT_KINDS}
    thresholds = {}
    for name, level in _flatten(raw).items():
        if name not in known:
            errors.add(f"assessment.thresholds.{name}: unknown output; expected one of outputs.names "
                       f"({', '.join(outputs)}) or vehicleN.wheel.kind of an assessed vehicle "
                       f"(wheel {'/'.join(WHEELS)}, kind {'/'.join(CONTACT_KINDS)})")
            continue
        value = errors.number({name: level}, name, "assessment.thresholds", None, **POSITIVE)
        if value is not None:
            thresholds[name] = float(value)
    return Assessment(
        vehicles=vehicles if flags["enabled"] else (), derailment_limit=float(derailment),
        unloading_limit=float(unloading), thresholds=thresholds, comfort=flags["comfort"],
        enabled=flags["enabled"],
    )


def resolve_vehicle_entry(entry: str, base_dir: Path | None) -> str:
    """A vehicle file named in a case, as a path from the case file's folder ``base_dir`` (absolute);
    built-in names, absolute paths and entries of a case without a folder stay as written."""
    if base_dir is None or Path(entry).is_absolute():
        return entry
    beside = Path(base_dir) / entry
    # the rule of load_vehicle, with the case's folder in place of the current one
    if Path(entry).suffix == ".toml" or beside.is_file():
        return str(beside.resolve())
    return entry


def _check_vehicles(errors: Errors, written: list, vehicles: list) -> None:
    """Read every distinct vehicle of the train now, so that a bad one stops the case before a run."""
    from tbsym.solve.model.vehicle import load_vehicle

    for i, (entry, vehicle) in enumerate(zip(written, vehicles)):
        if vehicle in vehicles[:i]:
            continue
        try:
            load_vehicle(vehicle)
        except InputError as error:
            field = f"train.vehicles[{i}] = {entry!r}"
            if error.where:  # the vehicle file's own fields, each one of this case's
                errors.extend(error, f"{field}: {error.where}")
            else:
                errors.add(f"{field}: {str(error).removeprefix(f'vehicle {vehicle!r}: ')}")


def _plain(value):
    """``value`` with tuples as lists, numpy scalars as Python numbers and +inf as "inf" (which the
    keys that admit it read): writable as TOML and as strict JSON."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return "inf" if value == math.inf else float(value)
    return value


def _resolved_earthquake(case: Case, written: dict) -> dict:
    """The ``[excitation.earthquake]`` table of ``case`` with every default filled in, in the keys
    the file used (the paper's parameters, explicit ``lateral``/``vertical`` spectra, or a design
    ``spectrum`` table)."""
    motion = case.earthquake
    table: dict = {"coherence": motion.coherence, "apparent_velocity": motion.apparent_velocity,
                   "band": list(motion.band)}
    design = motion.design
    if design is not None:  # a design spectrum: its table as given, defaults filled in
        table["spectrum"] = dict(design.table)
    elif "lateral" in written:
        table["lateral"] = asdict(CloughPenzien.from_dict(written["lateral"]))
    else:
        table.update({k: float(written.get(k, EARTHQUAKE_DEFAULTS[k]))
                      for k in ("S0h", "omega_gh", "zeta_gh", "filter_ratio")})
    if design is not None:
        pass
    elif "vertical" in written:
        table["vertical"] = asdict(CloughPenzien.from_dict(written["vertical"]))
    else:
        table.update({k: float(written.get(k, EARTHQUAKE_DEFAULTS[k]))
                      for k in ("vertical_intensity_ratio", "vertical_frequency_ratio")})
    modulation = motion.modulation
    table["modulation"] = asdict(modulation) if isinstance(modulation, Modulation) else "none"
    for key in ("target_pga", "peak_factor"):  # no default: unscaled
        if key in written:
            table[key] = float(written[key])
    spatial = case.spatial_earthquake
    if spatial is not None:
        table["coherency"] = spatial.coherency.to_dict()
        if "sites" in written:
            table["sites"] = written["sites"]
        table["truncation"] = case.truncation
    return table


def _resolved(case: Case, meta: dict, earthquake: dict) -> dict:
    """``case`` as a case file with every default filled in (module notes)."""
    bridge = case.bridge.to_table() if hasattr(case.bridge, "to_table") else asdict(case.bridge)
    points = {}
    for name, where in case.points.items():
        points[name] = ({"x": where["x"]} if "x" in where
                        else {"vehicle": where["vehicle"] + 1, "body": where.get("body", "c")})
    analysis = {key: getattr(case, key) for key in ("dt", "duration") if getattr(case, key) is not None}
    analysis.update({key: getattr(case, key) for key in DEFAULTS["analysis"]})
    assessment = case.assessment
    table = {
        "case": {"name": case.name} | ({"description": meta["description"]} if "description" in meta else {}),
        "bridge": bridge,
        "train": {"vehicles": case.vehicles, "speed": case.speed, "lead_in": case.lead_in, "ground": case.ground},
        "excitation": {
            "sources": case.sources,
            "earthquake": _resolved_earthquake(case, earthquake),
            "irregularity": {"kind": case.irregularity.kind, "band": case.irregularity.band},
        },
        "analysis": analysis,
        "grid": {"n_base": case.n_base, "points_per_halfwidth": case.points_per_halfwidth},
        "outputs": {"names": case.outputs, "points": points},
        "assessment": {
            "enabled": assessment.enabled, "vehicles": [v + 1 for v in assessment.vehicles],
            "derailment_limit": assessment.derailment_limit, "unloading_limit": assessment.unloading_limit,
            "comfort": assessment.comfort, "thresholds": dict(assessment.thresholds),
        },
    }
    return _plain(table)


def case_from_dict(data: dict, where: str = "<case>", text: str = "", *, base_dir: str | Path | None = None,
                   check_vehicles: bool = False) -> Case:
    """Validate a parsed case file into a :class:`Case`; errors name ``where`` and every field.

    ``base_dir``: the case file's folder, from which its vehicle files are found (None: a case
    held in memory, whose relative paths are found from the current folder).
    ``check_vehicles``: read the vehicle files now (their errors join the case's).
    """
    errors = Errors(where)
    errors.keys(data, ("case", "bridge") + tuple(k for k in SECTION_KEYS if k != "case"), "", what="table")
    meta = errors.keys(data.get("case", {}), SECTION_KEYS["case"], "case")
    bridge = errors.delegate(bridge_spec_from_dict, data.get("bridge", {}), "bridge", base_dir)

    train = errors.keys(data.get("train", {}), SECTION_KEYS["train"], "train")
    vehicles = train.get("vehicles", list(DEFAULTS["train"]["vehicles"]))
    if not isinstance(vehicles, list) or not all(isinstance(v, str) and v for v in vehicles):
        errors.add(f"train.vehicles = {vehicles!r}: expected a list of vehicle names or .toml paths")
        vehicles = None
    empty_train = vehicles == []  # the bridge alone: deck outputs only
    written = vehicles or []
    vehicles = [resolve_vehicle_entry(v, base_dir) for v in written]
    if check_vehicles:
        _check_vehicles(errors, written, vehicles)
    if "speed" in train and "speed_kmh" in train:
        errors.add("train: give speed (m/s) or speed_kmh, not both")
    speed = errors.number(train, "speed", "train", DEFAULTS["train"]["speed"], **POSITIVE)
    if "speed_kmh" in train:
        speed = errors.number(train, "speed_kmh", "train", DEFAULTS["train"]["speed"] * 3.6, **POSITIVE) / 3.6
    lead_in = errors.number(train, "lead_in", "train", DEFAULTS["train"]["lead_in"], minimum=0.0)
    ground = errors.choice(train, "ground", "train", DEFAULTS["train"]["ground"], GROUND)

    excitation = errors.keys(data.get("excitation", {}), SECTION_KEYS["excitation"], "excitation")
    sources = excitation.get("sources", list(DEFAULTS["excitation"]["sources"]))
    if not isinstance(sources, list) or not sources or any(s not in SOURCES for s in sources) \
            or len(set(sources)) != len(sources):
        errors.add(f"excitation.sources = {sources!r}: expected a non-empty list of distinct {', '.join(SOURCES)}")
        sources = list(SOURCES)
    earthquake_keys = EARTHQUAKE_KEYS + SPATIAL_KEYS + ("truncation",)
    earthquake_table = errors.keys(excitation.get("earthquake", {}), earthquake_keys, "excitation.earthquake")
    earthquake_table = {k: v for k, v in earthquake_table.items() if k in earthquake_keys}
    spatial_keys = [k for k in SPATIAL_KEYS + ("truncation",) if k in earthquake_table]
    # a case's own default coherence (Sect. 6.1: 0), not GroundMotion's (Eq. 9's 0.6)
    base_table = {"coherence": EARTHQUAKE_DEFAULTS["coherence"]} | {
        k: v for k, v in earthquake_table.items() if k not in spatial_keys}
    spatial = None
    if spatial_keys and bridge is not None:
        # incoherence or site effects: the full 2N × 2N cross-PSD matrix of the foundations
        foundation_x = bridge.foundation_x
        spatial = errors.delegate(SpatialGroundMotion.from_dict, base_table | {
            k: earthquake_table[k] for k in SPATIAL_KEYS if k in earthquake_table}, foundation_x,
            "excitation.earthquake")
        earthquake = None if spatial is None else spatial.base
    else:
        earthquake = errors.delegate(GroundMotion.from_dict, base_table, "excitation.earthquake")
    truncation = errors.number(earthquake_table, "truncation", "excitation.earthquake", TRUNCATION, minimum=0.0,
                               maximum=1.0, include_maximum=False)
    irregularity = errors.delegate(
        TrackIrregularity.from_dict, excitation.get("irregularity", {}), "excitation.irregularity"
    )

    analysis = errors.keys(data.get("analysis", {}), SECTION_KEYS["analysis"], "analysis")
    dt = errors.number(analysis, "dt", "analysis", None, **POSITIVE)
    duration = errors.number(analysis, "duration", "analysis", None, **POSITIVE)
    given = DEFAULTS["analysis"]
    steady_start = errors.boolean(analysis, "steady_start", "analysis", given["steady_start"])
    prewarp = errors.boolean(analysis, "prewarp", "analysis", given["prewarp"])
    gamma = errors.number(analysis, "newmark_gamma", "analysis", given["newmark_gamma"], **POSITIVE)
    beta = errors.number(analysis, "newmark_beta", "analysis", given["newmark_beta"], **POSITIVE)
    allow_growth = errors.boolean(analysis, "allow_negative_numerical_damping", "analysis",
                                  given["allow_negative_numerical_damping"])
    psd_times = analysis.get("psd_times", list(given["psd_times"]))
    if not isinstance(psd_times, list) or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x >= 0 for x in psd_times
    ):
        errors.add(f"analysis.psd_times = {psd_times!r}: expected a list of times >= 0 (s)")
        psd_times = []
    decimation = errors.integer(analysis, "psd_decimation", "analysis", given["psd_decimation"], 1)
    precision = errors.choice(analysis, "precision", "analysis", given["precision"], PRECISIONS)

    grid = errors.keys(data.get("grid", {}), SECTION_KEYS["grid"], "grid")
    n_base = errors.integer(grid, "n_base", "grid", DEFAULTS["grid"]["n_base"], 2, maximum=MAX_GRID_NODES)
    per_halfwidth = errors.number(grid, "points_per_halfwidth", "grid", DEFAULTS["grid"]["points_per_halfwidth"],
                                  **POSITIVE, maximum=MAX_POINTS_PER_HALFWIDTH)

    outputs = errors.keys(data.get("outputs", {}), SECTION_KEYS["outputs"], "outputs")
    length = bridge.length if bridge is not None else BridgeSpec.paper().length
    n_piers = bridge.n_piers if bridge is not None else BridgeSpec.paper().n_piers
    n_bearings = bridge.n_bearings if bridge is not None else 0
    points = _default_points(len(vehicles), length)
    # the paper's outputs, as far as this train has the points they name
    default_names = [n for n in DEFAULT_OUTPUTS if n.partition(".")[0] in points]
    names = outputs.get("names", default_names)
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        errors.add(f"outputs.names = {names!r}: expected a non-empty list of output names")
        names = default_names
    raw_points = outputs.get("points", {})
    if not isinstance(raw_points, dict):
        errors.add(f"outputs.points = {raw_points!r}: expected a table of named points")
        raw_points = {}
    for point, spec in raw_points.items():
        path = f"outputs.points.{point}"
        if not isinstance(spec, dict) or set(spec) - {"vehicle", "body", "x"} or ("x" in spec) == ("vehicle" in spec):
            errors.add(f"{path} = {spec!r}: expected {{ vehicle = <1-based index> [, body = \"c\"] }} or {{ x = <m> }}")
            continue
        if "x" in spec:
            x = errors.number(spec, "x", path, None, minimum=0.0, maximum=length, why="(m, the bridge length)")
            if x is not None:
                points[point] = {"x": float(x)}
        else:
            vehicle = errors.integer(spec, "vehicle", path, None, 1)
            body = errors.choice(spec, "body", path, None, BODIES,
                                 shown=f"{BODIES[0]} (car body), {', '.join(BODIES[1:])} (front, rear bogie)")
            if vehicle is not None and vehicle > len(vehicles):
                errors.add(f"{path}.vehicle = {vehicle}: the train has {len(vehicles)} vehicles")
            elif vehicle is not None and (body is not None or "body" not in spec):
                points[point] = {"vehicle": vehicle - 1, "body": body or "c"}
    from tbsym.solve.model.response import is_member_point, parse_output  # the one reader of output names

    if empty_train:
        riders = [n for n in names if n.partition(".")[0] not in points
                  and not is_member_point(n.partition(".")[0], n_piers, n_bearings)]
        if riders:
            errors.add(f"train.vehicles = []: expected at least one vehicle for outputs.names "
                       f"{', '.join(map(repr, riders))} (the bridge alone has deck points only: "
                       f"{', '.join(sorted(points))})")
            names = [n for n in names if n not in riders]
    for name in names:
        try:
            parse_output(name, points, len(vehicles), length, n_piers=n_piers, n_bearings=n_bearings)
        except InputError as error:
            errors.add(str(error).replace("outputs: ", "outputs.names: ", 1))

    assessment = _assessment(errors, data.get("assessment", {}), len(vehicles), names)

    errors.raise_if_any()
    case = Case(
        name=str(meta.get("name", Path(where).stem)),
        bridge=bridge, vehicles=tuple(vehicles), speed=float(speed), lead_in=float(lead_in), ground=ground,
        sources=tuple(sources), earthquake=earthquake, irregularity=irregularity,
        spatial_earthquake=spatial, truncation=float(truncation),
        dt=dt, duration=duration, steady_start=steady_start, newmark_gamma=float(gamma),
        newmark_beta=float(beta), psd_times=tuple(float(x) for x in psd_times), psd_decimation=int(decimation),
        precision=precision,
        n_base=int(n_base), points_per_halfwidth=float(per_halfwidth), outputs=tuple(names), points=points,
        text=text, source=where, assessment=assessment, allow_negative_numerical_damping=allow_growth is True,
        prewarp=prewarp is True,
    )
    resolved = _resolved(case, meta, earthquake_table)
    if not text:  # a case built in memory records itself as a file would
        origin = " ".join(str(where).split())
        text = f"# {origin}: a case built in memory, every key resolved (tbsym.solve.config.case)\n" + toml_text(resolved)
    return replace(case, resolved=resolved, text=text)


def load_case(path: str | Path | None = None) -> Case:
    """Read and validate a case file; ``None`` gives the built-in Sect. 6.1 case."""
    path = DEFAULT_CASE if path is None else Path(path)
    text, data = read_toml(path, "case")
    return case_from_dict(data, str(path), text, base_dir=path.parent, check_vehicles=True)
