"""The time-dependent train–bridge system of Sect. 3 (Eq. 12, Appendix).

State ``z = [q_1 … q_Nv, u]``: the 15 free coordinates of each vehicle (absolute, m and rad),
then the bridge's modal coordinates ``u`` (√kg·m). With ``G_i(t)`` the modal contact projection
of vehicle i (12 × n, zero rows for wheelsets off the bridge)::

    M(t) = [Mvv_i          0                 ]   C, K alike with
           [0      I + Σ G_iᵀ·Mdd_i·G_i       ]   Cvb_i = Cvd_i·G_i, Kvb_i = Kvd_i·G_i off the diagonal
                                                  and diag(2ζω), diag(ω²) in the bridge block.

Everything the modal deck does not carry reaches the wheelsets as a wheelset-space input
``w_ext = T·d_ext + r`` (Eq. 11): the quasi-static seismic deck motion under on-bridge wheelsets,
the free-field ground motion under wheelsets off the bridge, and the track irregularities ``r``.
Its loads are ``−Kvw·w_ext − Cvw·ẇ_ext`` on the vehicle rows and ``Σ G_iᵀ·[Pr1_d Pr2_d Pr3_d]·
[w_ext; ẇ_ext; ẅ_ext]`` on the bridge rows (the paper's P_r1, P_r2, P_r3), plus the Eq. (17)
modal load of the support accelerations. Gravity is the deterministic load ``[fg_v; Σ G_iᵀ·fg_d]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tbsym.solve.model.bridge import BridgeModel
from tbsym.solve.model.train import Train
from tbsym.vehicle_schema import (
    DECK_POINT_COORDINATES,
    FREE_COORDINATES,
    N_CONTACT,
    N_DECK_POINT_COORDINATES,
    N_FREE,
    N_WHEEL_FORCES,
    N_WHEELSET_COORDINATES,
    N_WHEELSETS,
)

GROUND_MODELS = ("moving", "rigid")
# deck-point components a wheelset off the bridge takes from the ground's lateral and vertical motion
YB, ZB = DECK_POINT_COORDINATES.index("Yb"), DECK_POINT_COORDINATES.index("Zb")


@dataclass
class Contact:
    """Where the wheelsets are at one time and how they see the deck."""

    x: np.ndarray  # (Nv, 4) wheelset positions, m from the bridge's left end
    on_bridge: np.ndarray  # (Nv, 4) bool
    G: np.ndarray  # (Nv, 12, n_modes) modal deck values under the wheelsets, zero off the bridge
    S: np.ndarray  # (Nv, 12, N, 2) quasi-static deck values per unit foundation (uy, uz), zero off


class CoupledMatrices:
    """The coupled system at one time: the bridge-row load matrices and, formed on first use, the
    dense M, C, K from the projections of the vehicles with a wheelset on the bridge.

    ``on`` the indices of those vehicles, ``G`` (len(on), 12, n) their modal contact projections;
    ``Pb`` (Nv, n, 36) bridge loads per unit [w; ẇ; ẅ] of each vehicle (zero off the bridge);
    ``fgb`` (n,) gravity on the modes."""

    def __init__(self, system: "TrainBridgeSystem", on: np.ndarray, G: np.ndarray, Pb, fgb):
        self._system, self.on, self.G = system, on, G
        self.Pb, self.fgb = Pb, fgb

    @cached_property
    def _dense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        system, G = self._system, self.G
        k, n = self.on.size, system.n_modes
        across = system._deck_cross_rows[self.on] @ G  # (k, 30, n): [Cvb; Kvb] = [Cvd; Kvd]·G
        deck = (system._deck_block_rows[self.on] @ G).reshape(k, 3, N_CONTACT, n)  # [Mdd·G; Cdd·G; Kdd·G]
        # Σ Gᵀ·X·G over the vehicles, (n, 3n)
        sums = G.reshape(k * N_CONTACT, n).T @ deck.transpose(0, 2, 1, 3).reshape(k * N_CONTACT, 3 * n)
        M, C, K = system._M0.copy(), system._C0.copy(), system._K0.copy()
        b = system.bridge_slice
        for which, matrix in enumerate((M, C, K)):
            matrix[b, b] += sums[:, which * n:(which + 1) * n]
            for j, vehicle in enumerate(self.on) if which else ():
                rows = system.vehicle_slice(int(vehicle))
                block = across[j, (which - 1) * N_FREE:which * N_FREE]
                matrix[rows, b] = block
                matrix[b, rows] = block.T
        return M, C, K

    @property
    def M(self) -> np.ndarray:
        """(n_dof, n_dof) the coupled mass matrix (kg, kg·m², modal on the bridge)."""
        return self._dense[0]

    @property
    def C(self) -> np.ndarray:
        """(n_dof, n_dof) the coupled damping matrix."""
        return self._dense[1]

    @property
    def K(self) -> np.ndarray:
        """(n_dof, n_dof) the coupled stiffness matrix."""
        return self._dense[2]

    def stiffness_times(self, u: np.ndarray) -> np.ndarray:
        """``K·u`` (n_dof,) for a state ``u`` (n_dof,) without forming K (N, N·m, modal force):
        through the deck under the vehicles, ``d = G·u_b`` (len(on), 12)."""
        system = self._system
        b = system.bridge_slice
        Kvd, Kdd = system.deck_cross[1][self.on], system.deck_blocks[2][self.on]
        u_v = u[: system.n_vehicle_dof].reshape(system.n_vehicles, N_FREE)[self.on]
        deck = self.G @ u[b]
        Ku = system._K0 @ u
        Ku[: system.n_vehicle_dof].reshape(system.n_vehicles, N_FREE)[self.on] += np.einsum("kfd,kd->kf", Kvd, deck)
        Ku[b] += np.einsum("kdn,kd->n", self.G, np.einsum("kfd,kf->kd", Kvd, u_v) + np.einsum("kde,ke->kd", Kdd, deck))
        return Ku


class TrainBridgeSystem:
    """Coupled train–bridge matrices and loads at any time.

    ``ground`` = "moving" (default): wheelsets off the bridge ride on ground that moves with the
    free-field earthquake at their own position, lag max(x, 0)/ve (docs/model.md §3, continuous with the
    abutments); "rigid": the paper's rigid ground off the bridge.
    """

    def __init__(self, bridge: BridgeModel, train: Train, ground: str = "moving"):
        if ground not in GROUND_MODELS:
            raise ValueError(f"ground = {ground!r}: allowed {', '.join(GROUND_MODELS)}")
        self.bridge = bridge
        self.train = train
        self.ground = ground
        self.n_vehicles = train.n_vehicles
        self.n_modes = bridge.n_modes
        self.n_vehicle_dof = N_FREE * self.n_vehicles
        self.n_dof = self.n_vehicle_dof + self.n_modes
        self.bridge_slice = slice(self.n_vehicle_dof, self.n_dof)
        matrices = [v.matrices for v in train.vehicles]
        # Constant parts. DOF order: vehicle 1 (15), …, vehicle Nv (15), bridge modes (n).
        M0 = np.zeros((self.n_dof, self.n_dof))
        C0 = np.zeros_like(M0)
        K0 = np.zeros_like(M0)
        for i, m in enumerate(matrices):
            block = self.vehicle_slice(i)
            M0[block, block], C0[block, block], K0[block, block] = m.Mvv, m.Cvv, m.Kvv
        b = self.bridge_slice
        M0[b, b] = np.eye(self.n_modes)
        C0[b, b] = np.diag(bridge.modal_damping)
        K0[b, b] = np.diag(bridge.omega**2)
        self._M0, self._C0, self._K0 = M0, C0, K0
        # Wheelset-space input loads on the vehicle rows: −Kvw, −Cvw per vehicle (Nv, 15, 12).
        self.Kvw = np.array([m.Kvw for m in matrices]).reshape(self.n_vehicles, N_FREE, N_CONTACT)
        self.Cvw = np.array([m.Cvw for m in matrices]).reshape(self.n_vehicles, N_FREE, N_CONTACT)
        # the vehicle rows of a wheelset-space input [r; ṙ]: −[Kvw, Cvw]
        self._vehicle_input_rows = -np.concatenate([self.Kvw, self.Cvw], axis=2)
        self.T = np.array([m.T for m in matrices]).reshape(
            self.n_vehicles, N_WHEELSET_COORDINATES, N_DECK_POINT_COORDINATES)
        # Wheel forces f = f0 − Fstate·[q; q̇] − Fwheelset·[w; ẇ; ẅ] per vehicle (16 rows each).
        shape16 = (self.n_vehicles, N_WHEEL_FORCES)
        self.wheel_q = np.array([m.Fq for m in matrices]).reshape(*shape16, N_FREE)
        self.wheel_qd = np.array([m.Fqd for m in matrices]).reshape(*shape16, N_FREE)
        self.wheel_w = np.array([np.hstack([m.Fw, m.Fwd, m.Fwdd]) for m in matrices]).reshape(*shape16, 3 * N_CONTACT)
        self.wheel_static = np.array([m.f0 for m in matrices]).reshape(shape16)
        self.fg_v = np.concatenate([m.fg_v for m in matrices]) if matrices else np.zeros(0)
        eq = bridge.foundation_support_index  # (N, 2)
        self.n_foundations = eq.shape[0]
        self._eq_modal_load = bridge.earthquake_modal_load[:, eq]  # (n, N, 2)
        # the blocks the deck points couple through (constant; the contact's G projects them)
        def stack(name: str, rows: int, columns: int) -> np.ndarray:
            return np.array([getattr(m, name) for m in matrices]).reshape(self.n_vehicles, rows, columns)

        self.vehicle_blocks = tuple(stack(name, N_FREE, N_FREE) for name in ("Mvv", "Cvv", "Kvv"))
        self.bridge_blocks = (M0[b, b].copy(), C0[b, b].copy(), K0[b, b].copy())
        # C_vb = Cvd·G, K_vb = Kvd·G (Nv, 15, 12); the bridge's Σ Gᵀ·(Mdd, Cdd, Kdd)·G (Nv, 12, 12)
        self.deck_cross = (stack("Cvd", N_FREE, N_CONTACT), stack("Kvd", N_FREE, N_CONTACT))
        self.deck_blocks = tuple(stack(name, N_CONTACT, N_CONTACT) for name in ("Mdd", "Cdd", "Kdd"))
        self._deck_loads = np.concatenate([stack(name, N_CONTACT, N_CONTACT) for name in ("Pr1_d", "Pr2_d", "Pr3_d")],
                                          axis=2)  # (Nv, 12, 36)
        self._deck_gravity = np.array([m.fg_d for m in matrices]).reshape(self.n_vehicles, N_CONTACT)
        self._deck_cross_rows = np.concatenate(self.deck_cross, axis=1)  # (Nv, 30, 12)
        self._deck_block_rows = np.concatenate(self.deck_blocks, axis=1)  # (Nv, 36, 12)

    def vehicle_slice(self, i: int) -> slice:
        """State indices of vehicle i's 15 free coordinates."""
        return slice(N_FREE * i, N_FREE * (i + 1))

    def dof_name(self, dof: int) -> str:
        """A readable name of state index ``dof``: a vehicle coordinate or a bridge mode."""
        if dof < 0:
            return "a load coefficient"
        if dof < self.n_vehicle_dof:
            vehicle, k = divmod(dof, N_FREE)
            return f"vehicle {vehicle + 1} ({self.train.vehicles[vehicle].name}) {FREE_COORDINATES[k]}"
        return f"bridge mode {dof - self.n_vehicle_dof + 1}"

    # -- kinematics ------------------------------------------------------------------------
    def contact(self, t: float) -> Contact:
        """Wheelset positions and deck projections at time t (s)."""
        nv = self.n_vehicles
        x = self.train.wheelset_x(t)  # (Nv, 4)
        L = self.bridge.length
        on = (x >= 0.0) & (x <= L)
        points = (nv, N_WHEELSETS, N_DECK_POINT_COORDINATES)
        G = np.zeros((*points, self.n_modes))
        S = np.zeros((*points, self.n_foundations, 2))
        if on.any():
            xs = x[on]
            modal, support = self.bridge.deck_values(xs)
            G[on] = modal
            S[on] = support[:, :, self.bridge.foundation_support_index]
        return Contact(x, on, G.reshape(nv, N_CONTACT, self.n_modes),
                       S.reshape(nv, N_CONTACT, self.n_foundations, 2))

    # -- matrices --------------------------------------------------------------------------
    def matrices(self, contact: Contact) -> CoupledMatrices:
        """Coupled matrices and bridge-row load matrices for a :class:`Contact` state (new arrays
        on every call; the dense M, C, K formed on first use).

        The deck-point blocks of each vehicle with a wheelset on the bridge (the generated
        functions' ``Kvd``, ``Cvd``, ``Mdd``, ``Cdd``, ``Kdd``, ``Pr1_d``…, ``fg_d``, constant) are
        projected with its ``G``: ``Kvb = Kvd·G``, ``Mbb = Σ Gᵀ·Mdd·G``, ``Pb = Gᵀ·[Pr1_d Pr2_d
        Pr3_d]``, ``fgb = Σ Gᵀ·fg_d``, the products of
        :func:`~tbsym.solve.model.coupling.vehicle_bridge_coupling` (tests/test_engine_projected.py) in
        batched BLAS calls; those the dense matrices need only when they are asked for."""
        n, nv = self.n_modes, self.n_vehicles
        on = np.flatnonzero(np.any(contact.G != 0.0, axis=(1, 2)))
        G = contact.G[on]  # (k, 12, n)
        Pb = np.zeros((nv, n, 3 * N_CONTACT))
        Pb[on] = np.swapaxes(G, 1, 2) @ self._deck_loads[on]
        fgb = G.reshape(-1, n).T @ self._deck_gravity[on].ravel()
        return CoupledMatrices(self, on, G, Pb, fgb)

    # -- loads -----------------------------------------------------------------------------
    def gravity_load(self, matrices: CoupledMatrices) -> np.ndarray:
        """Gravity load (n_dof,) in N and N·m on the vehicles, modal force on the bridge."""
        return np.concatenate([self.fg_v, matrices.fgb])

    def wheelset_ground_map(self, contact: Contact) -> tuple[np.ndarray, np.ndarray]:
        """Wheelset-space motion per unit motion of every ground point, ``W`` (Nv, 12, 2N + 2P)
        (m/m, rad/m; Eq. 11 ``w = T·d``), and the positions (P,) m of the virtual points past
        the bridge.

        Ground points: the N foundations (uy, uz each), then one virtual point per wheelset past
        the bridge: a ground-motion source gives the free field there (for a travelling wave,
        lagging by x/ve). Wheelsets on the bridge see the quasi-static deck field; wheelsets
        before it ride the left abutment's motion (lag 0). With rigid ground off the bridge
        those rows are zero."""
        nv, n_found = self.n_vehicles, self.n_foundations
        points = (nv, N_WHEELSETS, N_DECK_POINT_COORDINATES)
        S = contact.S.reshape(*points, n_found, 2)
        beyond_x = np.zeros(0)
        extra = np.zeros((*points, 0))
        if self.ground == "moving" and nv:
            S = S.copy()
            before = contact.x < 0.0
            S[before, YB, 0, 0] = 1.0  # Yb ← uy of the left abutment (lag 0)
            S[before, ZB, 0, 1] = 1.0  # Zb ← uz
            beyond = np.argwhere(contact.x > self.bridge.length)
            beyond_x = contact.x[beyond[:, 0], beyond[:, 1]]
            extra = np.zeros((*points, len(beyond), 2))
            for p, (i, l) in enumerate(beyond):
                extra[i, l, YB, p, 0] = 1.0
                extra[i, l, ZB, p, 1] = 1.0
            extra = extra.reshape(*points, -1)
        deck = np.concatenate([S.reshape(*points, 2 * n_found), extra], axis=-1)
        W = np.einsum("vab,vlbg->vlag", self.T, deck).reshape(nv, N_CONTACT, deck.shape[-1])
        return W, beyond_x

    def ground_to_wheelsets(self, contact: Contact, W: np.ndarray, ground: np.ndarray) -> np.ndarray:
        """``W·ground``, (Nv, 12, k): the wheelset-space motion of the ground points' motion
        ``ground`` (2N + 2P, k; m, m/s or m/s²) through the :meth:`wheelset_ground_map` ``W`` of
        ``contact``; a point past the bridge moves its own wheelset only, so its columns are
        applied as the 3 × 2 blocks they are."""
        nv, nf2 = self.n_vehicles, 2 * self.n_foundations
        out = real_times(W[:, :, :nf2].reshape(nv * N_CONTACT, nf2), ground[:nf2]).reshape(nv, N_CONTACT, -1)
        n_beyond = (W.shape[-1] - nf2) // 2
        if n_beyond:
            vehicle, wheelset = np.argwhere(contact.x > self.bridge.length).T  # the order of the points
            rows = N_WHEELSET_COORDINATES * wheelset[:, None] + np.arange(N_WHEELSET_COORDINATES)
            columns = nf2 + 2 * np.arange(n_beyond)[:, None] + np.arange(2)
            blocks = W[vehicle[:, None, None], rows[:, :, None], columns[:, None, :]]  # (P, 3, 2)
            motion = ground[nf2:].reshape(n_beyond, 2, -1)
            wheelsets = out.reshape(nv, N_WHEELSETS, N_WHEELSET_COORDINATES, -1)
            wheelsets[vehicle, wheelset] += np.einsum("pab,pbk->pak", blocks, motion)
        return out

    # -- wheel–rail forces ---------------------------------------------------------------
    def wheel_force_rows(self, contact: Contact, vehicle: int, weights: np.ndarray):
        """Rows of the random part of ``weights · f`` (f the 16 wheel forces of ``vehicle``, N;
        ``weights`` (k, 16)) at a contact state, over the coupled state and the wheelset input.

        Returns ``rows_u, rows_v, rows_a`` (k, n_dof) on the state (vehicle coordinates, bridge
        modes, through ``w = T·G·u`` under the wheelsets) and ``rows_w`` (k, 36) on the external
        wheelset input ``[w_ext; ẇ_ext; ẅ_ext]`` of that vehicle (ground and irregularities). The
        static part is ``weights · wheel_static[vehicle]``."""
        k = weights.shape[0]
        rows = [np.zeros((k, self.n_dof)) for _ in range(3)]
        own = self.vehicle_slice(vehicle)
        rows[0][:, own] = -weights @ self.wheel_q[vehicle]
        rows[1][:, own] = -weights @ self.wheel_qd[vehicle]
        rows_w = -weights @ self.wheel_w[vehicle]  # (k, 36)
        T = self.T[vehicle]
        G = contact.G[vehicle].reshape(N_WHEELSETS, N_DECK_POINT_COORDINATES, -1)
        TG = np.einsum("ab,lbn->lan", T, G).reshape(N_CONTACT, -1)
        for block in range(3):
            rows[block][:, self.bridge_slice] = rows_w[:, block * N_CONTACT:(block + 1) * N_CONTACT] @ TG
        return rows[0], rows[1], rows[2], rows_w

    def ground_load(self, matrices: CoupledMatrices, contact: Contact, W: np.ndarray, motion,
                    out: np.ndarray | None = None) -> np.ndarray:
        """Load (n_dof, k) of the ground points' motion ``motion`` = (disp, vel, acc), each
        (2N + 2P, k; m, m/s, m/s²), through their :meth:`wheelset_ground_map` ``W`` at ``contact``:
        the wheelset-space loads of :meth:`irregularity_load` plus the Eq. (17) support load.

        Formed as one product of the foundations' load rows (n_dof × 3·2N, small matrices of the
        step) with their stacked motion, where going through wheelset space would pass over
        (Nv × 36 × k) arrays; a point past the bridge loads its own vehicle only, through the
        3 × 2 block of its wheelset. ``out``: the (n_dof, k) block to write into (returned)."""
        nv, nvd, nf2, n = self.n_vehicles, self.n_vehicle_dof, 2 * self.n_foundations, self.n_modes
        rows = np.zeros((self.n_dof, 3, nf2))
        rows[self.bridge_slice, 2] = self._eq_modal_load.reshape(n, nf2)
        if nv:
            at_foundations = W[:, :, :nf2]
            rows[:nvd, 0] = -np.matmul(self.Kvw, at_foundations).reshape(nvd, nf2)
            rows[:nvd, 1] = -np.matmul(self.Cvw, at_foundations).reshape(nvd, nf2)
            on = on_bridge_range(contact)
            if on is not None:  # Pb's 36 columns per vehicle: [w; ẇ; ẅ]
                Pb = matrices.Pb[on].reshape(-1, 3 * n, N_CONTACT)  # rows (mode, block) per vehicle
                rows[self.bridge_slice] += np.matmul(Pb, at_foundations[on]).sum(axis=0).reshape(n, 3, nf2)
        stacked = np.concatenate([part[:nf2] for part in motion])
        F = real_times(rows.reshape(self.n_dof, 3 * nf2), stacked, out=out)
        n_beyond = (W.shape[-1] - nf2) // 2
        if n_beyond:
            self._add_beyond_loads(F, contact, W, motion, n_beyond)
        return F

    def _add_beyond_loads(self, F: np.ndarray, contact: Contact, W: np.ndarray, motion, n_beyond: int) -> None:
        """Add to ``F`` the loads of the ground points past the bridge, each on its own vehicle
        through the 3 × 2 block of its wheelset: one batched product over the vehicles with such
        points, each over its four wheelsets' slots (empty ones zero), in the precision of ``F``."""
        nf2 = 2 * self.n_foundations
        vehicle, wheelset = np.argwhere(contact.x > self.bridge.length).T  # the order of the points
        coordinates = N_WHEELSET_COORDINATES * wheelset[:, None] + np.arange(N_WHEELSET_COORDINATES)  # (P, 3)
        columns = nf2 + 2 * np.arange(n_beyond)[:, None] + np.arange(2)  # (P, 2)
        blocks = W[vehicle[:, None, None], coordinates[:, :, None], columns[:, None, :]]  # (P, 3, 2)
        at_points = vehicle[:, None, None], np.arange(N_FREE)[None, :, None], coordinates[:, None, :]
        stiffness = self.Kvw[at_points] @ blocks  # (P, 15, 2)
        damping = self.Cvw[at_points] @ blocks
        owners, owner = np.unique(vehicle, return_inverse=True)  # the vehicles with points past the bridge
        rows = np.zeros((owners.size, N_FREE, N_WHEELSETS, 4))  # on [d; v] of each wheelset's point
        rows[owner, :, wheelset, :] = -np.concatenate([stiffness, damping], axis=2)
        ground = np.zeros((owners.size, N_WHEELSETS, 4, F.shape[1]), dtype=F.dtype)
        ground[owner, wheelset, :2] = motion[0][columns]
        ground[owner, wheelset, 2:] = motion[1][columns]
        per_vehicle = real_times(rows.reshape(owners.size, N_FREE, 4 * N_WHEELSETS),
                                 ground.reshape(owners.size, 4 * N_WHEELSETS, -1))
        F[(N_FREE * owners[:, None] + np.arange(N_FREE)).ravel()] += per_vehicle.reshape(owners.size * N_FREE, -1)

    def irregularity_load(self, matrices: CoupledMatrices, r, rd, rdd, contact: Contact | None = None,
                          out: np.ndarray | None = None) -> np.ndarray:
        """Load (n_dof, k) of wheelset-space inputs r, ṙ, r̈ (Nv, 12, k; m, rad, rates), the track
        irregularities or the ground motion the modal deck does not carry: ``−Kvw·r − Cvw·ṙ`` on the
        vehicles, ``Σ G_iᵀ·[Pr1_d Pr2_d Pr3_d]·[r; ṙ; r̈]`` on the bridge. With ``contact``, the
        bridge rows are formed from the vehicles with a wheelset on the bridge only (the others'
        ``G_i`` vanish). ``out``: the (n_dof, k) block to write into (returned), whose precision
        the products take (:func:`real_times`)."""
        k = r.shape[-1]
        F = np.zeros((self.n_dof, k), dtype=np.result_type(r, rd, rdd)) if out is None else out
        if self.n_vehicles == 0:
            F[...] = 0.0
            return F
        real_times(self._vehicle_input_rows, np.concatenate([r, rd], axis=1),  # (Nv, 24, k)
                   out=F[: self.n_vehicle_dof].reshape(self.n_vehicles, N_FREE, k))
        vehicles = slice(None) if contact is None else on_bridge_range(contact)
        if vehicles is None:
            F[self.bridge_slice] = 0.0
            return F
        stacked = np.concatenate([r[vehicles], rd[vehicles], rdd[vehicles]], axis=1).reshape(-1, k)  # (Nv·36, k)
        Pb = matrices.Pb[vehicles].transpose(1, 0, 2).reshape(self.n_modes, -1)  # (n, Nv·36)
        real_times(Pb, stacked, out=F[self.bridge_slice])
        return F

    def support_load(self, acceleration: np.ndarray) -> np.ndarray:
        """(n_modes, k) the Eq. (17) modal load of the foundations' accelerations (2N, k; m/s²,
        rows foundation-major (uy, uz))."""
        return real_times(self._eq_modal_load.reshape(self.n_modes, -1), acceleration)


