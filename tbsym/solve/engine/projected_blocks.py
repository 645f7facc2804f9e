"""The blocks of the decoupled Newmark step formed from projections instead of dense matrices.

Why: for a :class:`~tbsym.solve.engine.projected_system.ProjectedCoupling` system the elimination
of the spokes onto the hub (:mod:`~tbsym.solve.engine.decoupled_step`) has the form
``Σ_c G_cᵀ·Z_c·G_c`` with small blocks ``Z_c`` (r × r) that do not change during a run. Formed once,
they leave a formation the products with the step's ``G_c`` and the hub's one inverse; the dense
former extracts, multiplies and compares n × n matrices to find the same numbers.

How, with ``A = M + γΔt·C + βΔt²·K`` split as in :mod:`~tbsym.solve.engine.decoupled_step` and,
per spoke c, ``A_c = A_cc``, ``Â_c = γΔt·C_x[c] + βΔt²·K_x[c]`` (so ``A_ch = Â_c·G_c``; the mass
does not couple), ``T̂_c = Â_cᵀ·A_c⁻¹``, once per run::

    Z_c  = M_p + γΔt·C_p + βΔt²·K_p − T̂_c·Â_c       (A's Schur part)
    Zc_c = C_p − T̂_c·C_x[c],   Zk_c = K_p − T̂_c·K_x[c]
    Y_c  = −Â_cᵀ·P_c − [0, C_x[c]ᵀ, K_x[c]ᵀ] (DOF-interleaved)       P_c = A_c⁻¹[I, −C_cc, −K_cc]
    Qc_c = −A_c⁻¹·C_x[c],      Qk_c = −A_c⁻¹·K_x[c]

and per formation, over the attached spokes (those with ``G_c ≠ 0``)::

    S     = A_h + Σ G_cᵀ·Z_c·G_c,    C_eff = C_h + Σ G_cᵀ·Zc_c·G_c,    K_eff likewise
    G_h   = [S⁻¹·G_1ᵀ·Y_1 … | S⁻¹·[I, −C_eff, −K_eff]]
    Q_c   = [0, Qc_c·G_c, Qk_c·G_c]   on [a_h; v_h; u_h]

which are the dense former's ``S``, ``C_hh − T·C_sh``, ``K_hh − T·K_sh``, spoke columns and ``Q``
written with ``A_hs = G_cᵀ·Â_cᵀ``. The step applies the spokes' columns in two stages
(``DecoupledBlocks.through``): first ``Y_c·X_c`` (r rows per spoke, one batched product), then
``S⁻¹·G_cᵀ`` on those, r·k columns of the hub's product where the dense former has 3s·k: on the
Sect. 6.1 case 1 270 instead of 2 750 multiply–adds per attached vehicle, column and step. The
numbers are those of :class:`~tbsym.solve.engine.decoupled_step.BlockFormer` to rounding
(tests/test_engine_projected.py).
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.engine.decoupled_step import (DecoupledBlocks, acceleration_rows, dof_runs, held_spoke_rows,
                                               interleaved_gain, on_held_state, output_rows, spoke_inverses,
                                               with_checksum)
from tbsym.solve.engine.newmark_kernels import explicit_inverse
from tbsym.solve.engine.projected_system import ProjectedCoupling, ProjectedMatrices

__all__ = ["ProjectedBlockFormer"]


class _SpokeConstants:
    """What the formations of a run take from the constant blocks of a coupling (module notes):
    per spoke the unscaled ``P`` (s, 3s), its held rows with the checksum (s + 1, 3s), ``[Z; Zc;
    Zk]`` stacked (3r, r), ``Y`` on the held state (r, 3s) and ``[Qc; Qk]`` side by side (s, 2r);
    the hub's A, C, K."""

    def __init__(self, coupling: ProjectedCoupling, dt: float, gamma: float, beta: float, work, t: float):
        gd, bd = gamma * dt, beta * dt * dt
        (M_s, C_s, K_s), (M_h, C_h, K_h) = coupling.spoke, coupling.hub
        (C_x, K_x), (M_p, C_p, K_p) = coupling.cross, coupling.projected
        k, s, r, _ = coupling.shape
        self.hub = (M_h + gd * C_h + bd * K_h, C_h, K_h)
        if not k:
            return
        A = M_s + gd * C_s + bd * K_s
        inverse = spoke_inverses(A, t)
        self.P = interleaved_gain(inverse, C_s, K_s)  # (k, s, 3s)
        self.P_spokes = held_spoke_rows(self.P, dt, work)
        A_cross = gd * C_x + bd * K_x  # (k, s, r)
        T = np.swapaxes(A_cross, 1, 2) @ inverse  # (k, r, s)
        self.Z = np.concatenate([M_p + gd * C_p + bd * K_p - T @ A_cross, C_p - T @ C_x, K_p - T @ K_x], axis=1)
        Y = -(np.swapaxes(A_cross, 1, 2) @ self.P)  # (k, r, 3s)
        Y[:, :, 1::3] -= np.swapaxes(C_x, 1, 2)
        Y[:, :, 2::3] -= np.swapaxes(K_x, 1, 2)
        self.Y_held = on_held_state(Y, dt).astype(work)  # on [load; Δt·ṽ; ũ]
        self.Q = -(inverse @ np.concatenate([C_x, K_x], axis=2))  # (k, s, 2r)


