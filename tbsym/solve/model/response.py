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
#: Deck section forces ``POINT.lateral_moment`` … ``POINT.vertical_shear`` at a deck point (N·m, N):
#: M = −E·I·(deflection)'' (sagging positive under a load along +y / +z at midspan), V = dM/dx.
DECK_FORCES = ("moment", "shear")
DIRECTIONS = {"lateral": 0, "torsional": 1, "vertical": 2}  # deck components (Yb, θb, Zb)
VEHICLE_DIRECTIONS = {"lateral": "Y", "roll": "theta", "yaw": "psi", "vertical": "Z", "pitch": "phi"}
UNITS = {
    ("lateral", 0): "m", ("vertical", 0): "m", ("torsional", 0): "rad", ("roll", 0): "rad",
    ("yaw", 0): "rad", ("pitch", 0): "rad",
}


#: Prefix of a deck output relative to the ground at its point (``bridge_midpoint.relative_lateral_displacement``).
RELATIVE_PREFIX = "relative_"
#: Pier base force outputs ``pierN.base_shear_D`` (N) and ``pierN.base_moment_D`` (N·m), N = 1 …
#: the number of piers (foundations off the deck line, ascending x), D = longitudinal (x),
#: lateral (y), vertical (z, down): the force and moment the foundation exerts on the pier, about
#: the global axes (base_moment_lateral bends the pier laterally: about x; _vertical is the torque).
PIER_FORCES = {
    "base_shear_longitudinal": 0, "base_shear_lateral": 1, "base_shear_vertical": 2,
    "base_moment_lateral": 3, "base_moment_longitudinal": 4, "base_moment_vertical": 5,
}


#: Bearing force outputs ``bearingN.force_D`` (N), ``bearingN.moment_torsion`` (N·m): the force the
#: bearing exerts on its span end, global axes (force_vertical < 0 carries a downward load). Bearings
#: of the simply supported joints in ascending x, each joint's left-span end first.
BEARING_FORCES = {"force_longitudinal": 0, "force_lateral": 1, "force_vertical": 2, "moment_torsion": 3}
MEMBER_FORCES = {"pier": PIER_FORCES, "bearing": BEARING_FORCES}


def pier_number_point(point: str, n_piers: int) -> int | None:
    """``pierN`` (N = 1 … n_piers) names pier N: its 0-based index, else None."""
    return _numbered(point, "pier", n_piers)


def is_member_point(point: str, n_piers: int, n_bearings: int) -> bool:
    """``pierN`` or ``bearingN`` within the bridge's counts (outputs of the bridge alone)."""
    return _numbered(point, "pier", n_piers) is not None or _numbered(point, "bearing", n_bearings) is not None


