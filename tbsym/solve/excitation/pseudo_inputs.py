"""Pseudo excitations of the earthquake and the track irregularity as input sets (PEM, Sect. 4).

Every pseudo excitation is harmonic, ``x̃(t) = X(t)·e^{iωt}``, with an amplitude ``X`` that
varies only through the modulation g_e and the moving contact. Rates and accelerations are iω
and −ω² times the displacement (Eqs. 29, 33: the derivatives of g_e neglected, as in the paper),
and the loads are formed as ``phase(t) ⊙ (small real matrices @ constant complex blocks)``, with
no per-step complex exponentials over wheelsets.

* :class:`PseudoEarthquake`, column (ω, eigenpair m): foundation f accelerates
  ``β_f·g_e(t − t_f)·e^{iωt}``; the deck under an on-bridge wheelset moves quasi-statically, a
  wheelset past the bridge rides the free field of its own position (docs/model.md §3).
* :class:`PseudoIrregularity`, column (ω, component m): wheelset q reads
  ``sqrt(S_m(ω))·e^{iω(t − t_q)}`` in its own component.

Sampling frequency: a column's loads are formed with the rates of its ω but sampled in time as
``e^{iω_c t}``; ``carrier`` (rad/s per column, default ω itself) sets ω_c. The PEM run sets it to
:func:`~tbsym.solve.engine.harmonic.carrier_frequency` so that Newmark's recurrence answers
every column with the transfer function at ω itself (docs/model.md §7).

Units: ω in rad/s, amplitudes per √(rad/s) of the two-sided PSD (m·√(s/rad), rad·√(s/rad)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.solve.excitation.inputs import GroundInput, TrackInput, lags_of
from tbsym.solve.model.coupled import StepState, real_times
from tbsym.vehicle_schema import N_CONTACT, N_WHEELSET_COORDINATES, N_WHEELSETS


def _sampled(columns) -> np.ndarray:
    """The frequencies (rad/s) at which the columns are sampled in time (module notes)."""
    return columns.omega if columns.carrier is None else columns.carrier


@dataclass
class PseudoEarthquake(GroundInput):
    """Pseudo ground accelerations of Eq. (27) for the columns (ω_k, pseudo excitation m).

    ``omega`` (k,) rad/s; ``foundation_amplitude`` (N, 2, k) complex: foundation f accelerates
    ``foundation_amplitude[f]·g_e(t − t_f)·e^{iωt}`` (lateral, vertical; m/s²·√(s/rad));
    ``foundation_lag`` (N,) s, the lags t_f of the modulation; ``modulation`` the callable g_e(t);
    ``apparent_velocity`` ve (m/s): ground past the right abutment at x lags by τ = x/ve and
    repeats the last foundation's motion delayed by τ − t_N (the wave passes on).
    """

    omega: np.ndarray
    foundation_amplitude: np.ndarray
    foundation_lag: np.ndarray
    modulation: object
    apparent_velocity: float = np.inf
    carrier: np.ndarray | None = None

    dtype = np.dtype(complex)

    @classmethod
    def wave_passage(cls, omega, amplitude, foundation_lag, modulation,
                     apparent_velocity: float = np.inf) -> "PseudoEarthquake":
        """Coherent input with wave passage: ``amplitude`` (2, k) = sqrt(λ_m)·q_m of Eq. (20),
        foundation f lagging by t_f (s): ``amplitude·e^{−iωt_f}``."""
        lag = np.asarray(foundation_lag, dtype=float)
        phase = np.exp(-1j * np.asarray(omega)[None, :] * lag[:, None])  # (N, k)
        return cls(np.asarray(omega), phase[:, None, :] * np.asarray(amplitude)[None], lag, modulation,
                   apparent_velocity)

    @property
    def n_columns(self) -> int:
        return self.omega.size

    def _motion(self, t: float, envelope, amplitude):
        # the displacement once; velocity and acceleration are iω and −ω² times it (Eq. 29)
        w = self.omega
        displacement = (envelope[..., None, None] / (-(w**2))) * amplitude * np.exp(1j * _sampled(self) * t)
        return displacement, displacement * (1j * w), displacement * (-(w**2))

    def foundation_motion(self, t: float):
        return self._motion(t, self.modulation(t - self.foundation_lag), self.foundation_amplitude)

    def beyond_motion(self, t: float, x: np.ndarray):
        lags = lags_of(x, self.apparent_velocity)
        delay = (lags - self.foundation_lag[-1])[..., None, None]
        amplitude = self.foundation_amplitude[-1] * np.exp(-1j * self.omega * delay)
        return self._motion(t, self.modulation(t - lags), amplitude)

    def wheelset_motion(self, step: StepState, W: np.ndarray | None = None) -> np.ndarray:
        # one product: rates and accelerations are iω and −ω² times the displacement (Eq. 29)
        w = self._to_wheelsets(step, W, self.ground_points(step)[0])
        return np.concatenate([w, w * (1j * self.omega), w * (-(self.omega**2))], axis=1)


@dataclass
class PseudoIrregularity(TrackInput):
    """Pseudo irregularities of Eqs. (32–33) for the columns (ω_k, component m).

    ``omega`` (k,) rad/s; ``component`` (k,) in 0, 1, 2 = ry, rθ, rz; ``amplitude`` (k,)
    = sqrt(S_m(ω)) (m·√(s/rad) or rad·√(s/rad)); ``wheelset_lag`` (Nv, 4) s behind the first
    wheelset. Wheelset q reads ``amplitude·exp(iω(t − t_q))`` in its own component; rate and
    acceleration are that times iω and −ω².
    """

    omega: np.ndarray
    component: np.ndarray
    amplitude: np.ndarray
    wheelset_lag: np.ndarray
    carrier: np.ndarray | None = None

    dtype = np.dtype(complex)

    @property
    def n_columns(self) -> int:
        return self.omega.size

    def selector(self) -> np.ndarray:
        """(Nv, 12, k): each column's amplitude in its own component of every wheelset."""
        nv, k = self.wheelset_lag.shape[0], self.omega.size
        selector = np.zeros((nv, N_WHEELSETS, N_WHEELSET_COORDINATES, k))
        selector[:, :, self.component, np.arange(k)] = self.amplitude
        return selector.reshape(nv, N_CONTACT, k)

    def lag(self) -> np.ndarray:
        """(Nv, 12) lag of every wheelset coordinate (s)."""
        return np.repeat(self.wheelset_lag, N_WHEELSET_COORDINATES, axis=1)

    def _prepare(self, system) -> None:
        """The constant complex blocks of the factored loads (once per system)."""
        if getattr(self, "_system", None) is system:
            return
        self._system = system
        w = self.omega
        self._r_hat = self.selector() * np.exp(-1j * w * self.lag()[..., None])  # (Nv, 12, k)
        # vehicle rows: −(Kvw + iωCvw)·r̂
        self._vehicle_load = -(np.matmul(system.Kvw, self._r_hat)
                               + 1j * w * np.matmul(system.Cvw, self._r_hat)).reshape(system.n_vehicle_dof, -1)
        # Bridge rows per component m: a column of component m excites only the rows of component
        # m of every wheelset, in each of the blocks [r̂; iω·r̂; −ω²·r̂] that the bridge-row
        # matrices Pb (36 columns per vehicle) act on: a third of the product.
        self._groups = []
        for m in range(N_WHEELSET_COORDINATES):
            columns = np.flatnonzero(self.component == m)
            if columns.size == 0:
                continue
            rows = np.array([block * N_CONTACT + N_WHEELSET_COORDINATES * wheel + m
                             for block in range(3) for wheel in range(N_WHEELSETS)])
            r = self._r_hat[:, N_WHEELSET_COORDINATES * np.arange(N_WHEELSETS) + m][:, :, columns]  # (Nv, 4, k_m)
            wm = w[columns]
            stack = np.concatenate([r, r * (1j * wm), r * (-(wm**2))], axis=1)  # (Nv, 12, k_m)
            contiguous = columns[-1] - columns[0] == columns.size - 1  # the sources' order: one run per component
            self._groups.append((slice(int(columns[0]), int(columns[-1]) + 1) if contiguous else columns, rows,
                                 np.ascontiguousarray(stack.reshape(-1, columns.size))))
        self._blocks_as = {}  # dtype -> (vehicle rows, bridge-row groups) in the load block's precision

    def track(self, step: StepState):
        self._prepare(step.system)
        r = self._r_hat * np.exp(1j * _sampled(self) * step.t)
        return r, r * (1j * self.omega), r * (-(self.omega**2))

    def track_of(self, step: StepState, vehicles):
        # the loads are factored (below) and never form the track: only the asked vehicles' rows
        self._prepare(step.system)
        r = self._r_hat[np.asarray(vehicles, dtype=int)] * np.exp(1j * _sampled(self) * step.t)
        return r, r * (1j * self.omega), r * (-(self.omega**2))

    def loads(self, step: StepState) -> np.ndarray:
        F = np.empty((step.system.n_dof, self.n_columns), dtype=complex)
        self.loads_into(step, F)
        return F

    def loads_into(self, step: StepState, F: np.ndarray) -> None:
        system = step.system
        if system.n_vehicles == 0:
            F[:] = 0.0
            return
        self._prepare(system)
        phase = np.exp(1j * _sampled(self) * step.t).astype(F.dtype)
        vehicle_load, groups = self._constant_blocks_as(F.dtype)
        np.multiply(vehicle_load, phase, out=F[: system.n_vehicle_dof])
        # the bridge rows of the vehicles with a wheelset on the bridge (a contiguous range of the
        # train): the others' Pb vanish
        on = np.flatnonzero(step.contact.on_bridge.any(axis=1))
        if on.size == 0:
            F[system.bridge_slice] = 0.0
            return
        first, last = int(on[0]), int(on[-1]) + 1
        for columns, rows, stack in groups:
            Pb = step.matrices.Pb[first:last, :, rows].transpose(1, 0, 2).reshape(system.n_modes, -1)
            part = stack[first * rows.size:last * rows.size]  # rows vehicle-major, 12 per vehicle
            if isinstance(columns, slice):
                block = F[system.bridge_slice, columns]
                real_times(Pb, part, out=block)
                block *= phase[columns]
            else:
                F[system.bridge_slice, columns] = real_times(Pb, part) * phase[columns]

    def _constant_blocks_as(self, dtype) -> tuple:
        """The vehicle rows and the bridge rows' groups in ``dtype``, the load block's precision
        (single precision: products of complex64, no cast per element)."""
        blocks = self._blocks_as.get(dtype)
        if blocks is None:
            blocks = self._blocks_as[dtype] = (self._vehicle_load.astype(dtype),
                                               [(columns, rows, stack.astype(dtype)) for columns, rows, stack in self._groups])
        return blocks
