"""What drives the train–bridge system, one load column at a time: the input-set interface.

Every analysis (pseudo excitations, Monte Carlo samples, a recorded ground motion, a measured
track profile) is a set of ``n_columns`` load columns on the same engine. An :class:`InputSet`
gives, at the :class:`~tbsym.solve.model.coupled.StepState` of a time t (s):

* ``loads(step)``: its load columns (n_dof, n_columns) (N, N·m; modal force on the bridge);
* ``support_motion(step)``: the foundations' displacement, velocity and acceleration, each
  (2N, n_columns), rows foundation-major (uy, uz) (m, m/s, m/s²), or None for an input that
  moves no foundation: the deck outputs add their quasi-static field;
* ``wheelset_input(step, vehicles=None)``: ``[w; ẇ; ẅ]`` (Nv, 36, n_columns), the wheelset
  motion the modal deck does not carry (ground, quasi-static deck, irregularities; m, rad and
  their rates), or None: the wheel–rail forces feed it straight through. ``vehicles`` (0-based
  indices): only those vehicles' rows, (len(vehicles), 36, n_columns), for the wheel forces of
  the assessed vehicles alone.

Two families share their physics here: a :class:`GroundInput` gives the free-field motion of its
ground points (the foundations, then the ground under every wheelset past the bridge), and the
loads, support motion and wheelset input follow; a :class:`TrackInput` gives the irregularities
(ry m, rθ rad, rz m) under every wheelset and their first and second time derivatives, (Nv, 12, k)
each, wheelset-major like the wheelset coordinates ``w``. A new kind of input (a force on the
deck, a wind load) implements :class:`InputSet` directly.

Values are cached per step (the problem asks each input set for loads, support motion and
wheelset input of the same step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.model.coupled import StepState, real_times
from tbsym.vehicle_schema import N_CONTACT


class InputSet:
    """Load columns of one input; see the module notes. ``dtype`` float, or complex for pseudo
    excitations."""

    n_columns: int = 1
    dtype = np.dtype(float)

    def loads(self, step: StepState) -> np.ndarray:
        raise NotImplementedError

    def loads_into(self, step: StepState, out: np.ndarray) -> None:
        """:meth:`loads` written into ``out`` (n_dof, n_columns), a view of the problem's load
        block, possibly of lower precision; input sets with large loads form them in place."""
        out[...] = self.loads(step)

    def support_motion(self, step: StepState):
        return None

    def wheelset_input(self, step: StepState, vehicles=None):
        return None


class _StepCache:
    """One value per step, computed on first use."""

    def __init__(self):
        self._step = None
        self._value = None

    def get(self, step: StepState, compute):
        if self._step is not step:
            self._value, self._step = compute(step), step
        return self._value

    def holds(self, step: StepState) -> bool:
        return self._step is step


class GroundInput(InputSet):
    """Free-field ground motion: the foundations move, and so does the ground under the wheelsets
    past the bridge. Subclasses give :meth:`foundation_motion` and :meth:`beyond_motion`."""

    def foundation_motion(self, t: float):
        """Foundation (disp, vel, acc) at t (s), (N, 2, k) each (m, m/s, m/s²)."""
        raise NotImplementedError

    def beyond_motion(self, t: float, x: np.ndarray):
        """Free field (disp, vel, acc) at the positions ``x`` (P,) m past the bridge, (P, 2, k) each."""
        raise NotImplementedError

    def ground_points(self, step: StepState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(disp, vel, acc) at the foundations then the points past the bridge, (2N + 2P, k) each."""
        if not hasattr(self, "_points"):
            self._points = _StepCache()
        return self._points.get(step, self._ground_points)

    def _ground_points(self, step: StepState):
        motion = [part.reshape(-1, self.n_columns) for part in self.foundation_motion(step.t)]
        beyond = step.beyond_x
        if beyond.size:
            free = self.beyond_motion(step.t, beyond)
            motion = [np.vstack([m, f.reshape(-1, self.n_columns)]) for m, f in zip(motion, free)]
        return tuple(motion)

    def loads(self, step: StepState) -> np.ndarray:
        # the wheelset-space input the modal deck does not carry, plus the foundations' Eq. (17) load
        return step.system.ground_load(step.matrices, step.contact, step.wheelset_map[0], self.ground_points(step))

    def loads_into(self, step: StepState, out: np.ndarray) -> None:
        step.system.ground_load(step.matrices, step.contact, step.wheelset_map[0], self.ground_points(step), out=out)

    def support_motion(self, step: StepState):
        rows = 2 * step.system.n_foundations
        return tuple(part[:rows] for part in self.ground_points(step))

    def wheelset_input(self, step: StepState, vehicles=None):
        W = step.wheelset_map[0]
        if not hasattr(self, "_wheelset"):
            self._wheelset = _StepCache()
        if vehicles is not None:
            if self._wheelset.holds(step):  # an all-vehicle call of the step formed every vehicle's
                return self._wheelset.get(step, None)[np.asarray(vehicles, dtype=int)]
            return self.wheelset_motion(step, W[np.asarray(vehicles, dtype=int)])
        return self._wheelset.get(step, lambda s: self.wheelset_motion(s))

    def wheelset_motion(self, step: StepState, W: np.ndarray | None = None) -> np.ndarray:
        """``[w; ẇ; ẅ]`` (Nv, 36, k) at the step, or (len(W), 36, k) of the wheelset maps ``W``
        (·, 12, 2N + 2P) of some vehicles."""
        return np.concatenate([self._to_wheelsets(step, W, part) for part in self.ground_points(step)], axis=1)

    @staticmethod
    def _to_wheelsets(step: StepState, W, ground: np.ndarray) -> np.ndarray:
        if W is None:
            return step.system.ground_to_wheelsets(step.contact, step.wheelset_map[0], ground)
        return _wheelset_times(W, ground)