def _numbered(point: str, prefix: str, count: int) -> int | None:
    number = point[len(prefix):]
    if point.startswith(prefix) and number.isdigit() and 1 <= int(number) <= count:
        return int(number) - 1
    return None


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
    field to the modal part. A ``relative`` deck output (named ``POINT.relative_DIRECTION_QUANTITY``)
    is the deck's motion minus the ground's at the point, interpolated linearly between the two
    foundations that enclose it (the abutments and the pier bases): the deformation the bearings,
    piers and deck take, zero for a rigid bridge moving with uniform ground.
    """

    name: str
    direction: str
    quantity: int
    vehicle: int | None = None
    body: str = "c"
    x: float | None = None
    wheel_weights: tuple[float, ...] | None = None  # (16,) on the vehicle's wheel forces (Q, P per wheel)
    relative: bool = False  # deck outputs: minus the ground motion interpolated between the enclosing foundations
    pier: int | None = None  # 0-based pier of a pier base force; direction then a PIER_FORCES key
    bearing: int | None = None  # 0-based bearing of a bearing force; direction a BEARING_FORCES key
    deck_force: str | None = None  # "moment" or "shear" of the deck at x (direction lateral or vertical)

    @property
    def member(self) -> tuple[str, int] | None:
        """("pier" or "bearing", 0-based index) of a member force output, else None."""
        if self.pier is not None:
            return "pier", self.pier
        return None if self.bearing is None else ("bearing", self.bearing)

    @property
    def unit(self) -> str:
        if self.member is not None:
            return "N*m" if MEMBER_FORCES[self.member[0]][self.direction] >= 3 else "N"
        if self.deck_force is not None:
            return "N*m" if self.deck_force == "moment" else "N"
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
                 derailment_limit: float = DEFAULT_DERAILMENT_LIMIT, n_piers: int = 0, n_bearings: int = 0) -> Output:
    """An :class:`Output` from a name ``POINT.DIRECTION_QUANTITY``, ``POINT.relative_DIRECTION_QUANTITY``
    (deck points) or ``POINT.WHEEL.KIND``.

    ``points`` maps point names to ``{"vehicle": i, "body": "c"}`` or ``{"x": metres}``;
    ``vehicleN`` needs no entry. Wheel outputs (N): WHEEL one of ``vehicle_schema.WHEELS``
    (w11L … w22R), KIND ``lateral_force`` Q, ``vertical_force`` P or ``derailment_margin``
    Q − c·P with c = ``derailment_limit`` (–). Pier base forces ``pierN.KIND`` (N = 1 …
    ``n_piers``), KIND a key of :data:`PIER_FORCES`; bearing forces ``bearingN.KIND`` (N = 1 …
    ``n_bearings``), KIND a key of :data:`BEARING_FORCES`.
    """
    point, _, measure = name.partition(".")
    for member, count in (("pier", n_piers), ("bearing", n_bearings)):
        index = _numbered(point, member, count) if point not in points else None
        if index is not None:
            if measure not in MEMBER_FORCES[member]:
                raise InputError(f"outputs: {name!r}: {member} quantity {measure!r}; allowed "
                                 f"{', '.join(MEMBER_FORCES[member])}")
            return Output(name, measure, 0, **{member: index})
    where = points.get(point) or vehicle_number_point(point, n_vehicles)
    if where is None:
        piers = (f", pier1 … pier{n_piers}" if n_piers else "") + (f", bearing1 … bearing{n_bearings}"
                                                                   if n_bearings else "")
        raise InputError(f"outputs: {name!r}: unknown point {point!r}; known points {', '.join(sorted(points))} "
                         f"and vehicle1 … vehicle{n_vehicles}{piers}")
    if "." in measure:
        wheel, _, kind = measure.partition(".")
        return _wheel_output(name, where, wheel, kind, n_vehicles, derailment_limit)
    relative = measure.startswith(RELATIVE_PREFIX)
    if relative:
        measure = measure[len(RELATIVE_PREFIX):]
        if "x" not in where:
            raise InputError(f"outputs: {name!r}: relative outputs are deck outputs; {point!r} is a vehicle point")
    direction, _, quantity = measure.partition("_")
    if "x" in where and quantity in DECK_FORCES:
        if relative:
            raise InputError(f"outputs: {name!r}: a deck {quantity} has no relative form; use {point}.{measure}")
        if direction not in ("lateral", "vertical"):
            raise InputError(f"outputs: {name!r}: deck {quantity} direction {direction!r}; allowed lateral, vertical")
        return Output(name, direction, 0, x=float(where["x"]), deck_force=quantity)
    if quantity not in QUANTITIES:
        raise InputError(f"outputs: {name!r}: quantity {quantity!r}; allowed {', '.join(QUANTITIES)}")
    if "x" in where:
        if direction not in DIRECTIONS:
            raise InputError(f"outputs: {name!r}: deck direction {direction!r}; allowed {', '.join(DIRECTIONS)}")
        x = float(where["x"])
        if not (0.0 <= x <= bridge_length):
            raise InputError(f"outputs: point {point!r} x = {x!r}: expected 0 <= x <= {bridge_length:g} m")
        return Output(name, direction, QUANTITIES[quantity], x=x, relative=relative)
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
