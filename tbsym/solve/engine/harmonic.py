"""Frequency-domain steady state under harmonic loads, and the frequency Newmark's recurrence answers at.

Used to start a Newmark run stationary (pseudo excitations, harmonic Monte Carlo components):
:func:`harmonic_steady_state` solves ``(K − ω²M + iωC)·u = F`` per column, and
:func:`discrete_frequency` is the ω whose continuous steady state
:func:`~tbsym.solve.engine.engine.newmark` reproduces exactly.

Units: ω in rad/s, matrices in kg, N·s/m, N/m, loads in N, the state in m, m/s, m/s².
"""

from __future__ import annotations

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.engine.linear_system import checked_matrices

__all__ = ["carrier_frequency", "discrete_frequency", "independent_blocks", "harmonic_steady_state"]


def discrete_frequency(omega, dt: float, gamma: float = 0.5, beta: float = 0.25) -> np.ndarray:
    """Frequency (rad/s) whose continuous steady state the Newmark recurrence reproduces exactly.

    For average acceleration (γ = ½, β = ¼, the trapezoidal rule) a load sampled as e^{iωt_n} is
    answered by H(ω̃), ω̃ = (2/Δt)·tan(ωΔt/2), velocity iω̃·u: start there and a time-invariant
    system stays stationary from the first step. Other parameters return ω unchanged (the
    continuous steady state, which then rings at the scheme's period error).
    """
    omega = np.asarray(omega, dtype=float)
    if (gamma, beta) != (0.5, 0.25):
        return omega
    return (2.0 / dt) * np.tan(omega * dt / 2.0)


def carrier_frequency(omega, dt: float, gamma: float = 0.5, beta: float = 0.25) -> np.ndarray:
    """The frequency (rad/s) at which to sample a harmonic load so that Newmark's recurrence
    answers with the continuous steady state at ``omega``: the inverse of
    :func:`discrete_frequency`, ω_c = (2/Δt)·arctan(ωΔt/2) for average acceleration (the
    bilinear transform's prewarping). A pseudo excitation whose load is formed with the rates of ω
    (iω, −ω²) but sampled as e^{iω_c t_n} is then answered by H(ω) exactly on a time-invariant
    system, whatever Δt: the step no longer limits the accuracy of the transfer function, only that
    of the system's own variation in time. Other parameters return ω unchanged.
    """
    omega = np.asarray(omega, dtype=float)
    if (gamma, beta) != (0.5, 0.25):
        return omega
    return (2.0 / dt) * np.arctan(omega * dt / 2.0)


def independent_blocks(M, C, K) -> list[np.ndarray]:
    """DOF index sets that M, C and K do not couple (connected components of their pattern)."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    count, label = connected_components(csr_array((M != 0.0) | (C != 0.0) | (K != 0.0)), directed=False)
    return [np.flatnonzero(label == index) for index in range(count)]


def harmonic_steady_state(M, C, K, F, omega) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady state of ``M ü + C u̇ + K u = F·e^{iωt}`` per column, at the time F is given.

    M, C, K: real (n_dof × n_dof; kg, N·s/m, N/m). F: complex load columns (N),
    (n_dof × ncols), the load at the start time. omega: (ncols,) circular
    frequency of each column (rad/s), or a scalar for all.

    Solves ``(K − ω²M + iωC)·u = F`` once per distinct ω (columns sharing an ω
    share the factorisation), block by block where the matrices split into uncoupled parts
    (exact: the blocks do not interact), and returns ``(u, v, a) = (u, iω·u, −ω²·u)``
    (m, m/s, m/s²), each (n_dof × ncols) complex.
    """
    M, C, K = checked_matrices((M, C, K), None, "harmonic_steady_state")
    n = M.shape[0]
    F = np.asarray(F, dtype=np.complex128)
    if F.ndim == 1:
        F = F[:, None]
    if F.ndim != 2 or F.shape[0] != n:
        raise InputError(f"harmonic_steady_state: F shape {F.shape}: expected ({n}, ncols)")
    omega = np.broadcast_to(np.asarray(omega, dtype=float), (F.shape[1],))
    if not np.all(np.isfinite(omega)):
        raise InputError("harmonic_steady_state: omega contains NaN or inf; expected finite rad/s")
    u = np.zeros_like(F)
    blocks = independent_blocks(M, C, K)
    if len(blocks) > 1:  # uncoupled parts (e.g. vehicles off a bridge) are solved one by one
        for block in blocks:
            if np.any(F[block]):
                grid = np.ix_(block, block)
                u[block] = harmonic_steady_state(M[grid], C[grid], K[grid], F[block], omega)[0]
        v = (1j * omega)[None, :] * u
        return u, v, (-(omega**2))[None, :] * u
    distinct, which = np.unique(omega, return_inverse=True)
    order = np.argsort(which, kind="stable")
    counts = np.bincount(which, minlength=distinct.size)

    def dynamic_stiffness(w):
        w = np.asarray(w)[..., None, None]
        return (K - w * w * M) + (1j * w) * C

    def singular(w):
        return InputError(
            f"harmonic_steady_state: K − ω²M + iωC is singular at ω = {w:.6g} rad/s "
            "(an undamped resonance, or a rigid-body mode at ω = 0)"
        )

    if np.all(counts == counts[0]):
        # Equal column counts per ω (the PEM case): batched LAPACK calls over stacks of ω.
        columns = order.reshape(distinct.size, counts[0])
        batch = 32
        for first in range(0, distinct.size, batch):
            block = columns[first : first + batch]
            try:
                solution = np.linalg.solve(dynamic_stiffness(distinct[first : first + batch]),
                                           np.swapaxes(F[:, block], 0, 1))
            except np.linalg.LinAlgError:
                for w in distinct[first : first + batch]:
                    if np.linalg.cond(dynamic_stiffness(w)) > 1e15:
                        raise singular(w) from None
                raise
            u[:, block] = np.swapaxes(solution, 0, 1)
    else:
        bounds = np.concatenate([[0], np.cumsum(counts)])
        for index, w in enumerate(distinct):
            block = order[bounds[index] : bounds[index + 1]]
            try:
                u[:, block] = np.linalg.solve(dynamic_stiffness(w), F[:, block])
            except np.linalg.LinAlgError:
                raise singular(w) from None
    v = (1j * omega)[None, :] * u
    a = (-(omega**2))[None, :] * u
    return u, v, a
