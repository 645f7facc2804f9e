"""What drives the train–bridge system, one load column at a time.

Every analysis (the gravity mean, pseudo excitations, Monte Carlo samples, a recorded ground
motion) is a set of ``n_columns`` load columns on the same engine. An input set offers, at time
t (s), either or both of

* ``ground_motion(t, lags)``: free-field ground displacement, velocity and acceleration at ground
  points lagging the left abutment by ``lags`` (s, any shape): ``(*lags.shape, 2, k)`` each,
  lateral y and vertical z (m, m/s, m/s²). The wave-passage lag of a foundation at x is x/ve.
  The foundations themselves use ``foundation_motion(t)`` ((N, 2, k) each) when the set has it
  (spatially varying input), else ``ground_motion`` at their lags;
* ``irregularity(t, x)``: the irregularities (ry m, rθ rad, rz m) under the wheelsets at
  positions ``x`` (Nv, 4; m) and their first and second time derivatives, (Nv, 12, k) each,
  wheelset-major like the wheelset coordinates ``w``;

and sets the other to ``None``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError
from tbsym.vehicle_schema import N_CONTACT, N_WHEELSET_COORDINATES, N_WHEELSETS


@dataclass
class PseudoEarthquake:
    """Pseudo ground accelerations of Eq. (27) for the columns (ω_k, pseudo excitation m).

    ``omega`` (k,) rad/s; ``foundation_amplitude`` (N, 2, k) complex: foundation f accelerates
    ``foundation_amplitude[f]·g_e(t − t_f)·e^{iωt}`` (lateral, vertical; m/s²·√(s/rad));
    ``foundation_lag`` (N,) s, the lags t_f of the modulation; ``modulation`` the callable g_e(t).
    Ground beyond the right abutment at lag τ repeats the last foundation's motion delayed by
    τ − t_N (the wave passes on). Velocity and displacement are the acceleration divided by iω and
    −ω² (Eq. 29: derivatives of g_e neglected, as in the paper).
    """

    omega: np.ndarray
    foundation_amplitude: np.ndarray
    foundation_lag: np.ndarray
    modulation: object

    @classmethod
    def wave_passage(cls, omega, amplitude, foundation_lag, modulation) -> "PseudoEarthquake":
        """Coherent input with wave passage: ``amplitude`` (2, k) = sqrt(λ_m)·q_m of Eq. (20),
        foundation f lagging by t_f (s): ``amplitude·e^{−iωt_f}``."""
        lag = np.asarray(foundation_lag, dtype=float)
        phase = np.exp(-1j * np.asarray(omega)[None, :] * lag[:, None])  # (N, k)
        return cls(np.asarray(omega), phase[:, None, :] * np.asarray(amplitude)[None], lag, modulation)

    @property
    def n_columns(self) -> int:
        return self.omega.size

    def _motion(self, t: float, envelope, amplitude):
        acceleration = envelope[..., None, None] * amplitude * np.exp(1j * self.omega * t)
        return acceleration / (-(self.omega**2)), acceleration / (1j * self.omega), acceleration

    def foundation_motion(self, t: float):
        """Foundation (disp, vel, acc), (N, 2, k) each (m, m/s, m/s²)."""
        return self._motion(t, self.modulation(t - self.foundation_lag), self.foundation_amplitude)

    def ground_motion(self, t: float, lags):
        """Free field beyond the right abutment at lags ≥ t_N (s): (*lags.shape, 2, k) each."""
        lags = np.asarray(lags, dtype=float)
        delay = (lags - self.foundation_lag[-1])[..., None, None]
        amplitude = self.foundation_amplitude[-1] * np.exp(-1j * self.omega * delay)
        envelope = self.modulation(t - lags.ravel()).reshape(lags.shape)
        return self._motion(t, envelope, amplitude)

    irregularity = None


@dataclass
class PseudoIrregularity:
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

    ground_motion = None

    def irregularity(self, t: float, x=None):
        r = self.selector() * np.exp(1j * self.omega * (t - self.lag()[..., None]))
        return r, r * (1j * self.omega), r * (-(self.omega**2))


def cubic_weights(u: np.ndarray) -> np.ndarray:
    """Four-point Lagrange weights for nodes −1, 0, 1, 2 at fractional positions u ∈ [0, 1)."""
    return np.stack([
        -u * (u - 1) * (u - 2) / 6,
        (u + 1) * (u - 1) * (u - 2) / 2,
        -(u + 1) * u * (u - 2) / 2,
        (u + 1) * u * (u - 1) / 6,
    ], axis=-1)


@dataclass
class GroundHistory:
    """Ground motion at the left abutment as time histories, propagated with the wave-passage lag.

    ``dt`` (s) the record's step from t = 0; ``displacement``, ``velocity``, ``acceleration``
    (2, nt, k): lateral and vertical, m, m/s, m/s², for k columns (samples). Before t = 0 the
    ground is at rest; after the record it keeps its last values (pad the record with quiet).
    Values between record samples come from four-point cubic interpolation.
    """

    dt: float
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @property
    def n_columns(self) -> int:
        return self.acceleration.shape[-1]

    def ground_motion(self, t: float, lags):
        lags = np.asarray(lags, dtype=float)
        times = (t - lags).ravel()
        nt = self.acceleration.shape[1]
        position = np.clip(times / self.dt, 0.0, nt - 1)
        base = np.clip(np.floor(position).astype(int), 1, nt - 3)
        weights = cubic_weights(position - base)  # (n, 4)
        index = base[:, None] + np.arange(-1, 3)  # (n, 4)
        quiet = times < 0.0
        out = []
        for history in (self.displacement, self.velocity, self.acceleration):
            values = np.einsum("nj,cnjk->nck", weights, history[:, index])  # (n, 2, k)
            values[quiet] = 0.0
            out.append(values.reshape(*lags.shape, 2, -1))
        return tuple(out)

    irregularity = None


@dataclass
class IrregularityProfiles:
    """Track irregularity profiles read by every wheelset at its own position.

    ``profiles`` has ``evaluate(x, derivative) -> (k, 3, *x.shape)`` (m or rad per m^derivative),
    e.g. :class:`tbsym.solve.excitation.track_irregularity.IrregularitySamples` or :class:`ProfileTable`;
    ``speed`` V (m/s) turns space into time: ṙ = V·r′, r̈ = V²·r″.
    """

    profiles: object
    speed: float

    @property
    def n_columns(self) -> int:
        return self.profiles.n_samples

    ground_motion = None

    def irregularity(self, t: float, x):
        out = []
        for order in range(3):
            values = self.profiles.evaluate(x, derivative=order) * self.speed**order  # (k, 3, Nv, 4)
            out.append(np.moveaxis(values, (0, 1), (-1, -2)).reshape(x.shape[0], N_CONTACT, -1))
        return tuple(out)


class ProfileTable:
    """A measured irregularity profile (one column): x (m) and (ry m, rθ rad, rz m) per x, with a
    cubic spline for values and derivatives; zero outside the table."""

    n_samples = 1

    def __init__(self, x: np.ndarray, values: np.ndarray, where: str = "irregularity"):
        from scipy.interpolate import CubicSpline

        x = np.asarray(x, dtype=float)
        values = np.asarray(values, dtype=float)
        if x.ndim != 1 or x.size < 4 or not np.all(np.diff(x) > 0):
            raise InputError(f"{where}: x must increase strictly with at least 4 rows")
        if values.shape != (3, x.size) or not np.all(np.isfinite(values)):
            raise InputError(f"{where}: expected finite ry, rtheta, rz for every x")
        self.x_range = (x[0], x[-1])
        self._spline = CubicSpline(x, values, axis=1)

    def evaluate(self, x, derivative: int = 0) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        inside = (x >= self.x_range[0]) & (x <= self.x_range[1])
        values = self._spline(np.clip(x, *self.x_range), derivative)  # (3, *x.shape)
        return np.where(inside, values, 0.0)[None]


class NoInput:
    """One column with no excitation (the gravity run)."""

    n_columns = 1
    ground_motion = None
    irregularity = None
