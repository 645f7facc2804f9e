"""Vehicle types: loading Table-2-style TOML files and evaluating the generated vehicle matrices.

A vehicle file holds ``name``, an optional ``description`` and a ``[parameters]`` table whose keys
are those of :data:`tbsym.vehicle_schema.PARAMETERS`, each ``{ value = ..., unit = "..." }``.
Values are converted to SI on loading. The matrices come only from the generated CasADi
functions of ``tbsym.generated``.

>>> loco = load_vehicle("locomotive")
>>> round(float(natural_frequencies(loco)[0]), 2)
3.59
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from tbsym import generated
from tbsym.solve.io.files import read_toml
from tbsym.validation import Errors, InputError, check_choice, check_number
from tbsym.vehicle_schema import MATRIX_PARAMETERS, PARAMETERS, generated_name, wheelset_offsets

BUILTIN_DIR = Path(__file__).resolve().parents[2] / "data" / "vehicles"
STANDARD_GRAVITY = 9.81  # m/s^2, used when a vehicle file gives no `gravity`

# accepted unit spelling -> (SI unit it converts to, factor)
UNITS = {
    "kg": ("kg", 1.0),
    "t": ("kg", 1e3),
    "kg*m^2": ("kg*m^2", 1.0),
    "t*m^2": ("kg*m^2", 1e3),
    "N/m": ("N/m", 1.0),
    "kN/m": ("N/m", 1e3),
    "MN/m": ("N/m", 1e6),
    "N*s/m": ("N*s/m", 1.0),
    "kN*s/m": ("N*s/m", 1e3),
    "m": ("m", 1.0),
    "mm": ("m", 1e-3),
    "m/s^2": ("m/s^2", 1.0),
}
# Lengths that may be zero or negative (an offset, not a size).
SIGNED = {"track_offset"}
# Largest magnitude accepted per SI unit: orders of magnitude beyond any rail vehicle (a 10 000 t
# body, springs of 1 TN/m), low enough that the matrices' products stay finite in single precision.
LARGEST = {"kg": 1e7, "kg*m^2": 1e10, "N/m": 1e12, "N*s/m": 1e11, "m": 1e3, "m/s^2": 100.0}


def builtin_vehicles() -> list[str]:
    """Names of the vehicle types shipped with tbsym."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


@dataclass(frozen=True)
class VehicleType:
    """One vehicle type: its name and SI parameter values keyed by schema key."""

    name: str
    parameters: dict[str, float]
    source: str = "<memory>"
    description: str = ""

    @property
    def p(self) -> np.ndarray:
        """Parameter vector in the order the generated functions take (SI units)."""
        return np.array([self.parameters[q.key] for q in MATRIX_PARAMETERS], dtype=float)

    @property
    def length(self) -> float:
        """Full vehicle length (m), which sets the coupling gaps in a train."""
        return self.parameters["length"]

    @property
    def wheelset_offsets(self) -> np.ndarray:
        """Forward offsets (m) of the wheelsets from the car-body centre, front first."""
        return np.array(
            wheelset_offsets(self.parameters["bogie_half_distance"], self.parameters["wheelset_half_distance"])
        )

    @cached_property
    def matrices(self) -> "VehicleMatrices":
        """The vehicle's matrices evaluated from the generated functions."""
        return vehicle_matrices(self)


def _evaluate(what: str, p: np.ndarray, **extra: float) -> dict[str, np.ndarray]:
    function = generated.load(generated_name(what))
    result = function(p=p, **extra)
    return {key: np.array(value.full()) for key, value in result.items()}


@dataclass(frozen=True)
class VehicleMatrices:
    """Numeric matrices of one vehicle (SI). DOF orders: ``tbsym.vehicle_schema``.

    Vehicle rows: ``Mvv q̈ + Cvv q̇ + Kvv q = −Kvw w − Cvw ẇ + fg_v``; deck-point matrices use
    ``w = T·d + r`` with ``d`` the deck's (Yb, θb, Zb) under each wheelset (Eq. 11).
    """

    Mvv: np.ndarray  # (15, 15) kg, kg*m^2
    Cvv: np.ndarray  # (15, 15)
    Kvv: np.ndarray  # (15, 15)
    Kvw: np.ndarray  # (15, 12)
    Cvw: np.ndarray  # (15, 12)
    Mww: np.ndarray  # (12, 12)
    Cww: np.ndarray  # (12, 12)
    Kww: np.ndarray  # (12, 12)
    fg_v: np.ndarray  # (15,) N, N*m
    fg_w: np.ndarray  # (12,)
    T: np.ndarray  # (3, 3) Eq. (11) contact map
    Kvd: np.ndarray  # (15, 12) Kvw·T
    Cvd: np.ndarray  # (15, 12)
    Mdd: np.ndarray  # (12, 12) Tᵀ·Mww·T
    Cdd: np.ndarray  # (12, 12)
    Kdd: np.ndarray  # (12, 12)
    fg_d: np.ndarray  # (12,) Tᵀ·fg_w
    # Loads of the wheelset-space inputs [r; ṙ; r̈] (Eq. 11's irregularities): −Kvw, −Cvw on the
    # vehicle rows; −Tᵀ·Kww, −Tᵀ·Cww, −Tᵀ·Mww on the deck points
    Pr1_v: np.ndarray  # (15, 12)
    Pr2_v: np.ndarray  # (15, 12)
    Pr1_d: np.ndarray  # (12, 12)
    Pr2_d: np.ndarray  # (12, 12)
    Pr3_d: np.ndarray  # (12, 12)
    # Wheel forces f = f0 − (Fq q + Fqd q̇ + Fw w + Fwd ẇ + Fwdd ẅ), 16 rows: (Q, P) of each wheel
    # in vehicle_schema.WHEELS order (N; Q positive pushing that wheel's rail outward, P downward).
    Fq: np.ndarray  # (16, 15) N/m, N/rad
    Fqd: np.ndarray  # (16, 15)
    Fw: np.ndarray  # (16, 12)
    Fwd: np.ndarray  # (16, 12)
    Fwdd: np.ndarray  # (16, 12)
    f0: np.ndarray  # (16,) N, the static wheel forces


