"""The train–bridge system as an engine problem: loads of input columns, named outputs.

:class:`TrainBridgeProblem` implements the engine's ``LinearSystem`` protocol for a set of input
columns (:mod:`tbsym.solve.excitation.inputs`), evaluating the coupled matrices once per time step.
:class:`Output` names a response as users read it (``locomotive.lateral_acceleration``,
``bridge_midpoint.vertical_displacement``, …) and evaluates it from the engine state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.model.assessment_spec import CONTACT_KINDS, DEFAULT_DERAILMENT_LIMIT
from tbsym.solve.model.coupled import Contact, CoupledMatrices, TrainBridgeSystem, real_times
from tbsym.vehicle_schema import BODIES, BODY_COORDINATES, N_BODY_COORDINATES, N_CONTACT, N_FREE, N_WHEEL_FORCES, WHEELS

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


class TrainBridgeProblem:
    """Engine problem: the coupled system driven by concatenated input column sets.

    ``input_sets``: objects of :mod:`tbsym.solve.excitation.inputs` (columns concatenated in order);
    ``gravity``: add the gravity load to every column (use alone, with :class:`NoInput`, for the
    mean response); ``ve`` apparent wave velocity (m/s): foundation lags x_k/ve; ``dtype`` float
    for real inputs, complex for pseudo excitations.
    """

    def __init__(self, system: TrainBridgeSystem, input_sets, ve: float = np.inf, gravity: bool = False,
                 dtype=float):
        self.system = system
        self.input_sets = list(input_sets)
        self.ve = float(ve)
        self.gravity = gravity
        self.n_dof = system.n_dof
        x = system.bridge.foundation_x
        self.foundation_lags = x / self.ve if np.isfinite(self.ve) else np.zeros_like(x)
        self.dtype = np.dtype(dtype)
        sizes = [s.n_columns for s in self.input_sets]
        self.column_slices = [slice(a, a + n) for a, n in zip(np.cumsum([0] + sizes[:-1]), sizes)]
        self.n_columns = int(sum(sizes))
        self._t = None
        self._contact: Contact | None = None
        self._matrices: CoupledMatrices | None = None
        self._support = None

    def at(self, t: float) -> tuple[Contact, CoupledMatrices]:
        """Contact state and coupled matrices at t (s), computed once per time."""
        if self._t != t:
            self._contact = self.system.contact(t, self.ve)
            self._matrices = self.system.matrices(self._contact)
            self._support = None
            self._t = t
        return self._contact, self._matrices

    def matrices(self, t: float):
        _, m = self.at(t)
        return m.M, m.C, m.K

    def support_motion(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Foundation (disp, vel, acc) of every column at t, (N·2, ncols) each (m, m/s, m/s²),
        rows foundation-major (uy, uz)."""
        self.at(t)
        if self._support is None:
            rows = 2 * self.system.n_foundations
            blocks = [np.zeros((rows, self.n_columns), dtype=self.dtype) for _ in range(3)]
            for columns, inputs in zip(self.column_slices, self.input_sets):
                if inputs.ground_motion is not None:
                    if hasattr(inputs, "foundation_motion"):
                        motion = inputs.foundation_motion(t)
                    else:
                        motion = inputs.ground_motion(t, self.foundation_lags)
                    for block, part in zip(blocks, motion):
                        block[:, columns] = part.reshape(rows, -1)
            self._support = blocks
        return self._support

    def loads(self, t: float) -> np.ndarray:
        contact, matrices = self.at(t)
        system = self.system
        F = np.zeros((self.n_dof, self.n_columns), dtype=self.dtype)
        rows = None
        support = self.support_motion(t)
        for columns, inputs in zip(self.column_slices, self.input_sets):
            if inputs.ground_motion is not None:
                if rows is None:
                    rows = system.ground_load_rows(contact, matrices)
                rows_u, rows_v, rows_a, lags = rows
                ground = [block[:, columns] for block in support]
                if lags.size:
                    virtual = inputs.ground_motion(t, lags)
                    ground = [np.vstack([g, v.reshape(2 * lags.size, -1)]) for g, v in zip(ground, virtual)]
                for block, part in zip((rows_u, rows_v, rows_a), ground):
                    F[:, columns] += real_times(block, part)
            if inputs.irregularity is not None:
                F[:, columns] += system.irregularity_load(matrices, *inputs.irregularity(t, contact.x))
        if self.gravity:
            F += system.gravity_load(matrices)[:, None]
        return F

    def external_wheelset_input(self, t: float) -> np.ndarray:
        """``[w_ext; ẇ_ext; ẅ_ext]`` (Nv, 36, ncols) of every column at t (s): the wheelset motion
        the modal deck does not carry (ground, quasi-static deck, irregularities; m, rad, rates)."""
        contact, _ = self.at(t)
        nv = self.system.n_vehicles
        out = np.zeros((nv, 3 * N_CONTACT, self.n_columns), dtype=self.dtype)
        support = self.support_motion(t)
        W, lags = self.system.wheelset_ground_map(contact)
        for columns, inputs in zip(self.column_slices, self.input_sets):
            if inputs.ground_motion is not None:
                ground = [block[:, columns] for block in support]
                if lags.size:
                    virtual = inputs.ground_motion(t, lags)
                    ground = [np.vstack([g, v.reshape(2 * lags.size, -1)]) for g, v in zip(ground, virtual)]
                for block, part in enumerate(ground):
                    out[:, block * N_CONTACT:(block + 1) * N_CONTACT, columns] += np.matmul(W, part)
            if inputs.irregularity is not None:
                for block, part in enumerate(inputs.irregularity(t, contact.x)):
                    out[:, block * N_CONTACT:(block + 1) * N_CONTACT, columns] += part
        return out

    # -- outputs ---------------------------------------------------------------------------
    def evaluate(self, outputs: list[Output], t: float, u, v, a) -> np.ndarray:
        """Output values (n_out, ncols) at t (s) from the engine state (n_dof, ncols); wheel forces
        include their static part when the problem carries gravity."""
        state = (u, v, a)
        y = np.empty((len(outputs), u.shape[1]), dtype=u.dtype)
        deck = [i for i, o in enumerate(outputs) if o.x is not None]
        groups = wheel_groups(outputs)
        if groups:
            contact, _ = self.at(t)
            external = self.external_wheelset_input(t)
            for vehicle, index, weights in groups:
                ru, rv, ra, rw = self.system.wheel_force_rows(contact, vehicle, weights)
                y[index] = ru @ u + rv @ v + ra @ a + rw @ external[vehicle]
                if self.gravity:
                    y[index] += (weights @ self.system.wheel_static[vehicle])[:, None]
        for i, o in enumerate(outputs):
            if o.x is None and o.wheel_weights is None:
                y[i] = state[o.quantity][o.state_index()]
        if deck:
            xs = np.array([outputs[i].x for i in deck])
            modal = self.system.bridge.deck_modal_values(xs)  # (nd, 3, n)
            quasi = self.system.bridge.deck_support_values(xs)[:, :, self.system.bridge.foundation_support_index]
            support = self.support_motion(t)
            b = self.system.bridge_slice
            for j, i in enumerate(deck):
                o = outputs[i]
                c = DIRECTIONS[o.direction]
                y[i] = modal[j, c] @ state[o.quantity][b] + quasi[j, c].ravel() @ support[o.quantity]
        return y