def _wheelset_times(W: np.ndarray, ground: np.ndarray) -> np.ndarray:
    """(Nv, 12, k) wheelset motion of real W (Nv, 12, G) times ground-point motion (G, k)."""
    nv, rows, g = W.shape
    return real_times(W.reshape(nv * rows, g), ground).reshape(nv, rows, -1)


class TrackInput(InputSet):
    """Track irregularities under the wheelsets; subclasses give :meth:`track`."""

    def track(self, step: StepState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r, ṙ, r̈) under every wheelset at the step, (Nv, 12, k) each (m, rad; per s, per s²)."""
        raise NotImplementedError

    def _cached_track(self, step: StepState):
        if not hasattr(self, "_track"):
            self._track = _StepCache()
        return self._track.get(step, self.track)

    def loads(self, step: StepState) -> np.ndarray:
        return step.system.irregularity_load(step.matrices, *self._cached_track(step), contact=step.contact)

    def loads_into(self, step: StepState, out: np.ndarray) -> None:
        step.system.irregularity_load(step.matrices, *self._cached_track(step), contact=step.contact, out=out)

    def track_of(self, step: StepState, vehicles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`track` under the wheelsets of ``vehicles`` (0-based) alone, (len(vehicles), 12, k)
        each; a subclass whose loads do not need every vehicle's may form these rows only."""
        rows = np.asarray(vehicles, dtype=int)
        return tuple(part[rows] for part in self._cached_track(step))

    def wheelset_input(self, step: StepState, vehicles=None):
        parts = self._cached_track(step) if vehicles is None else self.track_of(step, vehicles)
        return np.concatenate(parts, axis=1)


def cubic_weights(u: np.ndarray) -> np.ndarray:
    """Four-point Lagrange weights for nodes −1, 0, 1, 2 at fractional positions u ∈ [0, 1)."""
    return np.stack([
        -u * (u - 1) * (u - 2) / 6,
        (u + 1) * (u - 1) * (u - 2) / 2,
        -(u + 1) * u * (u - 2) / 2,
        (u + 1) * u * (u - 1) / 6,
    ], axis=-1)


def lags_of(x, apparent_velocity: float) -> np.ndarray:
    """Wave-passage lags x/ve (s) of positions x (m) for the apparent velocity ve (m/s; inf: none)."""
    x = np.asarray(x, dtype=float)
    return x / apparent_velocity if np.isfinite(apparent_velocity) else np.zeros_like(x)


@dataclass
class GroundHistory(GroundInput):
    """Ground motion at the left abutment as time histories, propagated with the wave-passage lag.

    ``dt`` (s) the record's step from t = 0; ``displacement``, ``velocity``, ``acceleration``
    (2, nt, k): lateral and vertical, m, m/s, m/s², for k columns (samples); ``foundation_x``
    (N,) m the foundations' positions and ``apparent_velocity`` ve (m/s): a ground point at x
    reads the record at t − x/ve. Before t = 0 the ground is at rest; after the record it keeps
    its last values (pad the record with quiet). Values between record samples come from
    four-point cubic interpolation.
    """

    dt: float
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    foundation_x: np.ndarray
    apparent_velocity: float = np.inf

    @property
    def n_columns(self) -> int:
        return self.acceleration.shape[-1]

    def at_lags(self, t: float, lags):
        """(disp, vel, acc) at ground points lagging by ``lags`` (s, any shape): (*lags.shape, 2, k)."""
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

    def foundation_motion(self, t: float):
        return self.at_lags(t, lags_of(self.foundation_x, self.apparent_velocity))

    def beyond_motion(self, t: float, x: np.ndarray):
        return self.at_lags(t, lags_of(x, self.apparent_velocity))


@dataclass
class IrregularityProfiles(TrackInput):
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

    def at(self, x: np.ndarray):
        """(r, ṙ, r̈) (Nv, 12, k) under wheelsets at positions ``x`` (Nv, 4) m."""
        out = []
        for order in range(3):
            values = self.profiles.evaluate(x, derivative=order) * self.speed**order  # (k, 3, Nv, 4)
            out.append(np.moveaxis(values, (0, 1), (-1, -2)).reshape(x.shape[0], N_CONTACT, -1))
        return tuple(out)

    def track(self, step: StepState):
        return self.at(step.contact.x)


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
