"""The dynamics of any assembled FE bridge: support partition, modes, quasi-static field, deck.

Sect. 2.2 of the paper, docs/model.md §3 and §8. Input: an
:class:`~tbsym.solve.model.assembled_bridge.AssembledBridge` (whoever built it). Support DOFs Xs
(Eq. 2) are the foundations' restraints, foundation by foundation in ascending x, each
foundation's in DOF order ux … rz; the DOFs fixed outside foundations are eliminated; everything
else is free (Xb), in ascending global DOF order. The earthquake drives uy and uz of the N
foundations (:attr:`FEBridge.foundation_support_index`); their other support DOFs stay fixed.

Track positions x (m) run along the deck line from its first node (x = 0) to its last (x = L).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from tbsym.solve.model import beam
from tbsym.solve.model.assembled_bridge import (
    DOF_NAMES,
    DOFS_PER_NODE,
    RX,
    RY,
    RZ,
    UX,
    UY,
    UZ,
    AssembledBridge,
    check_assembled,
)
from tbsym.solve.model.response import MEMBER_FORCES
from tbsym.validation import InputError

DECK_COMPONENTS = ("lateral", "torsion", "vertical")  # axis 1 of deck_*_values: Yb, θb, Zb
# Deck DOF groups whose kinetic energy decides a mode's label. For a straight deck along x the
# consistent mass couples no two groups, so the four shares add up to the deck's total.
MODE_DIRECTIONS = {
    "longitudinal": (UX,),
    "lateral": (UY, RZ),
    "vertical": (UZ, RY),
    "torsional": (RX,),
}
# Positions in a deck element's 12 DOFs (its left node's six, then its right node's) that give, per
# row, the lateral Yb (Hermite on uy, θz), torsion θb (linear on θx, two zero-weight pads) and
# vertical Zb (Hermite on uz, θy; rotational columns negated because w' = −θy, right-handed frame).
_DECK_DOF_OFFSETS = np.array(
    [
        [UY, RZ, DOFS_PER_NODE + UY, DOFS_PER_NODE + RZ],
        [RX, DOFS_PER_NODE + RX, RX, DOFS_PER_NODE + RX],
        [UZ, RY, DOFS_PER_NODE + UZ, DOFS_PER_NODE + RY],
    ]
)
_VERTICAL_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])
# lowest ω² relative to the highest extracted below which the free structure is a mechanism
_MECHANISM_RATIO = 1e-10


class FEBridge:
    """Support partition and modal reduction of an assembled bridge (module notes).

    Attributes (SI; "free" = Xb, "support" = Xs):

    - ``assembled`` the :class:`AssembledBridge`; ``node_xyz`` (m), ``n_nodes``, ``n_dof``;
      ``length`` L (m); ``deck_x`` deck node positions (m from the first);
      ``foundation_x`` (N,) ascending (m).
    - ``K`` (N/m …), ``M`` (kg …): full sparse CSR matrices over all DOFs;
      ``Kbb, Kbs, Mbb, Mbs`` their free/free and free/support blocks; ``free_dofs``,
      ``support_dofs`` global indices; ``support_labels`` ``(foundation k, dof name)`` per Xs entry.
    - ``foundation_support_index`` (N, 2) int: positions in Xs of foundation k's uy and uz.
    - ``omega`` (n_modes,) rad/s ascending; ``mode_shapes`` (n_free, n_modes), Φᵀ·Mbb·Φ = I
      (modal coordinates in √kg·m); ``mode_labels`` dominant deck motion.
    - ``modal_damping`` (n_modes,) 1/s = diag(Φᵀ·Cbb·Φ); ``damping_ratio`` (–).
    - ``static_influence`` (n_free, n_support) = −Kbb⁻¹·Kbs (m/m, rad/m …), full FE model.
    - ``earthquake_modal_load`` (n_modes, n_support) = −Φᵀ·(Mbb·static_influence + Mbs), the modal
      force per unit support acceleration (Eq. 17).
    """

    def __init__(self, assembled: AssembledBridge, n_modes: int):
        self.assembled = check_assembled(assembled)
        self.node_xyz = np.asarray(assembled.node_xyz, float)
        self.n_nodes = assembled.n_nodes
        self.n_dof = assembled.n_dof
        self.K, self.M = assembled.K.tocsr(), assembled.M.tocsr()
        self.length = assembled.length
        self.deck_nodes = np.asarray(assembled.deck_nodes, int)
        self.deck_x = self.node_xyz[self.deck_nodes, 0] - assembled.x_origin
        self.foundation_x = assembled.foundation_x
        dof_map = np.asarray(assembled.dof_map, int)
        # (n_deck_elements, 12): left node's six DOFs, then the right node's
        self._deck_element_dofs = np.hstack([dof_map[self.deck_nodes[:-1]], dof_map[self.deck_nodes[1:]]])
        self._partition()
        if not 1 <= n_modes <= self.n_free:
            raise InputError(f"{assembled.source}: n_modes = {n_modes}: expected 1 … {self.n_free}, "
                             "the number of free DOFs of this bridge")
        self._extract_modes(n_modes)
        self._support_response()

    # -- partition ----------------------------------------------------------------------------
    def _partition(self) -> None:
        assembled = self.assembled
        foundations = assembled.ordered_foundations
        support, labels, index = [], [], np.zeros((len(foundations), 2), int)
        for k, (node, dofs) in enumerate(foundations):
            for dof in sorted(dofs):
                if dof == UY:
                    index[k, 0] = len(support)
                if dof == UZ:
                    index[k, 1] = len(support)
                support.append(int(assembled.dof_map[node, dof]))
                labels.append((k, DOF_NAMES[dof]))
        self.support_dofs = np.asarray(support, int)
        self.support_labels = labels
        self.foundation_support_index = index
        is_free = np.ones(self.n_dof, bool)
        is_free[self.support_dofs] = False
        is_free[np.asarray(assembled.fixed_dofs, int)] = False
        self.free_dofs = np.flatnonzero(is_free)
        self.n_free = len(self.free_dofs)
        self.n_support = len(self.support_dofs)

        # Kbb, Mbb: rows and columns in free_dofs order; Kbs, Mbs: rows free_dofs, columns support_dofs.
        K_csc, M_csc = self.K.tocsc(), self.M.tocsc()
        self.Kbb = K_csc[self.free_dofs][:, self.free_dofs].tocsc()
        self.Kbs = K_csc[self.free_dofs][:, self.support_dofs].tocsc()
        self.Mbb = M_csc[self.free_dofs][:, self.free_dofs].tocsc()
        self.Mbs = M_csc[self.free_dofs][:, self.support_dofs].tocsc()
        try:
            self._Kbb_factor = spla.splu(self.Kbb)
        except RuntimeError:
            raise InputError(f"{assembled.source}: stiffness: the free-free stiffness Kbb is singular: expected "
                             "a structure held by its foundations and fixities (no mechanism)") from None

    # -- modes --------------------------------------------------------------------------------
    def _extract_modes(self, n_modes: int) -> None:
        self.n_modes = n_modes
        if n_modes < self.n_free - 1:
            # Shift-invert about 0 with the sparse LU of Kbb: the lowest modes converge first.
            factor = self._Kbb_factor
            inverse = spla.LinearOperator(self.Kbb.shape, matvec=factor.solve, dtype=float)
            # a fixed start vector: ARPACK's random one would make two builds differ in rounding
            start = np.random.default_rng(0).standard_normal(self.Kbb.shape[0])
            eigenvalues, vectors = spla.eigsh(
                self.Kbb, k=n_modes, M=self.Mbb, sigma=0.0, which="LM", OPinv=inverse, tol=1e-12, v0=start
            )
        else:  # eigsh needs k < n - 1: a full dense solve for (nearly) all modes of a tiny mesh
            eigenvalues, vectors = scipy.linalg.eigh(self.Kbb.toarray(), self.Mbb.toarray())
            eigenvalues, vectors = eigenvalues[:n_modes], vectors[:, :n_modes]
        order = np.argsort(eigenvalues)
        eigenvalues, vectors = eigenvalues[order], vectors[:, order]
        if eigenvalues[0] <= _MECHANISM_RATIO * abs(eigenvalues[-1]):
            raise InputError(f"{self.assembled.source}: stiffness: a free mode with ω² = {eigenvalues[0]:.3g} "
                             "(rad/s)²: expected a positive definite free-free stiffness (no mechanism)")
        # Re-normalise to Φᵀ·Mbb·Φ = I and fix the sign: the largest component is positive.
        modal_mass = np.einsum("im,im->m", vectors, self.Mbb @ vectors)
        vectors = vectors / np.sqrt(modal_mass)
        largest = np.argmax(np.abs(vectors), axis=0)
        vectors = vectors * np.sign(vectors[largest, np.arange(n_modes)])
        self.omega = np.sqrt(np.clip(eigenvalues, 0.0, None))  # rad/s
        self.mode_shapes = vectors

        # damping on the mass-normalised modes (1/s)
        if self.assembled.damping is not None:
            C_bb = self.assembled.damping.tocsc()[self.free_dofs][:, self.free_dofs]
        else:
            alpha, beta = self.assembled.rayleigh
            C_bb = alpha * self.Mbb + beta * self.Kbb
        self.modal_damping = np.einsum("im,im->m", vectors, C_bb @ vectors)
        self.damping_ratio = self.modal_damping / (2.0 * self.omega)
        self.mode_labels = self._label_modes()

    def _label_modes(self) -> list[str]:
        shapes = self.full_vector(self.mode_shapes)  # (n_dof, n_modes)
        dof_map = np.asarray(self.assembled.dof_map)
        label_mass = self.assembled.label_mass if self.assembled.label_mass is not None else self.M
        label_mass = label_mass.tocsr()
        energies = []
        for dofs in MODE_DIRECTIONS.values():
            index = dof_map[self.deck_nodes][:, list(dofs)].ravel()
            part = shapes[index]
            energies.append(np.einsum("im,im->m", part, label_mass[index][:, index] @ part))
        names = list(MODE_DIRECTIONS)
        return [names[i] for i in np.argmax(np.vstack(energies), axis=0)]

    # -- support motion -----------------------------------------------------------------------
    def _support_response(self) -> None:
        # Quasi-static field of the free DOFs per unit support displacement, from the full FE
        # model (docs/model.md §8: a projection on the modes would miss much of it).
        self.static_influence = -self._Kbb_factor.solve(self.Kbs.toarray())
        # Eq. (17): modal load per unit support acceleration. The damping term −Φᵀ(Cbb·R + Cbs)·ẋs
        # is neglected as in the paper; with Rayleigh damping and R = −Kbb⁻¹Kbs its β-part vanishes
        # identically (Kbb·R + Kbs = 0) and only α·Φᵀ(Mbb·R + Mbs)·ẋs is dropped.
        inertia = self.Mbb @ self.static_influence + self.Mbs.toarray()
        self.earthquake_modal_load = -self.mode_shapes.T @ inertia
        # Full-DOF fields used by the deck interpolation: modes (zero on the supports) and the
        # quasi-static field [static_influence; I] including the prescribed support DOFs.
        self._modes_full = self.full_vector(self.mode_shapes)
        self._support_full = np.zeros((self.n_dof, self.n_support))
        self._support_full[self.free_dofs] = self.static_influence
        self._support_full[self.support_dofs, np.arange(self.n_support)] = 1.0
        self._deck_fields = np.concatenate([self._modes_full, self._support_full], axis=1)  # read together

    def full_vector(self, free_values: np.ndarray, support_values: np.ndarray | None = None) -> np.ndarray:
        """Scatter free-DOF values (n_free, …) and optional support values (n_support, …) into the
        global DOF numbering (n_dof, …); support and fixed DOFs default to 0. Units as given."""
        free_values = np.asarray(free_values)
        out = np.zeros((self.n_dof,) + free_values.shape[1:], dtype=free_values.dtype)
        out[self.free_dofs] = free_values
        if support_values is not None:
            out[self.support_dofs] = support_values
        return out

    # -- pier base forces ---------------------------------------------------------------------
    @property
    def pier_foundations(self) -> list[int]:
        """Foundation indices (ascending x) whose node is off the deck line: the piers, in order."""
        deck = set(int(n) for n in self.deck_nodes)
        return [k for k, (node, _) in enumerate(self.assembled.ordered_foundations) if node not in deck]

    @property
    def n_piers(self) -> int:
        return len(self.pier_foundations)

    def _pier_base_rows(self, pier: int) -> np.ndarray:
        """(6, n_dof) rows of K at pier ``pier``'s base node, about global x, y, z: K·u there is the
        force and moment (N, N·m) the foundation exerts on the structure at a displacement u (m,
        rad), the elastic part of the element forces (the base node's own inertia left out)."""
        node, _ = self.assembled.ordered_foundations[self.pier_foundations[pier]]
        dofs = np.asarray(self.assembled.dof_map, int)[node]
        rows = np.zeros((DOFS_PER_NODE, self.n_dof))
        present = dofs >= 0
        rows[present] = self.K[dofs[present]].toarray()
        return rows

    @property
    def n_bearings(self) -> int:
        """Bearings whose forces are outputs (none for an imported bridge)."""
        return 0

    def _bearing_rows(self, bearing: int) -> np.ndarray:
        raise IndexError(f"bearing {bearing + 1}: this bridge has no bearings")

    def member_force_row(self, member: str, index: int, kind: str) -> np.ndarray:
        """(n_dof,) row giving the member force ``kind`` (a key of response.PIER_FORCES or
        BEARING_FORCES; N or N·m) of pier or bearing ``index`` (0-based) from a full displacement."""
        rows = self._pier_base_rows(index) if member == "pier" else self._bearing_rows(index)
        return rows[MEMBER_FORCES[member][kind]]

    def member_modal_row(self, member: str, index: int, kind: str) -> np.ndarray:
        """(n_modes,) the member force (N or N·m) per unit modal coordinate."""
        return self.member_force_row(member, index, kind) @ self._modes_full

    def member_support_row(self, member: str, index: int, kind: str) -> np.ndarray:
        """(2N,) the same per unit displacement of the foundations' uy and uz (foundation by
        foundation, uy then uz), through the quasi-static field."""
        return (self.member_force_row(member, index, kind) @ self._support_full)[self.foundation_support_index.ravel()]

    def pier_base_modal_rows(self, pier: int) -> np.ndarray:
        """(6, n_modes): pier base force (N) and moment (N·m) about global x, y, z per unit modal
        coordinate (the foundation on the pier, elastic part of the element forces)."""
        return self._pier_base_rows(pier) @ self._modes_full

    def pier_base_support_rows(self, pier: int) -> np.ndarray:
        """(6, 2N): the same per unit displacement of the foundations' uy and uz (columns
        foundation by foundation, uy then uz), through the quasi-static field."""
        rows = self._pier_base_rows(pier) @ self._support_full
        return rows[:, self.foundation_support_index.ravel()]

    # -- shapes at the nodes (tbsym modes --out) ----------------------------------------------
    def node_mode_shapes(self) -> np.ndarray:
        """Mode shapes at every node: (n_modes, n_nodes, 6) [ux, uy, uz, θx, θy, θz] per unit modal
        coordinate (m/(√kg·m), rad/(√kg·m)); NaN for a DOF a node lacks, 0 on supports."""
        dof_map = np.asarray(self.assembled.dof_map, int)
        values = self._modes_full[np.maximum(dof_map, 0)]  # (n_nodes, 6, n_modes)
        values[dof_map < 0] = np.nan
        return np.moveaxis(values, -1, 0)

    def node_connections(self) -> np.ndarray:
        """Node index pairs (n, 2), i < j, whose translations K couples: the members to draw."""
        dof_map = np.asarray(self.assembled.dof_map, int)
        node_of = np.full(self.n_dof, -1)
        translations = dof_map[:, :3]
        node_of[translations[translations >= 0]] = np.nonzero(translations >= 0)[0]
        coupling = self.K.tocoo()
        a, b = node_of[coupling.row], node_of[coupling.col]
        keep = (a >= 0) & (b >= 0) & (a < b) & (coupling.data != 0.0)
        return np.unique(np.column_stack([a[keep], b[keep]]), axis=0)

    # -- deck interpolation -------------------------------------------------------------------
    def _deck_element(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deck element index, its length h (m) and the local ξ ∈ [0, 1] at track positions x (m)."""
        element = np.clip(np.searchsorted(self.deck_x, x, side="right") - 1, 0, len(self.deck_x) - 2)
        h = self.deck_x[element + 1] - self.deck_x[element]
        return element, h, (x - self.deck_x[element]) / h

    def _deck_weights(self, x) -> tuple[np.ndarray, np.ndarray, int]:
        """Global DOF indices (nx, 3, 4) and weights (nx, 3, 4) that give (Yb, θb, Zb) at x (m,
        array-like, flattened), per :data:`_DECK_DOF_OFFSETS`; InputError outside [0, L]."""
        x = np.atleast_1d(np.asarray(x, float))
        if x.ndim != 1:
            x = x.ravel()
        slack = 1e-9 * self.length
        bad = ~np.isfinite(x) | (x < -slack) | (x > self.length + slack)
        if bad.any():
            raise InputError(
                f"deck position x = {float(x[bad][0])!r} m: expected a finite number with 0 ≤ x ≤ {self.length:g} m"
            )
        x = np.clip(x, 0.0, self.length)
        element, h, xi = self._deck_element(x)
        nx = len(x)
        dofs = self._deck_element_dofs[element][:, _DECK_DOF_OFFSETS]
        weights = np.zeros((nx, 3, 4))
        n = beam.hermite(xi, h)  # (nx, 4)
        weights[:, 0] = n
        weights[:, 1, 0] = 1.0 - xi
        weights[:, 1, 1] = xi
        weights[:, 2] = n * _VERTICAL_SIGNS
        return dofs, weights, nx

    def _deck_force_weights(self, x, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """DOF indices and weights (nx, 3, 4) giving the deck's lateral and vertical bending moment
        (N·m, ``kind`` "moment") or shear (N, "shear") at x (m); the torsion row is zero.

        Moment −EI·v'' (lateral) and −EI·w'' (vertical), positive where a load along +y / +z (down)
        at midspan bends a simply supported span (sagging); shear = dM/dx. InputError when the
        bridge carries no deck bending rigidity (an imported bridge without ``deck_rigidity``)."""
        rigidity = self.assembled.deck_rigidity
        if rigidity is None:
            raise InputError(f"{self.assembled.source}: deck_rigidity: not given: deck bending moments and shears "
                             "need the deck's EI per element (the parametric bridge, or deck_rigidity in bridge.json)")
        dofs, _, _ = self._deck_weights(x)
        x = np.clip(np.atleast_1d(np.asarray(x, float)).ravel(), 0.0, self.length)
        element, h, xi = self._deck_element(x)
        shape = (beam.hermite_curvature if kind == "moment" else beam.hermite_third)(xi, h)
        ei = np.asarray(rigidity, float)[element]  # (nx, 2): lateral, vertical
        weights = np.zeros((len(x), 3, 4))
        weights[:, 0] = -ei[:, :1] * shape
        weights[:, 2] = -ei[:, 1:] * shape * _VERTICAL_SIGNS
        return dofs, weights

    def deck_force_modal_values(self, x, kind: str) -> np.ndarray:
        """Deck bending moment (N·m) or shear (N) (lateral, 0, vertical) at x per unit modal
        coordinate: (nx, 3, n_modes); ``kind`` "moment" or "shear"."""
        dofs, weights = self._deck_force_weights(x, kind)
        return np.matmul(weights[:, :, None, :], self._modes_full[dofs])[:, :, 0, :]

    def deck_force_support_values(self, x, kind: str) -> np.ndarray:
        """The same per unit support displacement: (nx, 3, n_support)."""
        dofs, weights = self._deck_force_weights(x, kind)
        return np.matmul(weights[:, :, None, :], self._support_full[dofs])[:, :, 0, :]

    def _interpolate(self, full_field: np.ndarray, x) -> np.ndarray:
        dofs, weights, _ = self._deck_weights(x)
        return np.matmul(weights[:, :, None, :], full_field[dofs])[:, :, 0, :]

    def deck_modal_values(self, x) -> np.ndarray:
        """Deck (Yb m, θb rad, Zb m positive down) at positions x (m, 0 ≤ x ≤ L) per unit modal
        coordinate: (nx, 3, n_modes). These are R' = Φᵀ·R of the Appendix, transposed."""
        return self._interpolate(self._modes_full, x)

    def deck_support_values(self, x) -> np.ndarray:
        """Quasi-static deck (Yb m, θb rad, Zb m) at x (m) per unit support displacement (m or
        rad): (nx, 3, n_support), interpolating [static_influence; I] so the prescribed support
        DOFs at the deck ends enter the end elements (docs/model.md §3)."""
        return self._interpolate(self._support_full, x)

    def deck_values(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`deck_modal_values`, :meth:`deck_support_values`) at x (m) from one
        interpolation: what the contact needs at every step."""
        dofs, weights, _ = self._deck_weights(x)
        n_modes = self._modes_full.shape[1]
        values = np.matmul(weights[:, :, None, :], self._deck_fields[dofs])[:, :, 0, :]
        return values[:, :, :n_modes], values[:, :, n_modes:]

    def deck_dof_interpolation(self, x) -> sp.csr_matrix:
        """Sparse (3·nx, n_dof) matrix W with ``(W @ u).reshape(nx, 3)`` = (Yb, θb, Zb) at x (m)
        for a full global DOF vector u (m, rad); row 3i + c is component c at x[i]."""
        dofs, weights, nx = self._deck_weights(x)
        rows = np.broadcast_to(np.arange(3 * nx).reshape(nx, 3, 1), dofs.shape)
        matrix = sp.coo_matrix((weights.ravel(), (rows.ravel(), dofs.ravel())), shape=(3 * nx, self.n_dof))
        return matrix.tocsr()