def wheel_groups(outputs: list[Output]) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The wheel-force outputs by vehicle: (vehicle, output indices, weights (k, 16))."""
    groups: dict[int, list[int]] = {}
    for i, o in enumerate(outputs):
        if o.wheel_weights is not None:
            groups.setdefault(o.vehicle, []).append(i)
    return [(vehicle, np.array(index), np.array([outputs[i].wheel_weights for i in index]))
            for vehicle, index in groups.items()]


def fill_wheel_rows(system: TrainBridgeSystem, contact: Contact, groups, rows) -> np.ndarray:
    """Write the state rows of the wheel-force outputs at a contact state into ``rows`` (3, n_out,
    n_dof) (per unit displacement, velocity, acceleration; ``groups`` from :func:`wheel_groups`)
    and return their static parts (n_out,), N, zero for the other outputs."""
    static = np.zeros(rows[0].shape[0])
    for vehicle, index, weights in groups:
        for block, part in zip(rows, system.wheel_force_rows(contact, vehicle, weights)[:3]):
            block[index] = part
        static[index] = weights @ system.wheel_static[vehicle]
    return static


def constant_output_rows(system: TrainBridgeSystem, outputs: list[Output]) -> np.ndarray:
    """(3, n_out, n_dof): the rows of the vehicle and deck outputs per unit displacement, velocity
    and acceleration of the state (vehicle coordinates, modal deck), without support motion;
    zero for wheel forces (:func:`fill_wheel_rows`)."""
    rows = np.zeros((3, len(outputs), system.n_dof))
    for i, o in enumerate(outputs):
        if o.wheel_weights is not None:
            continue
        if o.x is None:
            rows[o.quantity, i, o.state_index()] = 1.0
        else:
            modal = system.bridge.deck_modal_values(np.array([o.x]))[0, DIRECTIONS[o.direction]]
            rows[o.quantity, i, system.bridge_slice] = modal
    return rows
