"""Stability of Newmark's method: the step limit, the growth per step, the errors that stop a blown-up run.

Stability: unconditional for 2β ≥ γ ≥ ½; for γ ≥ ½, β < γ/2 only while Δt·ω_max ≤
:func:`newmark_stability_limit` = 1/√(γ/2 − β); never for γ < ½. The engine
(:func:`~tbsym.solve.engine.engine.newmark`) integrates what it is given; callers check Δt against the
limit beforehand (tbsym.solve.methods.runner), and a run that still blows up stops with
:class:`NonFiniteStateError` (non-finite state, or ũ past the displacement bound of
:func:`bounded_displacements`).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from contextvars import ContextVar

import numpy as np

from tbsym.errors import InputError

__all__ = [
    "NonFiniteStateError",
    "newmark_stability_limit",
    "newmark_spectral_radius",
    "bounded_displacements",
    "BOUND_CHECK_INTERVAL",
    "run_displacement_bound",
    "grown_past_bound",
    "locate_non_finite",
]


class NonFiniteStateError(InputError):
    """The integrated state became NaN or infinite, or grew past the displacement bound of the
    run (:func:`bounded_displacements`); ``time`` (s) and ``dof`` (state index, −1 for a load)
    locate it.

    An :class:`InputError`: a blow-up follows from what the user chose (Δt, the Newmark
    parameters, an input), and the CLI reports it like any bad input, on one line with exit 2.
    """

    def __init__(self, message: str, time: float, dof: int):
        super().__init__(message)
        self.time = time
        self.dof = dof


def newmark_stability_limit(gamma: float, beta: float) -> float:
    """Ω_crit (rad): the largest ω·Δt at which Newmark's method is stable on an undamped mode of
    circular frequency ω; ``inf`` when it is stable at every step.

    One undamped mode advances by an amplification matrix whose eigenvalues are the roots of
    λ² − 2A₁λ + A₂ with, for Ω = ωΔt (Hughes, *The Finite Element Method*, 1987/2000, §9.1)::

        2A₁ = 2 − (γ + ½)Ω²/(1 + βΩ²),    A₂ = 1 − (γ − ½)Ω²/(1 + βΩ²).

    As 1 − 2A₁ + A₂ = Ω²/(1 + βΩ²) ≥ 0 always, both roots lie in the closed unit disc iff
    A₂ ≤ 1, i.e. γ ≥ ½, and 1 + 2A₁ + A₂ ≥ 0 (no root below −1), i.e. (γ − 2β)Ω² ≤ 2. Hence the
    standard result:

    * 2β ≥ γ ≥ ½: unconditionally stable, ``inf`` (e.g. the default γ = ½, β = ¼);
    * γ ≥ ½, β < γ/2: stable for Ω ≤ Ω_crit = 1/√(γ/2 − β) (2 for γ = ½, β → 0; √6 for the
      Fox–Goodwin β = 1/12). Viscous damping raises the limit when γ > ½ and leaves it for γ = ½,
      so this undamped limit is safe for damped systems;
    * γ < ½: A₂ > 1 at every Ω > 0 — negative numerical damping, every mode grows (by
      √A₂ per step while the roots are complex, :func:`newmark_spectral_radius`). The value
      returned is then the same 1/√(γ/2 − β) (or ``inf``) beyond which a root also leaves
      through −1 and the growth turns violent; it is not a stability limit.

    β ≥ (γ + ½)²/4 in addition keeps the roots complex at every Ω (the high-frequency
    dissipation of γ > ½ works at every step); stability does not need it. A test checks this
    function against the spectral radius of :func:`~tbsym.solve.engine.engine.newmark` itself on one mode.
    """
    gamma, beta = float(gamma), float(beta)
    if not (math.isfinite(gamma) and math.isfinite(beta) and gamma > 0.0 and beta >= 0.0):
        raise InputError(f"Newmark gamma = {gamma!r}, beta = {beta!r}: expected finite numbers, gamma > 0, beta >= 0")
    excess = gamma / 2.0 - beta
    return math.inf if excess <= 0.0 else 1.0 / math.sqrt(excess)


def newmark_spectral_radius(omega_dt, gamma: float, beta: float, damping_ratio: float = 0.0) -> np.ndarray:
    """Spectral radius of Newmark's amplification matrix (growth factor per step of the worst
    solution, –) for one mode ``ü + 2ζω·u̇ + ω²u = 0`` at Ω = ``omega_dt`` = ωΔt (rad).

    Built from the acceleration form of :func:`~tbsym.solve.engine.engine.newmark` on the state
    (u, Δt·u̇); a value above 1 means the step grows that mode. Vectorised over ``omega_dt``.
    """
    omega_dt = np.atleast_1d(np.asarray(omega_dt, dtype=float))
    xi = float(damping_ratio)
    radius = np.empty(omega_dt.shape)
    for index, big_omega in np.ndenumerate(omega_dt):
        # columns: the state after one step from u = 1 and from Δt·v = 1; Δt²·a from equilibrium
        state = np.eye(2)
        a = -(big_omega**2) * state[0] - 2.0 * xi * big_omega * state[1]
        u_pred = state[0] + state[1] + (0.5 - beta) * a
        v_pred = state[1] + (1.0 - gamma) * a
        a_next = -(big_omega**2 * u_pred + 2.0 * xi * big_omega * v_pred) / (
            1.0 + 2.0 * xi * big_omega * gamma + beta * big_omega**2)
        amplification = np.array([u_pred + beta * a_next, v_pred + gamma * a_next])
        radius[index] = np.max(np.abs(np.linalg.eigvals(amplification)))
    return radius


# Displacement bound of the runs inside bounded_displacements (see there).
_DISPLACEMENT_BOUND: ContextVar = ContextVar("tbsym_newmark_displacement_bound", default=None)
# Steps between two checks of the bound: one pass over ũ every so many steps costs well under
# 1 % of a step, and an instability grows by orders of magnitude within that many steps anyway.
BOUND_CHECK_INTERVAL = 16


@contextmanager
def bounded_displacements(bound):
    """Within the block, :func:`~tbsym.solve.engine.engine.newmark` runs not given ``displacement_bound``
    use ``bound`` (a number or an (n_dof,) array, the state's units) and stop with
    :class:`NonFiniteStateError` when a displacement exceeds it.

    A context rather than an argument so that a driver (a case runner) can bound the runs that
    intermediate layers start on its behalf; a context variable, so each thread has its own.
    """
    token = _DISPLACEMENT_BOUND.set(bound)
    try:
        yield
    finally:
        _DISPLACEMENT_BOUND.reset(token)


def run_displacement_bound(bound, n: int) -> np.ndarray | None:
    """The (n,) displacement bound of a run given ``bound`` (None: that of an enclosing
    :func:`bounded_displacements`, if any), or None for no bound."""
    if bound is None:
        bound = _DISPLACEMENT_BOUND.get()
    if bound is None:
        return None
    values = np.broadcast_to(np.asarray(bound, dtype=float), (n,)) if np.ndim(bound) == 0 \
        else np.asarray(bound, dtype=float)
    if values.shape != (n,) or not np.all(values > 0.0) or np.any(np.isnan(values)):
        raise InputError(f"displacement_bound: expected a number > 0 or an ({n},) array of numbers > 0")
    return values


def grown_past_bound(t: float, step: int, U: np.ndarray, bound: np.ndarray) -> NonFiniteStateError | None:
    """The error for the first DOF whose predicted displacement exceeds ``bound``, or None."""
    peak = np.max(np.abs(U), axis=1)
    bad_rows = np.flatnonzero(peak > bound)
    if not bad_rows.size:
        return None
    index = int(bad_rows[0])
    return NonFiniteStateError(
        f"state grew past the displacement bound at t = {t:.6g} s (step {step}): predicted displacement "
        f"of DOF {index} reached {peak[index]:.3g} > {bound[index]:.3g} ({bad_rows.size} rows affected); "
        "the run is unstable",
        time=t,
        dof=index,
    )


def locate_non_finite(t: float, step: int, blocks: list[tuple[str, np.ndarray]]) -> NonFiniteStateError:
    """The error for the first non-finite row among ``blocks`` (name, rows × columns)."""
    for name, block in blocks:
        bad_rows = np.flatnonzero(~np.all(np.isfinite(block), axis=1))
        if bad_rows.size:
            index = int(bad_rows[0])
            where = f"load coefficient row {index}" if name == "load" else f"{name} of DOF {index}"
            return NonFiniteStateError(
                f"state became non-finite at t = {t:.6g} s (step {step}): {where} "
                f"({bad_rows.size} rows affected); the run is unstable or an input is NaN/inf",
                time=t,
                dof=-1 if name == "load" else index,
            )
    return NonFiniteStateError(
        f"state became non-finite at t = {t:.6g} s (step {step}): the run is unstable", time=t, dof=-1
    )
