"""What every key of a case file and of a vehicle file means: the one table of key descriptions.

The loaders keep their own key tuples (:data:`tbsym.solve.config.case.SECTION_KEYS`,
``EARTHQUAKE_KEYS``, the fields of :class:`~tbsym.solve.model.bridge.BridgeSpec`,
:data:`tbsym.vehicle_schema.PARAMETERS`, …); :func:`accepted_case_keys` and
:func:`accepted_vehicle_keys` walk those tuples, and tests/test_case_keys_reference.py holds the
described keys equal to them, so that a key added to a loader without a description here fails.
The defaults are not written here: they are read from the resolved Sect. 6.1 case
(:func:`case_defaults`) and the built-in vehicle files; the units come from
:data:`tbsym.solve.model.defaults.UNITS` unless a key names its own. ``tbsym case --keys``
prints the reference (:mod:`tbsym.solve.study.key_reference`), checked in as docs/case-keys.md.

Paths are dotted; ``*`` stands for a name of the user's choice, ``[]`` for any entry of a list.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from tbsym.solve.config.case import GROUND, PRECISIONS, SECTION_KEYS, load_case
from tbsym.solve.excitation.coherency import SPATIAL_KEYS
from tbsym.solve.excitation.coherency_models import COHERENCY_MODELS
from tbsym.solve.excitation.design_spectra import GB50011_SITE_CLASSES, INTERPOLATIONS
from tbsym.solve.excitation.ground_motion import EARTHQUAKE_KEYS, EARTHQUAKE_LIMITS
from tbsym.solve.excitation.modulation import MODULATION_LIMITS
from tbsym.solve.excitation.spectra import CLOUGH_PENZIEN_LIMITS, TRACK_SPECTRA
from tbsym.solve.excitation.spectrum_input import CODES, SPECTRUM_KEYS
from tbsym.solve.model.bridge import JOINTS, LONGITUDINAL_RESTRAINTS, BridgeSpec, PierSection, Section
from tbsym.solve.model.bridge_import import IMPORT_KEYS
from tbsym.solve.model.defaults import NO_VALUE, SOURCES, TRUNCATION, UNITS
from tbsym.solve.model.vehicle import SIGNED, STANDARD_GRAVITY
from tbsym.vehicle_schema import BODIES, PARAMETERS

NO_EXAMPLE = object()


@dataclass(frozen=True)
class Key:
    """One key: its dotted ``path``, what it sets (``meaning``), what is ``allowed`` (text; a
    range from the loader's limits when empty), its ``unit`` (empty: from ``UNITS``), its
    ``default`` in words (empty: the value of the resolved Sect. 6.1 case) and a valid
    ``example`` value for a key without a default (tests feed it to the loader)."""

    path: str
    meaning: str
    allowed: str = ""
    unit: str = ""
    default: str = ""
    example: object = NO_EXAMPLE


def limits_text(limits: dict) -> str:
    """A loader's number limits (``minimum``, ``maximum``, ``include_*``, ``allow_infinite``) in words."""
    low, high = limits.get("minimum"), limits.get("maximum")
    parts = []
    if low is not None:
        parts.append(f"{'≥' if limits.get('include_minimum', True) else '>'} {low:g}")
    if high is not None:
        parts.append(f"{'≤' if limits.get('include_maximum', True) else '<'} {high:g}")
    text = "a number " + " and ".join(parts) if parts else "a number"
    return text + (', or "inf"' if limits.get("allow_infinite") else "")


def _choices(values) -> str:
    return "one of " + ", ".join(f'"{v}"' for v in values)


_POSITIVE = "a number > 0"
_SECTION_MEANINGS = {
    "area": "cross-section area A",
    "I_lateral": "bending inertia for lateral (y) deflection",
    "I_vertical": "bending inertia for vertical (z) deflection",
    "I_longitudinal": "bending inertia for longitudinal (x) deflection",
    "torsion_constant": "torsion constant J (stiffness G·J and torsional mass ρ·J)",
    "youngs_modulus": "Young's modulus E",
    "density": "density ρ",
    "poisson_ratio": "Poisson's ratio ν (G = E / (2(1 + ν)))",
}
_CLOUGH_PENZIEN_MEANINGS = {
    "S0": "intensity (two-sided)", "omega_g": "ground frequency", "zeta_g": "ground damping",
    "omega_f": "filter frequency", "zeta_f": "filter damping",
}
_CP_UNITS = {"S0": "m²/s³", "omega_g": "rad/s", "omega_f": "rad/s", "zeta_g": "–", "zeta_f": "–"}
_CP_DEFAULT = {"S0": "— (required in the table)", "omega_g": "— (required in the table)",
               "zeta_g": "— (required in the table)", "omega_f": "0 (no filter: Kanai–Tajimi)", "zeta_f": "zeta_g"}
_SITE_SPECTRAL = ("S0h", "omega_gh", "zeta_gh", "filter_ratio", "vertical_intensity_ratio",
                  "vertical_frequency_ratio", "lateral", "vertical")
_COHERENCY_MEANINGS = {  # key: (meaning, unit), the limits from the models
    "A": ("harichandran_vanmarcke: weight of the two exponentials", "–"),
    "alpha": ("harichandran_vanmarcke: weight parameter (–); luco_wong: incoherence (s/m, typically 2e-4 … 2e-3; "
              "required)", "– or s/m"),
    "k": ("harichandran_vanmarcke: coherence length scale", "m"),
    "omega0": ("harichandran_vanmarcke: reference frequency", "rad/s"),
    "b": ("harichandran_vanmarcke: frequency exponent", "–"),
}


def _coherency_limits(name: str) -> str:
    """The limits of a coherency parameter in every model that has it."""
    texts = [f"{model}: {limits_text(cls.limits[name])}" for model, (cls, keys) in COHERENCY_MODELS.items()
             if name in keys and name in getattr(cls, "limits", {})]
    return "; ".join(texts)
_SPECTRUM_MEANINGS = {  # key: (meaning, allowed, unit, default)
    "code": ("the design code (a spectrum excludes the Clough–Penzien keys and sites)", _choices(CODES), "",
             "none: the Clough–Penzien parameters"),
    "damping": ("damping ratio of the spectrum", "a number in (0, 1)", "–", "0.05"),
    "duration": ("strong-motion duration the spectrum is matched for", "a number > 0", "s",
                 "the modulation's tc − tb"),
    "vertical_ratio": ("vertical input as this ratio × the horizontal, instead of the code's vertical spectrum",
                       "a number > 0", "–", "the code's vertical spectrum (table: required)"),
    "type": ("EC8: spectrum type", "1 or 2", "", "— (EC8: required)"),
    "ground": ("EC8: ground type", '"A" … "E"', "", "— (EC8: required)"),
    "ag": ("EC8: design ground acceleration", "a number in (0, 5]", "g", "— (EC8: required)"),
    "importance_factor": ("EC8: importance factor γI", "a number > 0", "–", "1"),
    "site_class": ("GB 50011: site class", _choices(GB50011_SITE_CLASSES), "", "— (GB50011: required)"),
    "group": ("GB 50011: design earthquake group", "1, 2 or 3", "", "— (GB50011: required)"),
    "intensity": ("GB 50011: fortification intensity", "6, 7, 7.5, 8, 8.5 or 9 (or basic_acceleration_g)", "",
                  "— (GB50011: this or basic_acceleration_g)"),
    "basic_acceleration_g": ("GB 50011: design basic acceleration", "a number > 0", "g", "from the intensity"),
    "level": ("GB 50011: earthquake level", '"frequent", "fortification" or "rare"', "", "— (GB50011: required)"),
    "periods": ("table: periods of the spectrum", "a list of numbers > 0, strictly increasing", "s",
                "— (table: required)"),
    "sa": ("table: pseudo-accelerations at the periods", "a list of numbers > 0, one per period", "m/s²",
           "— (table: required)"),
    "interpolation": ("table: between the periods", _choices(INTERPOLATIONS), "", '"loglog"'),
}

CASE_KEYS: tuple[Key, ...] = (
    Key("case.name", "the case's name in results and figures", "a string", default="the file's stem"),
    Key("case.description", "free text, kept in the results", "a string", default='""', example="my case"),
    # [bridge]
    Key("bridge.spans", "span lengths, left to right", "a list of numbers > 0; every joint a deck node"),
    Key("bridge.deck_elements", "equal deck elements over the whole length", "an integer ≥ the number of spans"),
    Key("bridge.pier_height", "deck centroid to pier base", _POSITIVE),
    Key("bridge.pier_elements", "elements per pier", "an integer ≥ 1"),
    Key("bridge.n_modes", "modes kept in the modal reduction (Eq. 4)", "an integer 1 … the free DOFs"),
    Key("bridge.rayleigh_alpha", "Rayleigh damping C = α·M + β·K: α", "a number ≥ 0 (α, β not both 0)"),
    Key("bridge.rayleigh_beta", "Rayleigh damping: β (reading 0.1583e-2, docs/model.md §4)",
        "a number ≥ 0 (α, β not both 0)"),
    Key("bridge.longitudinal_restraint", "deck end(s) restrained along x", _choices(LONGITUDINAL_RESTRAINTS)),
    Key("bridge.deck_sections", "one deck section per span (tables with the keys of [bridge.deck])",
        "[] or a list of one table per span", default="[]: [bridge.deck] for every span"),
    Key("bridge.pier_sections", "one pier section per pier (tables with the keys of [bridge.pier])",
        "[] or a list of one table per pier", default="[]: [bridge.pier] for every pier"),
    Key("bridge.pier_heights", "one height per pier, deck centroid to pier base",
        "[] or a list of numbers > 0, one per pier", unit="m", default="[]: pier_height for every pier"),
    Key("bridge.joints", "the deck at each interior joint: continuous, or simply supported on bearings",
        "[] or a list of " + _choices(JOINTS) + ", one per interior joint", default="[]: continuous"),
    Key("bridge.bearing_stiffness", "bearings of the simply supported joints: longitudinal, lateral, vertical "
        "(N/m), torsion (N·m/rad)", "four numbers > 0 in that order", unit="N/m, N·m/rad"),
    Key("bridge.model", "a bridge built elsewhere: its exchange folder (docs/bridges.md); the parametric keys "
        "then do not apply", "a folder path from the case file's folder", unit="–",
        default="none: the parametric bridge"),
    Key("bridge.opensees", "a bridge built elsewhere: an OpenSeesPy script (docs/bridges.md)",
        "a .py path from the case file's folder", unit="–", default="none: the parametric bridge"),
    Key("bridge.deck_line", "with opensees: the deck's node tags, left to right", "a list of integers",
        unit="–", default="the script's"),
    Key("bridge.foundations", "with opensees: the foundations' node tags, left to right", "a list of integers",
        unit="–", default="the script's"),
    *(Key(f"bridge.deck.{f.name}", f"deck {_SECTION_MEANINGS[f.name]}",
          "a number in (−1, 0.5)" if f.name == "poisson_ratio" else _POSITIVE,
          unit="–" if f.name == "poisson_ratio" else "") for f in fields(Section)),
    *(Key(f"bridge.pier.{f.name}", f"pier {_SECTION_MEANINGS[f.name]}",
          "a number in (−1, 0.5)" if f.name == "poisson_ratio" else _POSITIVE,
          unit="–" if f.name == "poisson_ratio" else "") for f in fields(PierSection)),
    # [train]
    Key("train.vehicles", "the train, front first: built-in names (locomotive, coach) or vehicle .toml "
        "paths from the case file's folder; [] is the bridge alone", "a list of strings"),
    Key("train.speed", "train speed", _POSITIVE + " (not with speed_kmh)"),
    Key("train.speed_kmh", "train speed in km/h, instead of speed", _POSITIVE + " (not with speed)",
        unit="km/h", default="speed × 3.6", example=180.0),
    Key("train.lead_in", "train front to the bridge's left end at t = 0", "a number ≥ 0"),
    Key("train.ground", "ground under wheelsets off the bridge: moving with the free field, or rigid (the "
        "paper's reading)", _choices(GROUND)),
    # [excitation]
    Key("excitation.sources", "the random sources", f"a non-empty list of distinct {', '.join(SOURCES)}"),
    Key("excitation.earthquake.coherence", "lateral–vertical factor ρ of Eq. (9)",
        limits_text(EARTHQUAKE_LIMITS["coherence"]), unit="–"),
    Key("excitation.earthquake.apparent_velocity", "apparent wave velocity ve (wave passage); inf: uniform input",
        limits_text(EARTHQUAKE_LIMITS["apparent_velocity"])),
    Key("excitation.earthquake.band", "frequency band of the earthquake; no power outside", "[low, high], 0 ≤ low < high"),
    Key("excitation.earthquake.S0h", "Clough–Penzien lateral intensity (two-sided; Eq. 43)",
        limits_text(EARTHQUAKE_LIMITS["S0h"])),
    Key("excitation.earthquake.omega_gh", "Clough–Penzien lateral ground frequency",
        limits_text(EARTHQUAKE_LIMITS["omega_gh"])),
    Key("excitation.earthquake.zeta_gh", "Clough–Penzien lateral ground damping (the filter's too)",
        limits_text(EARTHQUAKE_LIMITS["zeta_gh"]), unit="–"),
    Key("excitation.earthquake.filter_ratio", "filter frequency ωf / ωg (reading 0.1; the paper allows 0.1…0.2)",
        limits_text(EARTHQUAKE_LIMITS["filter_ratio"]), unit="–"),
    Key("excitation.earthquake.vertical_intensity_ratio", "S0v / S0h (Eq. 44)",
        limits_text(EARTHQUAKE_LIMITS["vertical_intensity_ratio"]), unit="–"),
    Key("excitation.earthquake.vertical_frequency_ratio", "ωgv / ωgh (Eq. 44)",
        limits_text(EARTHQUAKE_LIMITS["vertical_frequency_ratio"]), unit="–"),
    Key("excitation.earthquake.target_pga", "scale both intensities to this expected peak ground acceleration",
        limits_text(EARTHQUAKE_LIMITS["target_pga"]), default=NO_VALUE["excitation.earthquake.target_pga"],
        example=1.5),
    Key("excitation.earthquake.peak_factor", "peak factor of target_pga",
        limits_text(EARTHQUAKE_LIMITS["peak_factor"]) + ", with target_pga",
        unit="–", default=NO_VALUE["excitation.earthquake.peak_factor"], example=3.0),
    *(Key(f"excitation.earthquake.modulation.{name}", meaning, limits_text(MODULATION_LIMITS[name]) +
          ('; the whole table may be "none" (ge ≡ 1)' if name == "tb" else ""))
      for name, meaning in (("tb", "modulation ge(t) of Eq. (8): end of the rise"),
                            ("tc", "modulation: end of the strong phase"), ("c", "modulation: decay rate"))),
    *(Key(f"excitation.earthquake.{side}.{name}", f"explicit {side} Clough–Penzien spectrum: "
          f"{_CLOUGH_PENZIEN_MEANINGS[name]} (the table replaces the paper's parameters)",
          limits_text(CLOUGH_PENZIEN_LIMITS[name]) + (", < omega_g" if name == "omega_f" else ""),
          unit=_CP_UNITS[name], default=_CP_DEFAULT[name], example=None)
      for side in ("lateral", "vertical") for name in CLOUGH_PENZIEN_LIMITS),
    *(Key(f"excitation.earthquake.spectrum.{name}", f"design spectrum: {meaning}", allowed, unit=unit,
          default=default, example=None)
      for name, (meaning, allowed, unit, default) in _SPECTRUM_MEANINGS.items()),
    Key("excitation.earthquake.coherency.model", "loss of coherence between foundations (or the model name "
        "alone as a string)", _choices(COHERENCY_MODELS), default=NO_VALUE["excitation.earthquake.coherency"],
        example="wave_passage"),
    *(Key(f"excitation.earthquake.coherency.{name}", meaning, _coherency_limits(name), unit=unit,
          default="the model's (harichandran_vanmarcke: Event 20 of the 1986 paper)", example=None)
      for name, (meaning, unit) in _COHERENCY_MEANINGS.items()),
    Key("excitation.earthquake.sites[].foundations", "foundations (0 = left abutment) on this site's soil",
        "an integer or a list of distinct integers 0 … number of piers + 1", unit="–",
        default=NO_VALUE["excitation.earthquake.sites"], example=None),
    *(Key(f"excitation.earthquake.sites[].{name}", f"this site's {name}, as the earthquake's own key",
          "as excitation.earthquake." + name, unit=UNITS.get(f"excitation.earthquake.{name}", ""),
          default="the earthquake's", example=None) for name in _SITE_SPECTRAL),
    Key("excitation.earthquake.truncation", "variance share of the 2N × 2N foundation matrix left out per "
        "frequency (with coherency or sites)", "a number in [0, 1)", unit="–", default=f"{TRUNCATION:g}",
        example=2e-3),
    Key("excitation.irregularity.kind", "track irregularity spectrum", _choices(sorted(TRACK_SPECTRA))),
    Key("excitation.irregularity.band", "spatial frequency band of the irregularities", "[low, high], 0 < low < high"),
    # [analysis]
    Key("analysis.dt", "time step", _POSITIVE, default=NO_VALUE["analysis.dt"], example=0.004),
    Key("analysis.duration", "analysed time from t = 0", _POSITIVE, default=NO_VALUE["analysis.duration"],
        example=3.0),
    Key("analysis.steady_start", "irregularity responses start in their steady state", "true or false"),
    Key("analysis.prewarp", "PEM: sample each pseudo excitation at the frequency Newmark's recurrence answers "
        "with the transfer function at its own ω (average acceleration only)", "true or false"),
    Key("analysis.newmark_gamma", "Newmark γ; < ½ only with allow_negative_numerical_damping", _POSITIVE, unit="–"),
    Key("analysis.newmark_beta", "Newmark β (stability checked before the run)", _POSITIVE, unit="–"),
    Key("analysis.allow_negative_numerical_damping", "accept newmark_gamma < ½ (amplifies every mode)",
        "true or false"),
    Key("analysis.precision", "arithmetic of the engine's per-step product (single: SDs within ~1e-6 of double)",
        _choices(PRECISIONS)),
    Key("analysis.psd_times", "PSDs kept at these times (besides every psd_decimation steps)",
        "a list of numbers ≥ 0 inside the run"),
    Key("analysis.psd_decimation", "steps between kept PSDs", "an integer ≥ 1", unit="steps"),
    # [grid]
    Key("grid.n_base", "frequency nodes spread over each band", "an integer 2 … 100000"),
    Key("grid.points_per_halfwidth", "nodes per half-power half-width ζω at each resonance",
        "a number in (0, 100]", unit="–"),
    # [outputs]
    Key("outputs.names", "outputs POINT.DIRECTION_QUANTITY or POINT.WHEEL.KIND (README, Case files)",
        "a non-empty list of output names"),
    Key("outputs.points.*.vehicle", "a point on vehicle N (1 = the leading one)", "an integer 1 … vehicles",
        unit="–", default="built in: locomotive = 1, passenger = 6", example=1),
    Key("outputs.points.*.body", "the vehicle point's body: car body or front/rear bogie", _choices(BODIES),
        default='"c"', example="t1"),
    Key("outputs.points.*.x", "a deck point at x from the left end (not with vehicle)", "a number 0 … the bridge length",
        default="built in: bridge_midpoint = L/2", example=100.0),
    # [assessment]
    Key("assessment.enabled", "running safety and ride comfort (assessment.json); --no-assess turns it off",
        "true or false"),
    Key("assessment.vehicles", "vehicles whose wheels are assessed (24 wheel-force outputs each)",
        "a list of distinct integers 1 … vehicles", unit="–"),
    Key("assessment.derailment_limit", "Q/P limit (EN 14363, TB 10621-2014)", _POSITIVE, unit="–"),
    Key("assessment.unloading_limit", "ΔP/P0 limit (GB 5599-85, TB 10621-2014)", "a number in (0, 1)", unit="–"),
    Key("assessment.comfort", "Sperling (GB 5599-85) and ISO 2631-1 of the car bodies", "true or false"),
    Key("assessment.thresholds.*", 'P(|y| > level) of output "*" during the run and its expected maximum',
        "a number > 0; the output one of outputs.names or a wheel force of an assessed vehicle",
        default="none", example=1.5),
)

VEHICLE_KEYS: tuple[Key, ...] = (
    Key("name", "the vehicle type's name", "a non-empty string (required)"),
    Key("description", "free text", "a string", default='""'),
    *(Key(f"parameters.{p.key}", p.description,
          "{ value = number" + ("" if p.key in SIGNED else " > 0") + ', unit = "…" }'
          + (f"; default {STANDARD_GRAVITY:g} m/s²" if p.key == "gravity" else " (required)"), unit=p.unit)
      for p in PARAMETERS),
)


def accepted_case_keys() -> set[str]:
    """Every key path the case loader accepts, walked from the loaders' own key tuples."""
    paths = {f"{section}.{key}" for section, keys in SECTION_KEYS.items() for key in keys}
    paths -= {"excitation.earthquake", "excitation.irregularity", "outputs.points", "assessment.thresholds"}
    paths |= {"outputs.points.*.vehicle", "outputs.points.*.body", "outputs.points.*.x", "assessment.thresholds.*"}
    bridge = [f.name for f in fields(BridgeSpec)]
    paths |= {f"bridge.{name}" for name in bridge + list(IMPORT_KEYS) if name not in ("deck", "pier")}
    paths |= {f"bridge.deck.{f.name}" for f in fields(Section)} | {f"bridge.pier.{f.name}" for f in fields(PierSection)}
    earthquake = set(EARTHQUAKE_KEYS + SPATIAL_KEYS + ("truncation",)) - {
        "modulation", "lateral", "vertical", "spectrum", "coherency", "sites"}
    paths |= {f"excitation.earthquake.{key}" for key in earthquake}
    paths |= {f"excitation.earthquake.modulation.{key}" for key in MODULATION_LIMITS}
    paths |= {f"excitation.earthquake.{side}.{key}" for side in ("lateral", "vertical") for key in CLOUGH_PENZIEN_LIMITS}
    paths |= {f"excitation.earthquake.spectrum.{key}" for keys in SPECTRUM_KEYS.values() for key in keys}
    paths |= {f"excitation.earthquake.coherency.{key}" for _, keys in COHERENCY_MODELS.values() for key in keys}
    paths.add("excitation.earthquake.coherency.model")
    paths |= {f"excitation.earthquake.sites[].{key}" for key in ("foundations",) + _SITE_SPECTRAL}
    paths |= {"excitation.irregularity.kind", "excitation.irregularity.band"}
    return paths


def accepted_vehicle_keys() -> set[str]:
    """Every key path the vehicle loader accepts (tbsym.solve.model.vehicle.vehicle_from_dict)."""
    return {"name", "description"} | {f"parameters.{p.key}" for p in PARAMETERS}


def _flatten(table: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in table.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def case_defaults() -> dict:
    """The value of every key of the resolved Sect. 6.1 case (SI units), by dotted path."""
    return _flatten(load_case().resolved)


def unit_of(key: Key) -> str:
    """The unit of ``key``: its own, else the one :data:`UNITS` gives its path (``*`` any name)."""
    if key.unit:
        return key.unit
    parts = key.path.split(".")
    for pattern, unit in UNITS.items():
        names = pattern.split(".")
        if len(names) == len(parts) and all(n in ("*", p) for n, p in zip(names, parts)):
            return unit
    return ""
