"""Mesh and assembly of the parametric bridge (:class:`~tbsym.solve.model.bridge.BridgeSpec`).

The deck runs along global x at z = 0 from x = 0 to x = L in ``deck_elements`` equal frame
elements, each with its span's section. Over every interior joint a pier hangs down (+z, the
frame's z points down) to a fixed base at z = its height, in ``pier_elements`` elements. A
*continuous* joint joins the pier top rigidly to the deck node. A *simply supported* joint ends the
left span at one deck node and starts the right span at a second node at the same x; both sit on
the pier top (a third node there) through bearings: zero-length springs in uy, uz and θx on both
span ends and in ux on the right span's end only (each span is held longitudinally at its left
end and slides at its right end), with the stiffnesses ``bearing_stiffness`` (longitudinal,
lateral, vertical N/m, torsion N·m/rad); the span ends rotate freely in θy and θz.

Node numbering: deck nodes first (node i at x = i·h, h = L / deck_elements), then per joint in
ascending x: for a simply supported joint the right span's first node and the pier top, then the
pier's nodes from just below the top down to the base. Node n owns DOFs ``6n … 6n+5``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from tbsym.solve.model import beam
from tbsym.solve.model.assembled_bridge import DOFS_PER_NODE, RX, UX, UY, UZ, AssembledBridge

CONTINUOUS, SIMPLY_SUPPORTED = "continuous", "simply_supported"
JOINTS = (CONTINUOUS, SIMPLY_SUPPORTED)
# the DOFs a bearing couples, in the order of bearing_stiffness
BEARING_DOFS = (UX, UY, UZ, RX)
BEARING_KEYS = ("longitudinal", "lateral", "vertical", "torsion")


def node_count(spec) -> int:
    """Nodes of the mesh of ``spec``."""
    joints = spec.joint_types
    return spec.deck_elements + 1 + spec.n_piers * spec.pier_elements + 2 * joints.count(SIMPLY_SUPPORTED)


def _deck_matrices(length: float, deck):
    # Deck: local axes = global (x along the deck, y lateral, z down), so local Iz bends towards
    # y (I_lateral) and local Iy towards z (I_vertical).
    G = beam.shear_modulus(deck.youngs_modulus, deck.poisson_ratio)
    k = beam.local_stiffness(length, deck.youngs_modulus, G, deck.area, deck.torsion_constant,
                             deck.I_vertical, deck.I_lateral)
    m = beam.local_mass(length, deck.density, deck.area, deck.torsion_constant)
    axes = np.eye(3)
    return beam.to_global(k, axes), beam.to_global(m, axes)


def _pier_matrices(length: float, pier):
    # Pier: local x down the pier (+z), local y = global y, so local Iz bends towards y
    # (I_lateral, lateral sway) and local Iy towards local z = −global x (I_longitudinal).
    axes = beam.local_axes(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]))
    G = beam.shear_modulus(pier.youngs_modulus, pier.poisson_ratio)
    k = beam.local_stiffness(length, pier.youngs_modulus, G, pier.area, pier.torsion_constant,
                             pier.I_longitudinal, pier.I_lateral)
    m = beam.local_mass(length, pier.density, pier.area, pier.torsion_constant)
    return beam.to_global(k, axes), beam.to_global(m, axes)


def bearing_matrix(stiffness, dofs) -> np.ndarray:
    """12×12 stiffness of a zero-length spring between two nodes in global ``dofs`` (0…5) with
    ``stiffness`` (N/m or N·m/rad, one per DOF)."""
    k = np.zeros((12, 12))
    for dof, value in zip(dofs, stiffness):
        k[dof, dof] = k[DOFS_PER_NODE + dof, DOFS_PER_NODE + dof] = value
        k[dof, DOFS_PER_NODE + dof] = k[DOFS_PER_NODE + dof, dof] = -value
    return k


def assemble_groups(groups, n_dof: int) -> sp.csr_matrix:
    """Sum of element matrices (12×12, one per group) over their node pairs (n, 2), global order."""
    rows, cols, vals = [], [], []
    for element_nodes, matrix in groups:
        if len(element_nodes) == 0:
            continue
        # element DOFs (n_elements, 12): node 1's six then node 2's six, global numbering
        dofs = (DOFS_PER_NODE * element_nodes[:, :, None] + np.arange(DOFS_PER_NODE)).reshape(-1, 12)
        rows.append(np.repeat(dofs, 12, axis=1).ravel())
        cols.append(np.tile(dofs, (1, 12)).ravel())
        vals.append(np.broadcast_to(matrix.ravel(), (len(dofs), 144)).ravel())
    coo = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_dof, n_dof))
    return coo.tocsr()


def build_mesh(spec) -> dict:
    """Nodes and elements of ``spec`` (module notes): ``node_xyz`` (n, 3) m, ``deck_nodes`` along
    the track, ``deck_element_nodes`` (n_e, 2) with ``deck_element_span``, ``pier_element_nodes`` with
    ``pier_element_pier``, ``bearing_nodes`` (n_b, 2) with ``bearing_longitudinal`` (bool),
    ``pier_x``, ``pier_top_nodes``, ``pier_base_nodes``, ``element_length`` (m)."""
    h = spec.length / spec.deck_elements
    n_deck = spec.deck_elements + 1
    deck_x = np.linspace(0.0, spec.length, n_deck)
    pier_x = np.asarray(np.cumsum(spec.spans)[:-1], float)
    joint_nodes = np.rint(pier_x / h).astype(int)
    coordinates = [np.column_stack([deck_x, np.zeros(n_deck), np.zeros(n_deck)])]
    next_node = n_deck
    right_start = {}  # deck node of a simply supported joint -> the right span's first node
    pier_elements, pier_of, bearings, longitudinal = [], [], [], []
    tops, bases = np.zeros(spec.n_piers, int), np.zeros(spec.n_piers, int)
    for p, (x, joint) in enumerate(zip(pier_x, joint_nodes)):
        if spec.joint_types[p] == SIMPLY_SUPPORTED:
            start, top = next_node, next_node + 1
            coordinates.append(np.array([[x, 0.0, 0.0], [x, 0.0, 0.0]]))
            next_node += 2
            right_start[int(joint)] = start
            bearings += [(int(joint), top), (start, top)]
            longitudinal += [False, True]  # the left span slides, the right span is held
        else:
            top = int(joint)
        depths = np.linspace(0.0, spec.pier_heights_m[p], spec.pier_elements + 1)[1:]
        nodes = np.arange(next_node, next_node + spec.pier_elements)
        coordinates.append(np.column_stack([np.full_like(depths, x), np.zeros_like(depths), depths]))
        chain = np.concatenate([[top], nodes])
        pier_elements.append(np.column_stack([chain[:-1], chain[1:]]))
        pier_of += [p] * spec.pier_elements
        tops[p], bases[p] = top, nodes[-1]
        next_node += spec.pier_elements
    left = np.array([right_start.get(e, e) for e in range(spec.deck_elements)])
    deck_nodes = []
    for i in range(n_deck):
        deck_nodes.append(i)
        if i in right_start:
            deck_nodes.append(right_start[i])
    return {
        "node_xyz": np.vstack(coordinates),
        "element_length": h,
        "deck_nodes": np.asarray(deck_nodes, int),
        "deck_element_nodes": np.column_stack([left, np.arange(1, n_deck)]),
        "deck_element_span": np.searchsorted(joint_nodes, np.arange(spec.deck_elements), side="right"),
        "pier_element_nodes": np.vstack(pier_elements) if pier_elements else np.zeros((0, 2), int),
        "pier_element_pier": np.asarray(pier_of, int),
        "bearing_nodes": np.asarray(bearings, int).reshape(-1, 2),
        "bearing_longitudinal": np.asarray(longitudinal, bool),
        "pier_x": pier_x, "pier_top_nodes": tops, "pier_base_nodes": bases,
    }


def assemble_spec(spec, mesh: dict) -> tuple[AssembledBridge, sp.csr_matrix]:
    """The :class:`AssembledBridge` of ``spec`` on ``mesh`` and the deck-only mass (for labels)."""
    n_nodes = len(mesh["node_xyz"])
    n_dof = DOFS_PER_NODE * n_nodes
    deck_groups, pier_groups = [], []
    h = mesh["element_length"]
    for k in range(len(spec.spans)):
        nodes = mesh["deck_element_nodes"][mesh["deck_element_span"] == k]
        deck_groups.append((nodes, *_deck_matrices(h, spec.span_section(k))))
    for p in range(spec.n_piers):
        nodes = mesh["pier_element_nodes"][mesh["pier_element_pier"] == p]
        pier_groups.append((nodes, *_pier_matrices(spec.pier_heights_m[p] / spec.pier_elements, spec.pier_section(p))))
    held = mesh["bearing_longitudinal"]
    stiffness = np.asarray(spec.bearing_stiffness, float)
    bearing_groups = [
        (mesh["bearing_nodes"][held], bearing_matrix(stiffness, BEARING_DOFS)),
        (mesh["bearing_nodes"][~held], bearing_matrix(stiffness[1:], BEARING_DOFS[1:])),
    ]
    groups = deck_groups + pier_groups
    # K (N/m, N, N·m), M (kg, kg·m, kg·m²): n_dof × n_dof, global DOF order (module notes).
    K = assemble_groups([(nodes, k) for nodes, k, _ in groups] + bearing_groups, n_dof)
    M = assemble_groups([(nodes, m) for nodes, _, m in groups], n_dof)
    deck_mass = assemble_groups([(nodes, m) for nodes, _, m in deck_groups], n_dof)

    left_dofs, right_dofs = [UY, UZ, RX], [UY, UZ, RX]
    if spec.longitudinal_restraint in ("left", "both"):
        left_dofs = [UX] + left_dofs
    if spec.longitudinal_restraint in ("right", "both"):
        right_dofs = [UX] + right_dofs
    foundations = [(0, tuple(left_dofs))]
    foundations += [(int(base), tuple(range(DOFS_PER_NODE))) for base in mesh["pier_base_nodes"]]
    foundations += [(spec.deck_elements, tuple(right_dofs))]
    # E·I per deck-line pair: an element's span section; a joint's zero-length pair takes its left span's
    span_of_pair = np.searchsorted(mesh["pier_x"], mesh["node_xyz"][mesh["deck_nodes"][:-1], 0], side="right")
    rigidity = np.array([[spec.span_section(k).youngs_modulus * spec.span_section(k).I_lateral,
                          spec.span_section(k).youngs_modulus * spec.span_section(k).I_vertical] for k in span_of_pair])
    bridge = AssembledBridge(
        node_xyz=mesh["node_xyz"], dof_map=np.arange(n_dof).reshape(n_nodes, DOFS_PER_NODE), M=M, K=K,
        deck_nodes=mesh["deck_nodes"], foundations=tuple(foundations),
        rayleigh=(spec.rayleigh_alpha, spec.rayleigh_beta), label_mass=deck_mass, deck_rigidity=rigidity,
        source="bridge",
    )
    return bridge, deck_mass