def vehicle_matrices(vehicle: VehicleType) -> VehicleMatrices:
    """Evaluate the generated vehicle functions at ``vehicle``'s parameters."""
    p = vehicle.p
    values: dict[str, np.ndarray] = {}
    for what in ("free_mck", "contact_blocks", "gravity_loads", "wheel_rail_contact_map", "deck_coupling",
                 "irregularity_loads"):
        values.update(_evaluate(what, p))
    values.update(_evaluate("wheel_rail_force_maps", p, wheelset_half_gauge=vehicle.parameters["wheelset_half_gauge"]))
    for key in ("fg_v", "fg_w", "fg_d", "f0"):
        values[key] = values[key].ravel()
    return VehicleMatrices(**values)


def natural_frequencies(vehicle: VehicleType) -> np.ndarray:
    """The 15 undamped natural frequencies (rad/s) with the wheelsets held, ascending."""
    from scipy.linalg import eigh

    m = vehicle.matrices
    eigenvalues = eigh(m.Kvv, m.Mvv, eigvals_only=True)
    return np.sqrt(np.clip(eigenvalues, 0.0, None))


def _parse_parameter(key: str, entry, errors: Errors) -> float | None:
    """``entry`` ({ value, unit }) of parameter ``key`` in SI, or None with what is wrong recorded."""
    path = f"parameters.{key}"
    expected = next(p.unit for p in PARAMETERS if p.key == key)
    if not isinstance(entry, dict) or set(entry) != {"value", "unit"}:
        errors.add(f"{path} = {entry!r}: expected {{ value = <number>, unit = \"{expected}\" }}")
        return None
    allowed = sorted(u for u, (si, _) in UNITS.items() if si == expected)
    unit = errors.delegate(check_choice, f"{path}.unit", entry["unit"], allowed)
    limits = {} if key in SIGNED else dict(minimum=0.0, include_minimum=False)
    value = errors.delegate(check_number, f"{path}.value", entry["value"], **limits)
    if unit is None or value is None:
        return None
    si_value = value * UNITS[unit][1]
    if abs(si_value) > LARGEST[expected]:
        errors.add(f"{path}.value = {entry['value']!r} {unit}: expected at most {LARGEST[expected]:g} {expected} "
                   "in magnitude")
        return None
    return si_value


def _check_matrices(vehicle: VehicleType) -> None:
    """InputError naming the file unless the parameters give finite matrices, a positive definite
    mass matrix and a stable rest position (stiffness positive definite, wheelsets held)."""
    m = vehicle.matrices
    if not all(np.isfinite(getattr(m, name)).all() for name in VehicleMatrices.__dataclass_fields__):
        raise InputError(f"{vehicle.source}: the parameters give non-finite vehicle matrices; check their magnitudes")
    for matrix, what in ((m.Mvv, "mass"), (m.Kvv, "stiffness")):
        try:
            np.linalg.cholesky(0.5 * (matrix + matrix.T))
        except np.linalg.LinAlgError:
            raise InputError(f"{vehicle.source}: the parameters give a {what} matrix that is not positive "
                             "definite (wheelsets held); check the masses, inertias, springs and lever arms") from None


def vehicle_from_dict(data: dict, where: str) -> VehicleType:
    """Validate a parsed vehicle file (``where`` names it in errors) into a :class:`VehicleType`;
    one InputError names every bad field of the file."""
    errors = Errors(where)
    errors.keys(data, ("name", "description", "parameters"), "")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        errors.add(f"name = {name!r}: expected a non-empty string")
    table = data.get("parameters")
    values = {}
    if table is None:
        errors.add("parameters: missing table; expected a [parameters] table of "
                   "key = { value = <number>, unit = \"...\" }")
    elif errors.keys(table, [p.key for p in PARAMETERS], "parameters") is table:
        for parameter in PARAMETERS:
            if parameter.key in table:
                values[parameter.key] = _parse_parameter(parameter.key, table[parameter.key], errors)
            elif parameter.key == "gravity":
                values["gravity"] = STANDARD_GRAVITY
            else:
                errors.add(f"parameters.{parameter.key}: missing key; expected {parameter.description} "
                           f"({parameter.unit})")
    errors.raise_if_any()
    vehicle = VehicleType(name=name, parameters=values, source=where, description=str(data.get("description", "")))
    _check_matrices(vehicle)
    return vehicle


def load_vehicle(name_or_path: str | Path) -> VehicleType:
    """A built-in vehicle type by name (``locomotive``, ``coach``) or one read from a TOML file."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        path = candidate
    else:
        path = BUILTIN_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise InputError(
                f"vehicle {str(name_or_path)!r}: unknown; built-in vehicles are {', '.join(builtin_vehicles())}, "
                "or give a path to a .toml file"
            )
    _, data = read_toml(path, "vehicle")
    return vehicle_from_dict(data, str(path))
