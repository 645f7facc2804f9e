"""The output vocabulary: named responses of the train–bridge system.

:class:`Output` names a response as users read it (``locomotive.lateral_acceleration``,
``bridge_midpoint.vertical_displacement``, ``vehicle1.w11L.derailment_margin``, …) with its SI
unit; :func:`parse_output` is the one reader of such names. Their values are formed by
:class:`~tbsym.solve.model.output_evaluator.OutputEvaluator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.model.assessment_spec import CONTACT_KINDS, DEFAULT_DERAILMENT_LIMIT
from tbsym.vehicle_schema import BODIES, BODY_COORDINATES, N_BODY_COORDINATES, N_FREE, N_WHEEL_FORCES, WHEELS

QUANTITIES = {"displacement": 0, "velocity": 1, "acceleration": 2}
DIRECTIONS = {"lateral": 0, "torsional": 1, "vertical": 2}  # deck components (Yb, θb, Zb)
VEHICLE_DIRECTIONS = {"lateral": "Y", "roll": "theta", "yaw": "psi", "vertical": "Z", "pitch": "phi"}
UNITS = {
    ("lateral", 0): "m", ("vertical", 0): "m", ("torsional", 0): "rad", ("roll", 0): "rad",
    ("yaw", 0): "rad", ("pitch", 0): "rad",
}


#: Wheel–rail force outputs ``POINT.WHEEL.KIND`` (N): Q, P, and the derailment margin
#: D = Q − c·P, with c the derailment limit: for P > 0, Q/P > c exactly when D > 0.
WHEEL_KINDS = CONTACT_KINDS


def unit_of(direction: str, quantity: int) -> str:
    """SI unit of a displacement (0), velocity (1) or acceleration (2) in ``direction``."""
    base = UNITS[(direction, 0)]
    return base + ("", "/s", "/s^2")[quantity]


@dataclass(frozen=True)
class Output:
    """One named response: a car-body/bogie DOF of a vehicle, or the deck at a position.

    ``vehicle`` index (0-based) and ``body`` ("c", "t1", "t2") for a vehicle output, or ``x`` (m)
    for a deck output; ``direction`` (lateral, vertical, roll, yaw, pitch for vehicles; lateral,
    torsional, vertical for the deck); ``quantity`` 0, 1, 2 = displacement, velocity,
    acceleration. Vehicle coordinates are absolute; deck outputs add the quasi-static seismic
    field to the modal part.
    """

    name: str
    direction: str
    quantity: int
    vehicle: int | None = None
    body: str = "c"
    x: float | None = None
    wheel_weights: tuple[float, ...] | None = None  # (16,) on the vehicle's wheel forces (Q, P per wheel)

    @property
    def unit(self) -> str:
        return "N" if self.wheel_weights is not None else unit_of(self.direction, self.quantity)

    def state_index(self) -> int:
        coordinate = VEHICLE_DIRECTIONS[self.direction]
        body = BODIES.index(self.body)
        return N_FREE * self.vehicle + N_BODY_COORDINATES * body + BODY_COORDINATES.index(coordinate)


def vehicle_number_point(point: str, n_vehicles: int) -> dict | None:
    """``vehicleN`` (N = 1 … n_vehicles) names vehicle N's car body without a [points] entry."""
    if point.startswith("vehicle") and point[7:].isdigit() and 1 <= int(point[7:]) <= n_vehicles:
        return {"vehicle": int(point[7:]) - 1, "body": "c"}
    return None


