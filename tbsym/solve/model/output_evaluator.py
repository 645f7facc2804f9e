"""The one evaluator of named outputs, used by PEM, Monte Carlo and time histories alike.

An output is linear in the state and the inputs (docs/model.md §8, §12):

    y = R_u(t)·u + R_v(t)·v + R_a(t)·a  +  Q_q·s_q(t)  +  R_w(t)·w_ext(t)  (+ y_static)

* the state rows ``R`` pick a vehicle coordinate, the modal deck at a point, or the state part
  of a wheel–rail force (its rows follow the contact, so they change with t);
* deck outputs add the quasi-static field ``Q`` of the foundations' motion ``s_q`` (m, m/s or
  m/s², the output's own quantity q); pier base and bearing forces are elastic forces ``K_member·u`` of
  the full displacement, modal part plus quasi-static field of the foundations' displacement;
* wheel–rail forces add the wheelset input ``w_ext = [w; ẇ; ẅ]`` the modal deck does not carry
  (ground, quasi-static deck, irregularities), fed straight through;
* the static wheel forces ``y_static`` belong to the mean (gravity) only.

:meth:`OutputEvaluator.state_rows` gives R for the engine (which forms ``R·[u; v; a]`` inside
its own product), :meth:`OutputEvaluator.input_part` the input terms, :meth:`OutputEvaluator.values`
everything from a state. Units: each output's own (m, m/s², rad, N, …).
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.model.coupled import Contact, TrainBridgeSystem, real_times
from tbsym.solve.model.response import DIRECTIONS, Output


def wheel_groups(outputs: list[Output]) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The wheel-force outputs by vehicle: (vehicle, output indices, weights (k, 16))."""
    groups: dict[int, list[int]] = {}
    for i, o in enumerate(outputs):
        if o.wheel_weights is not None:
            groups.setdefault(o.vehicle, []).append(i)
    return [(vehicle, np.array(index), np.array([outputs[i].wheel_weights for i in index]))
            for vehicle, index in groups.items()]


def constant_output_rows(system: TrainBridgeSystem, outputs: list[Output]) -> np.ndarray:
    """(3, n_out, n_dof): the rows of the vehicle and deck outputs per unit displacement, velocity
    and acceleration of the state (vehicle coordinates, modal deck), without support motion;
    zero for wheel forces."""
    rows = np.zeros((3, len(outputs), system.n_dof))
    for i, o in enumerate(outputs):
        if o.wheel_weights is not None:
            continue
        if o.member is not None:
            rows[0, i, system.bridge_slice] = system.bridge.member_modal_row(*o.member, o.direction)
        elif o.x is None:
            rows[o.quantity, i, o.state_index()] = 1.0
        elif o.deck_force is not None:
            modal = system.bridge.deck_force_modal_values(np.array([o.x]), o.deck_force)[0, DIRECTIONS[o.direction]]
            rows[0, i, system.bridge_slice] = modal
        else:
            modal = system.bridge.deck_modal_values(np.array([o.x]))[0, DIRECTIONS[o.direction]]
            rows[o.quantity, i, system.bridge_slice] = modal
    return rows


def ground_at(foundation_x: np.ndarray, x: float, direction: str) -> np.ndarray:
    """(N, 2) weights on each foundation's (uy, uz) of the ground motion at deck position ``x``
    (m) in ``direction``: linear between the two foundations that enclose x (at ``foundation_x``,
    ascending, m); none for the torsional direction (the ground does not rotate)."""
    weights = np.zeros((foundation_x.size, 2))
    if direction == "torsional":
        return weights
    column = 0 if direction == "lateral" else 1
    right = int(np.clip(np.searchsorted(foundation_x, x, side="right"), 1, foundation_x.size - 1))
    left = right - 1
    share = (x - foundation_x[left]) / (foundation_x[right] - foundation_x[left])
    weights[left, column], weights[right, column] = 1.0 - share, share
    return weights