def on_bridge_range(contact: Contact) -> slice | None:
    """The vehicles (a slice of the train, front first) that have a wheelset on the bridge, or
    None: a train moving along the track has them side by side."""
    on = np.flatnonzero(contact.on_bridge.any(axis=1))
    return None if on.size == 0 else slice(int(on[0]), int(on[-1]) + 1)


class StepState:
    """The coupled system at one time t (s), as the input sets of a step see it: the contact
    state, the coupled matrices and, formed once on first use, the wheelset map of the ground
    points (:meth:`TrainBridgeSystem.wheelset_ground_map`)."""

    def __init__(self, system: TrainBridgeSystem, t: float):
        self.system = system
        self.t = float(t)
        self.contact = system.contact(self.t)
        self.matrices = system.matrices(self.contact)
        self._wheelset_map = None

    @property
    def wheelset_map(self):
        """``W`` (Nv, 12, 2N + 2P) and the positions (P,) m of the ground points past the bridge."""
        if self._wheelset_map is None:
            self._wheelset_map = self.system.wheelset_ground_map(self.contact)
        return self._wheelset_map

    @property
    def beyond_x(self) -> np.ndarray:
        """(P,) m: positions of the wheelsets past the bridge that ride the free field."""
        return self.wheelset_map[1]


def real_times(A: np.ndarray, B: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``A @ B`` for real A and real or complex B, as one real gemm (complex B viewed as floats);
    ``out`` an array (or view) of the result's shape to write into (returned). Formed in float32
    when ``out``, or without it B, is single precision (float32, complex64): the result is
    rounded there in any case, and the product then costs half; else in float64."""
    single = (B.dtype if out is None else out.dtype) in (np.float32, np.complex64)
    real = np.float32 if single else np.float64
    A = np.ascontiguousarray(A, dtype=real)
    if not np.iscomplexobj(B):
        product = A @ np.asarray(B, dtype=real)
    else:
        complex_type = np.complex64 if single else np.complex128
        B = np.ascontiguousarray(B, dtype=complex_type)
        if out is not None and out.dtype == complex_type and out.flags.c_contiguous:
            np.matmul(A, B.view(real), out=out.view(real))  # straight into the block
            return out
        product = (A @ B.view(real)).view(complex_type)
    if out is None:
        return product
    out[...] = product
    return out
