"""Pseudo-excitation loads of the train–bridge system, factored by their harmonic phase.

Every pseudo excitation is harmonic, ``x̃(t) = X(t)·e^{iωt}``, with an amplitude ``X`` that
varies only through the modulation g_e and the moving contact. The loads are therefore formed as
``phase(t) ⊙ (a few small real matrices @ constant complex blocks)``, with no per-step complex
exponentials over wheelsets, and with rates and accelerations taken as iω and −ω² times the
displacement (Eqs. 29, 33).

Earthquake columns (ω, eigenpair m): foundation f moves ``β_f·g_e(t − t_f)·e^{iωt}`` in
acceleration, ``β_f = sqrt(λ_m)·q_m·e^{−iωt_f}``; the deck under an on-bridge wheelset moves
quasi-statically with its influence row ``S``; a wheelset off the bridge rides the free field of
its own position (lag max(x, 0)/ve, docs/model.md §3), or rigid ground.

Irregularity columns (ω, component m): wheelset q reads ``sqrt(S_m(ω))·e^{−iωt_q}·e^{iωt}``.

The general input path (:class:`~tbsym.solve.model.response.TrainBridgeProblem`) computes the same loads
without the factoring; a test checks they agree.
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.model.coupled import TrainBridgeSystem, real_times
from tbsym.solve.engine.linear_system import OutputMatrices
from tbsym.solve.excitation.inputs import PseudoEarthquake, PseudoIrregularity
from tbsym.solve.model.response import DIRECTIONS, Output, constant_output_rows, fill_wheel_rows, wheel_groups
from tbsym.vehicle_schema import N_CONTACT, N_WHEELSET_COORDINATES, N_WHEELSETS


class PseudoProblem:
    """Engine problem for PEM columns: earthquake columns, then irregularity columns, then
    (``gravity``) one real column under gravity alone, whose response is the mean. The gravity
    column is integrated about ``gravity_reference`` u_s (the static state at the start): its
    load is ``F_g(t) − K(t)·u_s`` and the mean response is u_s plus its response."""

    def __init__(self, system: TrainBridgeSystem, earthquake: PseudoEarthquake | None,
                 irregularity: PseudoIrregularity | None, ve: float = np.inf, gravity: bool = False):
        self.system = system
        self.n_dof = system.n_dof
        self.ve = float(ve)
        self.earthquake = earthquake
        self.irregularity = irregularity
        self.k_e = 0 if earthquake is None else earthquake.n_columns
        self.k_r = 0 if irregularity is None else irregularity.n_columns
        # a last real column carries gravity: the deterministic mean rides along for free
        self.gravity_column = self.k_e + self.k_r if gravity else None
        self.n_columns = self.k_e + self.k_r + int(gravity)
        self.eq_columns = slice(0, self.k_e)
        self.irr_columns = slice(self.k_e, self.k_e + self.k_r)
        self.omega = np.concatenate([
            earthquake.omega if earthquake is not None else np.zeros(0),
            irregularity.omega if irregularity is not None else np.zeros(0),
            np.zeros(int(gravity)),
        ])
        nv = system.n_vehicles
        if irregularity is not None and nv:
            w = irregularity.omega
            r_hat = irregularity.selector() * np.exp(-1j * w * irregularity.lag()[..., None])  # (Nv, 12, k_r)
            self._r_hat = np.broadcast_to(r_hat, (nv, N_CONTACT, self.k_r))
            # vehicle rows: −(Kvw + iωCvw)·r̂ ; bridge rows per vehicle: (Pr1_d + iωPr2_d − ω²Pr3_d)·r̂
            self._f_irr = -(np.matmul(system.Kvw, r_hat) + 1j * w * np.matmul(system.Cvw, r_hat))
            self._f_irr = self._f_irr.reshape(system.n_vehicle_dof, self.k_r)
            # Bridge rows per component m: a column of component m excites only the rows of
            # component m of every wheelset, in each of the blocks [r̂; iω·r̂; −ω²·r̂] that the
            # bridge-row matrices Pb (36 columns per vehicle) act on.
            self._irr_groups = []
            for m in range(N_WHEELSET_COORDINATES):
                columns = np.flatnonzero(irregularity.component == m)
                if columns.size == 0:
                    continue
                rows = np.array([block * N_CONTACT + N_WHEELSET_COORDINATES * wheel + m
                                 for block in range(3) for wheel in range(N_WHEELSETS)])
                r = r_hat[:, N_WHEELSET_COORDINATES * np.arange(N_WHEELSETS) + m][:, :, columns]  # (Nv, 4, k_m)
                wm = w[columns]
                stack = np.concatenate([r, r * (1j * wm), r * (-(wm**2))], axis=1)  # (Nv, 12, k_m)
                self._irr_groups.append((self.k_e + columns, rows, np.ascontiguousarray(stack.reshape(-1, columns.size))))
        self._F = np.zeros((self.n_dof, self.n_columns), dtype=complex)
        self.gravity_reference = np.zeros(self.n_dof)  # u_s, set by the caller (static state at t0)
        self._t = None

    # -- per-step state ---------------------------------------------------------------------
    def at(self, t: float):
        if self._t != t:
            self._contact = self.system.contact(t, self.ve)
            self._matrices = self.system.matrices(self._contact)
            self._t = t
        return self._contact, self._matrices

    def matrices(self, t: float):
        _, m = self.at(t)
        return m.M, m.C, m.K

    def phase(self, t: float) -> np.ndarray:
        return np.exp(1j * self.omega * t)

    def ground_displacement(self, t: float) -> np.ndarray:
        """Foundation displacements without the phase, (N·2, k_e) (m·√(s/rad)): g_e(t − t_f)·a_f/(−ω²)."""
        eq = self.earthquake
        envelope = eq.modulation(t - eq.foundation_lag)  # (N,)
        return (envelope[:, None, None] * eq.foundation_amplitude / (-(eq.omega**2))).reshape(-1, self.k_e)

    def loads(self, t: float) -> np.ndarray:
        """Load columns (n_dof, n_columns) at t (s); the array is reused by the next call."""
        contact, matrices = self.at(t)
        system = self.system
        F = self._F
        phase = self.phase(t)
        if self.k_e:
            F[:, self.eq_columns] = self._earthquake_loads(t, contact, matrices, phase[self.eq_columns])
        if self.k_r and system.n_vehicles:
            cols = self.irr_columns
            np.multiply(self._f_irr, phase[cols], out=F[: system.n_vehicle_dof, cols])
            for columns, rows, stack in self._irr_groups:
                Pb = matrices.Pb[:, :, rows].transpose(1, 0, 2).reshape(system.n_modes, -1)  # (n, Nv·12)
                F[system.bridge_slice, columns] = real_times(Pb, stack) * phase[columns]
        if self.gravity_column is not None:
            # about the static state u_s at the start: small numbers, accurate in single precision
            F[:, self.gravity_column] = system.gravity_load(matrices) - matrices.K @ self.gravity_reference
        return F

    def _earthquake_loads(self, t, contact, matrices, phase) -> np.ndarray:
        rows_u, rows_v, rows_a, lags = self.system.ground_load_rows(contact, matrices)
        eq = self.earthquake
        w = eq.omega
        D = self.ground_displacement(t)
        if lags.size:  # wheelsets past the bridge ride the free field of their own position
            virtual = eq.ground_motion(t, lags)[0] * np.exp(-1j * w * t)  # displacement, phase removed
            D = np.vstack([D, virtual.reshape(-1, self.k_e)])
        D = D * phase
        # one gemm: rows per unit ground displacement, velocity (iω·D) and acceleration (−ω²·D)
        return real_times(np.hstack([rows_u, rows_v, rows_a]), np.vstack([D, D * (1j * w), D * (-(w**2))]))

    # -- outputs ----------------------------------------------------------------------------
    def output_rows(self, outputs: list[Output], t: float | None = None) -> OutputMatrices:
        """Rows giving each output's dynamic part from the state (vehicle DOFs, modal deck); the
        rows of wheel forces follow the contact at ``t`` (s). The constant rows are built once
        per output list, the wheel rows once per t."""
        if getattr(self, "_rows_outputs", None) is not outputs:
            self._rows_outputs, self._rows_t = outputs, None
            self._constant_rows = constant_output_rows(self.system, outputs)
            self._groups = wheel_groups(outputs)
            self._wheel_static = np.zeros(len(outputs))
            self._rows = OutputMatrices(*self._constant_rows)
        if self._groups and self._rows_t != t:
            rows = self._constant_rows.copy()
            self._wheel_static = fill_wheel_rows(self.system, self.at(t)[0], self._groups, rows)
            self._rows, self._rows_t = OutputMatrices(u_rows=rows[0], v_rows=rows[1], a_rows=rows[2]), t
        return self._rows

    def output_matrices(self, outputs: list[Output]):
        """The engine's output rows: constant, or a function of t (s) when wheel forces are asked for."""
        if wheel_groups(outputs):
            return lambda t: self.output_rows(outputs, t)
        return self.output_rows(outputs)

    def quasi_static_rows(self, outputs: list[Output]) -> np.ndarray:
        """(n_out, 2N) quasi-static deck output per unit foundation displacement (zero for vehicles)."""
        system = self.system
        rows = np.zeros((len(outputs), system.n_foundations * 2))
        for i, o in enumerate(outputs):
            if o.x is not None:
                values = system.bridge.deck_support_values(np.array([o.x]))[0, DIRECTIONS[o.direction]]
                rows[i] = values[system.bridge.foundation_support_index].ravel()
        return rows

    def quasi_static_outputs(self, rows: np.ndarray, quantity: np.ndarray, t: float) -> np.ndarray:
        """Quasi-static part (n_out, n_columns) of the deck outputs at t: zero for irregularities."""
        y = np.zeros((rows.shape[0], self.n_columns), dtype=complex)
        if self.k_e:
            w = self.earthquake.omega
            base = rows @ self.ground_displacement(t)  # (n_out, k_e)
            factor = np.where(quantity[:, None] == 0, 1.0, np.where(quantity[:, None] == 1, 1j * w, -(w**2)))
            y[:, self.eq_columns] = base * factor * np.exp(1j * w * t)
        return y

    def wheel_input_outputs(self, outputs: list[Output], t: float) -> np.ndarray:
        """Part (n_out, n_columns) of the wheel-force outputs fed straight through from the
        wheelset input (ground, quasi-static deck, irregularities) at t (s); zero for the rest
        and for the gravity column (its static part is in :meth:`mean_offset`)."""
        y = np.zeros((len(outputs), self.n_columns), dtype=complex)
        self.output_rows(outputs, t)
        groups = self._groups
        if not groups:
            return y
        contact, _ = self.at(t)
        phase = self.phase(t)
        if self.k_e:
            W, lags = self.system.wheelset_ground_map(contact)
            eq = self.earthquake
            D = self.ground_displacement(t)
            if lags.size:
                virtual = eq.ground_motion(t, lags)[0] * np.exp(-1j * eq.omega * t)
                D = np.vstack([D, virtual.reshape(-1, self.k_e)])
            D = D * phase[self.eq_columns]
        for vehicle, index, weights in groups:
            rows_w = self.system.wheel_force_rows(contact, vehicle, weights)[3]  # (k, 36) on [w; ẇ; ẅ]
            # one product per input block: [w; ẇ; ẅ] = [ŵ; iω·ŵ; −ω²·ŵ] of every column
            stacked = np.vstack([rows_w[:, b * N_CONTACT:(b + 1) * N_CONTACT] for b in range(3)])
            k = len(index)
            if self.k_e:
                w = self.earthquake.omega
                part = real_times(stacked, real_times(W[vehicle], D))
                y[index, self.eq_columns] = part[:k] + part[k:2 * k] * (1j * w) + part[2 * k:] * (-(w**2))
            if self.k_r:
                w = self.irregularity.omega
                part = real_times(stacked, self._r_hat[vehicle] * phase[self.irr_columns])
                y[index, self.irr_columns] = part[:k] + part[k:2 * k] * (1j * w) + part[2 * k:] * (-(w**2))
        return y

    def mean_offset(self, outputs: list[Output], t: float) -> np.ndarray:
        """(n_out,) what the mean adds to the gravity column's outputs at t (s): the outputs of
        the static state u_s it is integrated about, and the static wheel forces."""
        rows = self.output_rows(outputs, t)
        return rows.u_rows @ self.gravity_reference + self._wheel_static