class OutputEvaluator:
    """Values of ``outputs`` (:class:`~tbsym.solve.model.response.Output`) of ``system`` (module notes)."""

    def __init__(self, system: TrainBridgeSystem, outputs: list[Output]):
        self.system = system
        self.outputs = list(outputs)
        self.n_outputs = len(self.outputs)
        self.constant_rows = constant_output_rows(system, self.outputs)
        self.groups = wheel_groups(self.outputs)
        self.has_wheels = bool(self.groups)
        self.wheel_vehicles = [vehicle for vehicle, _, _ in self.groups]  # 0-based, whose wheel forces are asked
        # deck outputs: quasi-static rows per unit foundation displacement (uy, uz of every foundation)
        self.quasi_rows = np.zeros((self.n_outputs, 2 * system.n_foundations))
        self.quantity = np.array([o.quantity for o in self.outputs], dtype=int)
        for i, o in enumerate(self.outputs):
            if o.x is not None and o.deck_force is not None:  # section forces of the quasi-static field
                values = system.bridge.deck_force_support_values(np.array([o.x]), o.deck_force)[0, DIRECTIONS[o.direction]]
                self.quasi_rows[i] = values[system.bridge.foundation_support_index].ravel()
            elif o.x is not None:
                values = system.bridge.deck_support_values(np.array([o.x]))[0, DIRECTIONS[o.direction]]
                rows = values[system.bridge.foundation_support_index]  # (N, 2): per uy, uz of each foundation
                if o.relative:
                    rows = rows - ground_at(system.bridge.foundation_x, o.x, o.direction)
                self.quasi_rows[i] = rows.ravel()
            elif o.member is not None:  # elastic forces of the quasi-static field (foundation displacements)
                self.quasi_rows[i] = system.bridge.member_support_row(*o.member, o.direction)
        self.deck_by_quantity = [np.flatnonzero((self.quantity == q) & self.quasi_rows.any(axis=1))
                                 for q in range(3)]
        self.has_deck = any(index.size for index in self.deck_by_quantity)
        self._contact = None
        self._rows = self.constant_rows
        self._static = np.zeros(self.n_outputs)
        self._wheel_input_rows = []

    @property
    def time_varying(self) -> bool:
        """True when the state rows follow the contact (wheel–rail forces are asked for)."""
        return self.has_wheels

    def _follow(self, contact: Contact) -> None:
        if not self.has_wheels or contact is self._contact:
            return
        rows = self.constant_rows.copy()
        static = np.zeros(self.n_outputs)
        wheel_input_rows = []
        for vehicle, index, weights in self.groups:
            ru, rv, ra, rw = self.system.wheel_force_rows(contact, vehicle, weights)
            rows[0, index], rows[1, index], rows[2, index] = ru, rv, ra
            static[index] = weights @ self.system.wheel_static[vehicle]
            wheel_input_rows.append((vehicle, index, rw))
        self._contact, self._rows, self._static, self._wheel_input_rows = contact, rows, static, wheel_input_rows

    def state_rows(self, contact: Contact) -> np.ndarray:
        """(3, n_out, n_dof) rows on u, v, a at a contact state (the array is shared: do not write)."""
        self._follow(contact)
        return self._rows

    def static(self, contact: Contact) -> np.ndarray:
        """(n_out,) the static wheel–rail forces (N) at a contact state; zero for other outputs."""
        self._follow(contact)
        return self._static

    def input_part(self, contact: Contact, support, wheelset_input) -> np.ndarray | None:
        """(n_out, k) the input terms: the deck outputs' quasi-static field of the foundations'
        ``support`` motion ((disp, vel, acc), (2N, k) each) and the wheel forces' feed-through of
        ``wheelset_input`` (Nv, 36, k); None when neither applies."""
        parts = []
        if self.has_deck and support is not None:
            parts.append(("deck", support))
        if self.has_wheels and wheelset_input is not None:
            parts.append(("wheels", wheelset_input))
        if not parts:
            return None
        k = (support[0] if support is not None else wheelset_input).shape[-1]
        dtype = np.result_type(*(p[0] if name == "deck" else p for name, p in parts))
        y = np.zeros((self.n_outputs, k), dtype=dtype)
        if self.has_deck and support is not None:
            for q, index in enumerate(self.deck_by_quantity):
                if index.size:
                    y[index] += real_times(self.quasi_rows[index], support[q])
        if self.has_wheels and wheelset_input is not None:
            self._follow(contact)
            for vehicle, index, rows_w in self._wheel_input_rows:
                y[index] += real_times(rows_w, wheelset_input[vehicle])
        return y

    def values(self, contact: Contact, u, v, a, support=None, wheelset_input=None) -> np.ndarray:
        """(n_out, k) outputs of the state (n_dof, k each) and inputs at a contact state,
        without the static wheel forces."""
        rows = self.state_rows(contact)
        y = real_times(rows[0], u) + real_times(rows[1], v) + real_times(rows[2], a)
        extra = self.input_part(contact, support, wheelset_input)
        return y if extra is None else y + extra
