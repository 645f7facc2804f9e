"""Readable names and units of sweep axes for the figures: ``excitation.earthquake.apparent_velocity``
is "apparent wave velocity $v_e$ (m/s)" on an axis and "$v_e$ = 600 m/s" in a legend."""

from __future__ import annotations

import math

import numpy as np

#: field path → (name on an axis, symbol in a legend, unit); a field not listed is named by its
#: last segment.
AXIS_NAMES = {
    "excitation.earthquake.apparent_velocity": ("apparent wave velocity $v_e$", "$v_e$", "m/s"),
    "train.speed_kmh": ("train speed $V$", "$V$", "km/h"),
    "train.speed": ("train speed $V$", "$V$", "m/s"),
    "train.lead_in": ("lead-in distance", "lead-in", "m"),
    "excitation.earthquake.coherence": ("lateral–vertical coherence ρ", "ρ", ""),
    "excitation.earthquake.S0h": ("lateral intensity $S_{0h}$", "$S_{0h}$", "m$^{2}$/s$^{3}$"),
    "excitation.earthquake.target_pga": ("target peak ground acceleration", "PGA", "m/s$^{2}$"),
    "excitation.sources": ("excitation", "", ""),
    "excitation.irregularity.kind": ("track irregularity", "", ""),
    "bridge.n_modes": ("bridge modes", "modes", ""),
    "analysis.dt": ("time step Δt", "Δt", "s"),
}


def axis_label(field_path: str) -> str:
    """The name and unit of a sweep axis on a figure's axis: ``apparent wave velocity $v_e$ (m/s)``."""
    name, _, unit = _names(field_path)
    return f"{name} ({unit})" if unit else name


def value_text(field_path: str, value) -> str:
    """One value of a sweep axis in a legend: ``$v_e$ = 600 m/s``, ``$v_e$ = ∞``,
    ``earthquake + irregularity``."""
    _, symbol, unit = _names(field_path)
    if isinstance(value, (float, np.floating, int, np.integer)):
        if math.isinf(float(value)):
            shown = "∞"
        else:
            shown = f"{float(value):g}" + (f" {unit}" if unit else "")
        return f"{symbol} = {shown}" if symbol else shown
    text = str(value).replace("+", " + ")
    return f"{symbol} = {text}" if symbol else text


def _names(field_path: str) -> tuple[str, str, str]:
    if field_path in AXIS_NAMES:
        return AXIS_NAMES[field_path]
    last = field_path.split(".")[-1]
    unit = ""
    for suffix, meaning in (("_kmh", "km/h"), ("_m", "m"), ("_s", "s"), ("_hz", "Hz")):
        if last.endswith(suffix):
            last, unit = last[: -len(suffix)], meaning
            break
    name = last.replace("_", " ")
    return name, name, unit