class ProjectedBlockFormer:
    """Forms the :class:`~tbsym.solve.engine.decoupled_step.DecoupledBlocks` of a step from its
    :class:`~tbsym.solve.engine.projected_system.ProjectedMatrices` (module notes): the spokes
    whose projections vanish first, then the attached ones, then the hub.

    ``n`` DOFs, ``n_out`` output rows, ``dt`` (s), ``gamma``, ``beta`` the Newmark parameters,
    ``work`` the dtype of the product (blocks formed in float64, rounded once)."""

    def __init__(self, n: int, n_out: int, dt: float, gamma: float, beta: float, work):
        self.n, self.n_out, self.work = n, n_out, work
        self.dt, self.gamma, self.beta = dt, gamma, beta
        self._constants: tuple[ProjectedCoupling, _SpokeConstants] | None = None
        self._plan = None  # (attached flags, order, runs, spoke order, P_spokes in that order)

    def _constants_of(self, coupling: ProjectedCoupling, t: float) -> _SpokeConstants:
        if self._constants is None or self._constants[0] is not coupling:
            self._constants = (coupling, _SpokeConstants(coupling, self.dt, self.gamma, self.beta, self.work, t))
            self._plan = None
        return self._constants[1]

    def _plan_for(self, coupling: ProjectedCoupling, constants: _SpokeConstants, attached: np.ndarray):
        """The DOF order of the attached flags ``attached`` (k,), kept while they hold."""
        if self._plan is None or not np.array_equal(self._plan[0], attached):
            spokes = np.concatenate([np.flatnonzero(~attached), np.flatnonzero(attached)]).astype(int)
            order = np.concatenate([coupling.spoke_dofs[spokes].ravel(), coupling.hub_dofs]).astype(int)
            P_spokes = constants.P_spokes[spokes] if spokes.size else None
            self._plan = (attached.copy(), order, dof_runs(order), spokes, P_spokes)
        return self._plan

    def form(self, matrices: ProjectedMatrices, output_blocks, t: float) -> DecoupledBlocks:
        """The blocks of the hub, the spokes and the output rows at the projections of time t (s)."""
        coupling, G = matrices.coupling, matrices.G
        constants = self._constants_of(coupling, t)
        k, s, r, h = coupling.shape
        attached = np.any(G != 0.0, axis=(1, 2)) if k else np.zeros(0, dtype=bool)
        _, order, runs, spokes, P_spokes = self._plan_for(coupling, constants, attached)
        ka = int(attached.sum())
        on = spokes[k - ka:]
        A_h, C_h, K_h = constants.hub
        coupling_rows, through = None, None
        if ka:
            G_on = G[on]  # (ka, r, h)
            schur_parts = (constants.Z[on] @ G_on).reshape(ka, 3, r, h).transpose(0, 2, 1, 3).reshape(ka * r, 3 * h)
            parts = G_on.reshape(ka * r, h).T @ schur_parts  # (h, 3h): Σ Gᵀ·[Z, Zc, Zk]·G
            schur_inverse = explicit_inverse(A_h + parts[:, :h], t)
            G_rows = interleaved_gain(schur_inverse, C_h + parts[:, h:2 * h], K_h + parts[:, 2 * h:])
            # the spokes' columns S⁻¹·G_cᵀ·Y_c applied as S⁻¹·G_cᵀ after Y_c: r rows per spoke, not h
            G_through = (schur_inverse @ G_on.reshape(ka * r, h).T) * (self.dt * self.dt)
            through = (constants.Y_held[on], with_checksum(G_through, self.work))
            coupling_rows = np.zeros((ka, s, 3 * h))  # on the true [a_h; v_h; u_h]: the mass does not couple
            Q_on = constants.Q[on]
            coupling_rows[:, :, h:2 * h] = Q_on[:, :, :r] @ G_on
            coupling_rows[:, :, 2 * h:] = Q_on[:, :, r:] @ G_on
            coupling_rows = coupling_rows.reshape(ka * s, 3 * h)
            Q = np.concatenate([coupling_rows[:, h:2 * h] * self.dt, coupling_rows[:, 2 * h:] * (self.dt * self.dt)],
                               axis=1).astype(self.work)
        else:
            G_rows = interleaved_gain(explicit_inverse(A_h, t), C_h, K_h) if h else np.zeros((0, 0))
            Q = None
        spoke_dofs = coupling.spoke_dofs[spokes]
        P = constants.P[spokes] if k else None
        R, H_read, D_hub = output_rows(self, output_blocks, spoke_dofs, coupling.hub_dofs, P, coupling_rows, ka)
        G_hub = with_checksum(acceleration_rows(G_rows, self.dt), self.work)
        return DecoupledBlocks(order, runs, k, s, ka, h, G_hub, P_spokes, Q, 1 + h, R, H_read, D_hub, through)

