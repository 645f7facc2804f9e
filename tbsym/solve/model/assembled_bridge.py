"""An assembled finite-element bridge: what every bridge producer hands to the dynamics.

A producer (the parametric builder of :mod:`tbsym.solve.model.bridge`, the exchange-folder reader
and the OpenSeesPy importer of :mod:`tbsym.solve.model.bridge_import`) delivers an
:class:`AssembledBridge`; :class:`tbsym.solve.model.fe_bridge.FEBridge` partitions its supports,
extracts its modes, computes the quasi-static field and interpolates the deck.

The contents, SI units, the project's frame (x forward, y lateral, z down):

- ``node_xyz`` (n_nodes, 3) node coordinates (m); ``node_tags`` (n_nodes,) the producer's node
  numbers, used in messages and files only;
- ``dof_map`` (n_nodes, 6) int: the global DOF index of each node's ``[ux, uy, uz, θx, θy, θz]``
  (m, rad), −1 where the node has no such DOF; every index 0 … n_dof − 1 appears once;
- ``M`` (kg, kg·m, kg·m²), ``K`` (N/m, N, N·m): symmetric sparse n_dof × n_dof over every DOF,
  supports included (no fixities applied);
- damping: either ``damping`` C (N·s/m …, same shape) or ``rayleigh`` = (α 1/s, β s) with
  C = α·M + β·K;
- ``deck_nodes``: the node indices (rows of ``node_xyz``) along the track in ascending x; the
  deck between two consecutive ones is a straight frame element (Hermite in bending, linear in
  torsion), every deck node has all six DOFs; two nodes at one x are a joint between two spans
  (a wheel there is on the right span's end);
- ``foundations``: (node index, restrained DOFs) pairs; the ground drives uy and uz of each, so
  both must be restrained; the other restrained DOFs of a foundation are held fixed;
- ``fixed_dofs``: global DOFs held at zero that no foundation owns (eliminated);
- ``label_mass``: optional mass (as ``M``) of the deck alone, for naming modes by the deck's
  motion (default: ``M`` restricted to the deck nodes' DOFs);
- ``deck_rigidity``: optional (n_deck_nodes − 1, 2) bending rigidity E·I (N·m²) of each deck
  element, lateral then vertical, for deck bending moment and shear outputs.

:func:`check_assembled` turns every inconsistency into one InputError line naming ``source``
(the file or script) and the item.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from tbsym.validation import InputError

DOFS_PER_NODE = 6
UX, UY, UZ, RX, RY, RZ = range(DOFS_PER_NODE)
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
# relative asymmetry of M, K or C above which a matrix is refused (round-off of T^T·k·T is ~1e-16)
SYMMETRY_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class AssembledBridge:
    """An assembled FE bridge (module notes: fields, units, conventions)."""

    node_xyz: np.ndarray
    dof_map: np.ndarray
    M: sp.csr_matrix
    K: sp.csr_matrix
    deck_nodes: np.ndarray
    foundations: tuple  # ((node index, (restrained DOF 0…5, …)), …)
    rayleigh: tuple[float, float] | None = None  # (α 1/s, β s)
    damping: sp.csr_matrix | None = None
    fixed_dofs: tuple = ()  # global DOF indices
    node_tags: np.ndarray | None = None
    label_mass: sp.csr_matrix | None = None
    deck_rigidity: np.ndarray | None = None  # (n_deck_nodes − 1, 2) EI lateral, vertical (N·m²)
    source: str = "<bridge>"

    @property
    def n_nodes(self) -> int:
        return len(self.node_xyz)

    @property
    def n_dof(self) -> int:
        return self.K.shape[0]

    @property
    def tags(self) -> np.ndarray:
        """The producer's node tags (default 0 … n_nodes − 1)."""
        return np.arange(self.n_nodes) if self.node_tags is None else np.asarray(self.node_tags)

    @property
    def x_origin(self) -> float:
        """Global x of the first deck node (m); track positions are measured from it."""
        return float(self.node_xyz[self.deck_nodes[0], 0])

    @property
    def length(self) -> float:
        """Deck length along x, first to last deck node (m)."""
        return float(self.node_xyz[self.deck_nodes[-1], 0]) - self.x_origin

    @property
    def ordered_foundations(self) -> tuple:
        """``foundations`` in ascending x (stable: ties keep the producer's order)."""
        x = [self.node_xyz[node, 0] for node, _ in self.foundations]
        return tuple(self.foundations[i] for i in np.argsort(x, kind="stable"))

    @property
    def foundation_x(self) -> np.ndarray:
        """Foundation positions along the track, ascending (m from the first deck node)."""
        return np.array([self.node_xyz[node, 0] for node, _ in self.ordered_foundations]) - self.x_origin

    def support_dofs(self) -> np.ndarray:
        """Global DOFs of the foundations' restraints, foundation by foundation (ascending x)."""
        return np.array([self.dof_map[node, dof] for node, dofs in self.ordered_foundations for dof in dofs], int)

    @property
    def n_free(self) -> int:
        """DOFs neither restrained by a foundation nor fixed."""
        return self.n_dof - len(self.support_dofs()) - len(np.asarray(self.fixed_dofs))