def _wheel_output(name: str, where: dict, wheel: str, kind: str, n_vehicles: int, derailment_limit: float) -> Output:
    if "vehicle" not in where:
        raise InputError(f"outputs: {name!r}: wheel forces need a vehicle point, not a deck point")
    if wheel not in WHEELS:
        raise InputError(f"outputs: {name!r}: wheel {wheel!r}; allowed {', '.join(WHEELS)}")
    if kind not in WHEEL_KINDS:
        raise InputError(f"outputs: {name!r}: wheel quantity {kind!r}; allowed {', '.join(WHEEL_KINDS)}")
    vehicle = int(where["vehicle"])
    if not (0 <= vehicle < n_vehicles):
        raise InputError(f"outputs: {name!r}: vehicle {vehicle + 1}: the train has {n_vehicles} vehicles")
    weights = np.zeros(N_WHEEL_FORCES)
    q, p = 2 * WHEELS.index(wheel), 2 * WHEELS.index(wheel) + 1
    if kind == "lateral_force":
        weights[q] = 1.0
    elif kind == "vertical_force":
        weights[p] = 1.0
    else:
        weights[q], weights[p] = 1.0, -derailment_limit
    return Output(name, kind, 0, vehicle=vehicle, wheel_weights=tuple(weights))


def parse_output(name: str, points: dict[str, dict], n_vehicles: int, bridge_length: float,
                 derailment_limit: float = DEFAULT_DERAILMENT_LIMIT) -> Output:
    """An :class:`Output` from a name ``POINT.DIRECTION_QUANTITY`` or ``POINT.WHEEL.KIND``.

    ``points`` maps point names to ``{"vehicle": i, "body": "c"}`` or ``{"x": metres}``;
    ``vehicleN`` needs no entry. Wheel outputs (N): WHEEL one of ``vehicle_schema.WHEELS``
    (w11L … w22R), KIND ``lateral_force`` Q, ``vertical_force`` P or ``derailment_margin``
    Q − c·P with c = ``derailment_limit`` (–).
    """
    point, _, measure = name.partition(".")
    where = points.get(point) or vehicle_number_point(point, n_vehicles)
    if where is None:
        raise InputError(f"outputs: {name!r}: unknown point {point!r}; known points {', '.join(sorted(points))} "
                         f"and vehicle1 … vehicle{n_vehicles}")
    if "." in measure:
        wheel, _, kind = measure.partition(".")
        return _wheel_output(name, where, wheel, kind, n_vehicles, derailment_limit)
    direction, _, quantity = measure.partition("_")
    if quantity not in QUANTITIES:
        raise InputError(f"outputs: {name!r}: quantity {quantity!r}; allowed {', '.join(QUANTITIES)}")
    if "x" in where:
        if direction not in DIRECTIONS:
            raise InputError(f"outputs: {name!r}: deck direction {direction!r}; allowed {', '.join(DIRECTIONS)}")
        x = float(where["x"])
        if not (0.0 <= x <= bridge_length):
            raise InputError(f"outputs: point {point!r} x = {x!r}: expected 0 <= x <= {bridge_length:g} m")
        return Output(name, direction, QUANTITIES[quantity], x=x)
    if direction not in VEHICLE_DIRECTIONS:
        raise InputError(
            f"outputs: {name!r}: vehicle direction {direction!r}; allowed {', '.join(VEHICLE_DIRECTIONS)}"
        )
    vehicle = int(where["vehicle"])
    if not (0 <= vehicle < n_vehicles):
        raise InputError(f"outputs: point {point!r} vehicle = {vehicle + 1}: the train has {n_vehicles} vehicles")
    body = where.get("body", "c")
    if body not in BODIES:
        raise InputError(f"outputs: point {point!r} body = {body!r}; allowed {', '.join(BODIES)}")
    return Output(name, direction, QUANTITIES[quantity], vehicle=vehicle, body=body)


def output_group(name: str, points: dict[str, dict], n_vehicles: int) -> str:
    """The figure group of an output name (as :func:`parse_output` reads it, unchecked):
    ``wheel_forces`` for ``POINT.WHEEL.KIND``, ``bridge`` for a deck point (one with ``x``),
    else ``vehicles``."""
    point, _, measure = name.partition(".")
    if "." in measure:
        return "wheel_forces"
    where = points.get(point) or vehicle_number_point(point, n_vehicles) or {}
    return "bridge" if "x" in where else "vehicles"