def _fail(source: str, message: str):
    raise InputError(f"{source}: {message}")


def _check_matrix(source: str, name: str, matrix, n_dof: int) -> None:
    if matrix.shape != (n_dof, n_dof):
        _fail(source, f"{name} is {matrix.shape[0]} × {matrix.shape[1]}: expected {n_dof} × {n_dof}, "
                      "one row and column per DOF of the DOF map")
    data = matrix.data if sp.issparse(matrix) else np.asarray(matrix)
    if not np.all(np.isfinite(data)):
        _fail(source, f"{name} has a non-finite entry: expected finite numbers")
    scale = abs(matrix).max() if matrix.nnz else 0.0
    asymmetry = abs(matrix - matrix.T).max() if matrix.nnz else 0.0
    if asymmetry > SYMMETRY_TOLERANCE * scale:
        _fail(source, f"{name} is not symmetric (max |A − Aᵀ| = {asymmetry:.3g}, max |A| = {scale:.3g}): "
                      f"expected symmetric to {SYMMETRY_TOLERANCE:g}")


def check_assembled(bridge: AssembledBridge) -> AssembledBridge:
    """``bridge`` if consistent, else one InputError naming ``bridge.source`` and the item."""
    source, tags = bridge.source, bridge.tags
    xyz, dof_map = np.asarray(bridge.node_xyz, float), np.asarray(bridge.dof_map)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) == 0 or not np.all(np.isfinite(xyz)):
        _fail(source, f"nodes: coordinates of shape {xyz.shape}: expected finite (x, y, z) in m per node")
    if dof_map.shape != (len(xyz), DOFS_PER_NODE):
        _fail(source, f"dofs: DOF map of shape {dof_map.shape}: expected {len(xyz)} × 6 (ux … rz per node)")
    used = np.sort(dof_map[dof_map >= 0])
    n_dof = bridge.K.shape[0]
    if len(used) != n_dof or not np.array_equal(used, np.arange(n_dof)):
        _fail(source, f"dofs: the DOF map numbers {len(used)} DOFs (largest {used.max() if len(used) else -1}): "
                      f"expected each of 0 … {n_dof - 1} exactly once, one per row of K")
    for name, matrix in (("K", bridge.K), ("M", bridge.M), ("C", bridge.damping)):
        if matrix is not None:
            _check_matrix(source, name, matrix, n_dof)
    deck = np.asarray(bridge.deck_nodes)
    if len(deck) < 2:
        _fail(source, f"deck_line = {list(tags[deck]) if len(deck) else []}: expected at least two deck nodes")
    x = xyz[deck, 0]
    step = np.diff(x)
    # two nodes at one x are a joint (the end of one span, the start of the next), never three,
    # and never at the deck's ends
    same = step == 0.0
    backwards = np.flatnonzero((step < 0.0) | (same & (np.r_[False, same[:-1]] | np.r_[same[1:], False])))
    if same[0] or same[-1]:
        backwards = np.r_[np.flatnonzero(same)[:1], backwards]
    if len(backwards):
        i = backwards[0]
        _fail(source, f"deck_line: node {tags[deck[i + 1]]} at x = {x[i + 1]:g} m follows node {tags[deck[i]]} "
                      f"at x = {x[i]:g} m: expected the deck nodes in ascending x (two at one x only at a joint of "
                      "two spans, not at a deck end)")
    missing = [tags[n] for n in deck if np.any(dof_map[n] < 0)]
    if missing:
        _fail(source, f"deck_line: node {missing[0]} lacks some of ux … rz: expected six DOFs at every deck node")
    if not bridge.foundations:
        _fail(source, "foundations = []: expected at least one foundation node that the ground drives")
    for node, dofs in bridge.foundations:
        if UY not in dofs or UZ not in dofs:
            _fail(source, f"foundations: node {tags[node]} restrains {[DOF_NAMES[d] for d in dofs]}: expected "
                          "uy and uz restrained (fixed) at every foundation, the ground drives them")
        if np.any(dof_map[node, list(dofs)] < 0):
            _fail(source, f"foundations: node {tags[node]} has no DOF for one of {[DOF_NAMES[d] for d in dofs]}")
    support = bridge.support_dofs()
    fixed = np.asarray(bridge.fixed_dofs, int)
    if len(np.unique(np.concatenate([support, fixed]))) != len(support) + len(fixed):
        _fail(source, "foundations: a DOF is restrained twice (two foundations at one node, or a foundation DOF "
                      "also listed as fixed): expected each restrained DOF once")
    if bridge.deck_rigidity is not None:
        rigidity = np.asarray(bridge.deck_rigidity, float)
        if rigidity.shape != (len(deck) - 1, 2) or not np.all(np.isfinite(rigidity)) or np.any(rigidity <= 0):
            _fail(source, f"deck_rigidity: shape {rigidity.shape}: expected {len(deck) - 1} × 2 positive E·I (N·m²), "
                          "lateral and vertical, one row per deck element")
    if bridge.rayleigh is None and bridge.damping is None:
        _fail(source, "damping: none given: expected a damping matrix C or Rayleigh α (1/s) and β (s)")
    return bridge
