"""The bridge: a continuous deck on piers as 3D frame elements, its modes and its supports.

Sect. 2.2 and Sect. 6 of the paper, docs/model.md §3–4. The deck runs along global x at z = 0 from
x = 0 to x = L; a pier hangs from the deck node over every interior span joint down (+z, the
frame's z points down) to a fixed base at z = pier_height, rigidly joined to the deck node.

Global DOF numbering: node n owns DOFs ``6n … 6n+5`` = ``[ux, uy, uz, θx, θy, θz]`` (m, rad), global
axes. Deck nodes come first (node i at x = i·h, h = L / deck_elements), then the pier nodes, pier by
pier in ascending x, each from just below the deck down to its base.

Support DOFs Xs (Eq. 2) are the restrained ones, grouped by foundation in ascending x: the left deck
end (ux, uy, uz, θx), each pier base (all six), the right deck end (uy, uz, θx); everything else is
free (Xb). The earthquake later drives uy and uz of the N foundations
(:attr:`BridgeModel.foundation_support_index`); the other support DOFs stay fixed.

This module is one producer of an :class:`~tbsym.solve.model.assembled_bridge.AssembledBridge`
(mesh and assembly); the partition, modes, quasi-static field and deck interpolation are those of
every bridge, in :class:`~tbsym.solve.model.fe_bridge.FEBridge`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np
import scipy.sparse as sp

from tbsym.solve.model import beam
from tbsym.solve.model.assembled_bridge import DOF_NAMES, DOFS_PER_NODE, RX, RY, RZ, UX, UY, UZ, AssembledBridge
from tbsym.solve.model.fe_bridge import DECK_COMPONENTS, MODE_DIRECTIONS, FEBridge
from tbsym.validation import Errors, check_choice, check_integer, check_number, check_table

LONGITUDINAL_RESTRAINTS = ("left", "right", "both")
# re-exported: the names the rest of tbsym has always imported from here
__all__ = ["DOF_NAMES", "DOFS_PER_NODE", "DECK_COMPONENTS", "MODE_DIRECTIONS", "RX", "RY", "RZ", "UX", "UY", "UZ",
           "BridgeModel", "BridgeSpec", "PierSection", "Section", "build_bridge"]


# --------------------------------------------------------------------------------------------
# Description of the bridge (validated input)
# --------------------------------------------------------------------------------------------

_POSITIVE = dict(minimum=0.0, include_minimum=False)
_NON_NEGATIVE = dict(minimum=0.0)
_POISSON = dict(minimum=-1.0, maximum=0.5, include_minimum=False, include_maximum=False)


def _free_dofs(n_spans: int, deck_elements: int, pier_elements: int, longitudinal_restraint: str) -> tuple[int, int]:
    """(free, support) DOF counts of a mesh: the support DOFs are those of the module notes."""
    n_piers = n_spans - 1
    support = 6 + (2 if longitudinal_restraint == "both" else 1) + DOFS_PER_NODE * n_piers
    nodes = deck_elements + 1 + n_piers * pier_elements
    return DOFS_PER_NODE * nodes - support, support


class _SectionChecks:
    """Validation shared by the deck and pier sections (field names = TOML keys)."""

    @classmethod
    def _checked(cls, values: dict, where: str, errors: Errors) -> dict:
        """``values`` (one per field) as floats, each bad one recorded under ``where.field``."""
        out = dict(values)
        for f in fields(cls):
            limits = _POISSON if f.name == "poisson_ratio" else _POSITIVE
            checked = errors.delegate(check_number, f"{where}.{f.name}", values[f.name], **limits)
            if checked is not None:
                out[f.name] = checked
        return out

    def __post_init__(self) -> None:
        errors = Errors()
        checked = self._checked({f.name: getattr(self, f.name) for f in fields(self)}, type(self).__name__, errors)
        errors.raise_if_any()
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def _read(cls, d, where: str, errors: Errors):
        """The section of a TOML table (absent keys take the paper's value), or None with every bad
        field recorded in ``errors``."""
        known = [f.name for f in fields(cls)]
        d = errors.keys(d, known, where)
        paper = cls.paper()
        before = len(errors)
        values = cls._checked({key: d.get(key, getattr(paper, key)) for key in known}, where, errors)
        return cls(**values) if len(errors) == before else None

    @classmethod
    def from_dict(cls, d: dict, where: str):
        """Section from a TOML table; absent keys take the paper's value; errors name ``where.key``."""
        errors = Errors()
        section = cls._read(d, where, errors)
        errors.raise_if_any()
        return section


@dataclass(frozen=True)
class Section(_SectionChecks):
    """Deck cross-section and material (SI). Paper values (Sect. 6) by :meth:`paper`.

    ``I_lateral`` (m⁴) is the bending inertia for lateral (y) deflection — about the vertical axis,
    the paper's Iz = 134.0; ``I_vertical`` (m⁴) for vertical (z) deflection, the paper's Iy = 19.2.
    ``torsion_constant`` J (m⁴) sets both the torsional stiffness G·J and the torsional mass ρ·J.
    """

    area: float  # m²
    I_lateral: float  # m⁴
    I_vertical: float  # m⁴
    torsion_constant: float  # m⁴
    youngs_modulus: float  # Pa
    density: float  # kg/m³
    poisson_ratio: float  # –, G = E / (2(1 + ν))

    @classmethod
    def paper(cls) -> "Section":
        """The deck of Sect. 6 (docs/model.md §4)."""
        return cls(12.83, 134.0, 19.2, 51.9, 2.5e10, 2500.0, 0.2)


@dataclass(frozen=True)
class PierSection(_SectionChecks):
    """Pier cross-section and material (SI). A separate class from :class:`Section` because a
    vertical member bends laterally and longitudinally, not vertically.

    ``I_lateral`` (m⁴) governs the pier's lateral (y) sway — the paper's Ipz = 28.7;
    ``I_longitudinal`` (m⁴) its longitudinal (x) sway — the paper's Ipy = 2.4 (docs/model.md §4, *checked*).
    """

    area: float  # m²
    I_lateral: float  # m⁴
    I_longitudinal: float  # m⁴
    torsion_constant: float  # m⁴
    youngs_modulus: float  # Pa
    density: float  # kg/m³
    poisson_ratio: float  # –

    @classmethod
    def paper(cls) -> "PierSection":
        """The piers of Sect. 6 (docs/model.md §4)."""
        return cls(6.2, 28.7, 2.4, 10.17, 2.5e10, 2500.0, 0.2)


def _checked_spans(spans, where: str, errors: Errors) -> tuple[float, ...] | None:
    if not isinstance(spans, (list, tuple)):
        errors.add(f"{where}.spans = {spans!r}: expected a list of span lengths (m)")
        return None
    if len(spans) == 0:
        errors.add(f"{where}.spans = []: expected a non-empty list of span lengths (m)")
        return None
    checked = [errors.delegate(check_number, f"{where}.spans[{i}]", s, **_POSITIVE) for i, s in enumerate(spans)]
    return None if None in checked else tuple(checked)


def _checked_spec(values: dict, where: str, errors: Errors) -> dict:
    """The fields of a :class:`BridgeSpec` checked under ``where.field``: every bad one recorded in
    ``errors``; the checked numbers as floats (spans, pier height, Rayleigh terms)."""
    out = dict(values)
    spans = _checked_spans(values["spans"], where, errors)
    if spans is not None:
        out["spans"] = spans
    for name, kind in (("deck", Section), ("pier", PierSection)):
        if not isinstance(values[name], kind):
            errors.add(f"{where}.{name} = {values[name]!r}: expected a {kind.__name__}")
    deck_elements = errors.delegate(check_integer, f"{where}.deck_elements", values["deck_elements"], 1)
    if deck_elements is not None and spans is not None:
        if deck_elements < len(spans):
            errors.add(f"{where}.deck_elements = {deck_elements}: expected at least one element per span "
                       f"(>= {len(spans)})")
        else:
            element = sum(spans) / deck_elements
            joints = np.cumsum(spans)[:-1]
            off_node = [x for x in joints if abs(x / element - round(x / element)) > 1e-6]
            if off_node:
                errors.add(f"{where}.spans = {list(spans)}: the span joint at x = {off_node[0]:g} m is not a "
                           f"deck node (element length {element:g} m with deck_elements = {deck_elements}); "
                           "expected every span a multiple of the element length")
    for name, limits in (("pier_height", _POSITIVE), ("rayleigh_alpha", _NON_NEGATIVE),
                         ("rayleigh_beta", _NON_NEGATIVE)):
        checked = errors.delegate(check_number, f"{where}.{name}", values[name], **limits)
        if checked is not None:
            out[name] = checked
    pier_elements = errors.delegate(check_integer, f"{where}.pier_elements", values["pier_elements"], 1)
    restraint = errors.delegate(check_choice, f"{where}.longitudinal_restraint", values["longitudinal_restraint"],
                                LONGITUDINAL_RESTRAINTS)
    n_modes = errors.delegate(check_integer, f"{where}.n_modes", values["n_modes"], 1)
    if None not in (n_modes, spans, deck_elements, pier_elements, restraint):
        n_free, _ = _free_dofs(len(spans), deck_elements, pier_elements, restraint)
        if n_modes > n_free:
            errors.add(f"{where}.n_modes = {n_modes}: expected at most {n_free}, the number of free "
                       "DOFs of this mesh")
    return out


@dataclass(frozen=True)
class BridgeSpec:
    """A continuous deck on equal piers; the defaults are the paper's bridge (docs/model.md §4).

    In a case file this is the ``[bridge]`` table with the same keys, the sections as the
    sub-tables ``[bridge.deck]`` (keys of :class:`Section`) and ``[bridge.pier]`` (keys of
    :class:`PierSection`). Every absent key takes the paper's value: an empty ``[bridge]`` is the
    paper's bridge.
    """

    spans: tuple[float, ...] = (40.0, 64.0, 64.0, 64.0, 64.0, 64.0, 40.0)  # m, left to right
    deck: Section = field(default_factory=Section.paper)
    deck_elements: int = 100  # equal deck elements over the whole length; joints must be nodes
    pier_height: float = 16.0  # m, deck centroid to pier base
    pier: PierSection = field(default_factory=PierSection.paper)
    pier_elements: int = 4  # per pier; the paper's frequencies do not change past four
    n_modes: int = 60  # modes kept in the modal reduction (Eq. 4)
    # Rayleigh damping C = α·M + β·K. α in 1/s, as printed.
    rayleigh_alpha: float = 0.0108
    # β in s. *Reading* (docs/model.md §4): the paper prints 0.1583, which taken literally gives about
    # 90 % damping in the first mode and no resonance peaks, yet its Fig. 10 shows peaks at the 1st,
    # 3rd and 5th lateral modes; 0.1583e-2 gives about 1 % in the first modes.
    rayleigh_beta: float = 0.1583e-2
    # Which deck end is restrained longitudinally (ux); y, z and torsion are restrained at both.
    longitudinal_restraint: str = "left"

    def __post_init__(self) -> None:
        if not isinstance(self.spans, (str, bytes, Mapping)) and hasattr(self.spans, "__iter__"):
            object.__setattr__(self, "spans", tuple(self.spans))
        errors = Errors()
        checked = _checked_spec({f.name: getattr(self, f.name) for f in fields(self)}, "BridgeSpec", errors)
        errors.raise_if_any()
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    # -- derived sizes ---------------------------------------------------------------------
    @property
    def length(self) -> float:
        """Deck length L (m)."""
        return float(sum(self.spans))

    @property
    def foundation_x(self) -> np.ndarray:
        """Foundation positions (m): the left end, the piers, the right end."""
        return np.concatenate([[0.0], np.cumsum(self.spans)])

    @property
    def n_piers(self) -> int:
        return len(self.spans) - 1

    @property
    def n_support(self) -> int:
        """Number of support (restrained) DOFs Xs."""
        return _free_dofs(len(self.spans), self.deck_elements, self.pier_elements, self.longitudinal_restraint)[1]

    @property
    def n_free(self) -> int:
        """Number of free DOFs Xb."""
        return _free_dofs(len(self.spans), self.deck_elements, self.pier_elements, self.longitudinal_restraint)[0]

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def paper(cls) -> "BridgeSpec":
        """The seven-span bridge of Sect. 6 with docs/model.md §4's readings."""
        return cls()

    @classmethod
    def from_dict(cls, d: dict, where: str = "bridge") -> "BridgeSpec":
        """Spec from a ``[bridge]`` TOML table (dict); absent keys take the paper's values.

        Raises one InputError naming every bad field by ``where.key`` (e.g. ``bridge.spans[2] = -3:
        expected a finite number > 0``): unknown keys and missing, non-positive, non-finite or
        inconsistent values, the sections' included.
        """
        check_table(d, where)
        errors = Errors()
        known = [f.name for f in fields(cls)]
        errors.keys(d, known, where)
        paper = cls.paper()
        values = {key: d.get(key, getattr(paper, key)) for key in known}
        # a bad section is recorded by _read; the paper's stands in so the rest is still checked
        values["deck"] = Section._read(d.get("deck", {}), f"{where}.deck", errors) or paper.deck
        values["pier"] = PierSection._read(d.get("pier", {}), f"{where}.pier", errors) or paper.pier
        checked = _checked_spec(values, where, errors)
        alpha, beta = checked["rayleigh_alpha"], checked["rayleigh_beta"]
        if alpha == 0.0 and beta == 0.0:
            # every mode undamped: resonances of infinite height, no frequency grid resolves them
            errors.add(
                f"{where}.rayleigh_alpha = {d.get('rayleigh_alpha', 0.0)!r}, "
                f"{where}.rayleigh_beta = {d.get('rayleigh_beta', 0.0)!r}: "
                "expected a damped bridge, α ≥ 0 (1/s) and β ≥ 0 (s) not both 0 (C = α·M + β·K)"
            )
        errors.raise_if_any()
        return cls(**checked)


# --------------------------------------------------------------------------------------------
# The finite-element model
# --------------------------------------------------------------------------------------------


class BridgeModel(FEBridge):
    """The FE model of a :class:`BridgeSpec`: its mesh, assembled into an :class:`AssembledBridge`
    and handed to :class:`~tbsym.solve.model.fe_bridge.FEBridge` (partition, modes, support
    response, deck interpolation; its attributes are documented there).

    Mesh attributes besides: ``spec``; ``element_length`` deck element (m); ``pier_x`` pier axes
    (m); ``pier_top_nodes``, ``pier_base_nodes`` node indices; ``deck_element_nodes``,
    ``pier_element_nodes`` (n, 2) node pairs.
    """

    def __init__(self, spec: BridgeSpec | None = None):
        self.spec = spec if spec is not None else BridgeSpec.paper()
        self._build_mesh()
        super().__init__(self._assemble(), self.spec.n_modes)

    # -- mesh ---------------------------------------------------------------------------------
    def _build_mesh(self) -> None:
        spec = self.spec
        self.element_length = spec.length / spec.deck_elements  # m, deck
        n_deck_nodes = spec.deck_elements + 1
        deck_x = np.linspace(0.0, spec.length, n_deck_nodes)
        self.pier_x = np.asarray(np.cumsum(spec.spans)[:-1], float)
        self.pier_top_nodes = np.rint(self.pier_x / self.element_length).astype(int)

        coordinates = [np.column_stack([deck_x, np.zeros(n_deck_nodes), np.zeros(n_deck_nodes)])]
        deck_elements = np.column_stack([np.arange(spec.deck_elements), np.arange(1, n_deck_nodes)])
        pier_elements = []
        self.pier_base_nodes = np.zeros(spec.n_piers, int)
        next_node = n_deck_nodes
        depths = np.linspace(0.0, spec.pier_height, spec.pier_elements + 1)[1:]
        for p, (x, top) in enumerate(zip(self.pier_x, self.pier_top_nodes)):
            nodes = np.arange(next_node, next_node + spec.pier_elements)
            coordinates.append(np.column_stack([np.full_like(depths, x), np.zeros_like(depths), depths]))
            chain = np.concatenate([[top], nodes])
            pier_elements.append(np.column_stack([chain[:-1], chain[1:]]))
            self.pier_base_nodes[p] = nodes[-1]
            next_node += spec.pier_elements
        self._mesh_xyz = np.vstack(coordinates)  # (n_nodes, 3) m
        self.deck_element_nodes = deck_elements
        self.pier_element_nodes = (
            np.vstack(pier_elements) if pier_elements else np.zeros((0, 2), int)
        )

    # -- assembly -----------------------------------------------------------------------------
    def _assemble(self) -> AssembledBridge:
        spec = self.spec
        deck, pier = spec.deck, spec.pier
        # Deck: local axes = global (x along the deck, y lateral, z down), so local Iz bends
        # towards y (I_lateral) and local Iy towards z (I_vertical).
        deck_axes = np.eye(3)
        k_deck = beam.local_stiffness(
            self.element_length, deck.youngs_modulus, beam.shear_modulus(deck.youngs_modulus, deck.poisson_ratio),
            deck.area, deck.torsion_constant, deck.I_vertical, deck.I_lateral,
        )
        m_deck = beam.local_mass(self.element_length, deck.density, deck.area, deck.torsion_constant)
        # Pier: local x down the pier (+z), local y = global y, so local Iz bends towards y
        # (I_lateral, lateral sway) and local Iy towards local z = −global x (I_longitudinal).
        pier_length = spec.pier_height / spec.pier_elements
        pier_axes = beam.local_axes(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]))
        k_pier = beam.local_stiffness(
            pier_length, pier.youngs_modulus, beam.shear_modulus(pier.youngs_modulus, pier.poisson_ratio),
            pier.area, pier.torsion_constant, pier.I_longitudinal, pier.I_lateral,
        )
        m_pier = beam.local_mass(pier_length, pier.density, pier.area, pier.torsion_constant)

        groups = [
            (self.deck_element_nodes, beam.to_global(k_deck, deck_axes), beam.to_global(m_deck, deck_axes)),
            (self.pier_element_nodes, beam.to_global(k_pier, pier_axes), beam.to_global(m_pier, pier_axes)),
        ]
        n_nodes = len(self._mesh_xyz)
        n_dof = DOFS_PER_NODE * n_nodes
        # K (N/m, N, N·m), M (kg, kg·m, kg·m²): n_dof × n_dof, global DOF order (module docstring).
        K = _assemble_groups([(nodes, k) for nodes, k, _ in groups], n_dof)
        M = _assemble_groups([(nodes, m) for nodes, _, m in groups], n_dof)
        # Deck-only mass, for labelling modes by the deck's motion.
        self._M_deck = _assemble_groups([(self.deck_element_nodes, groups[0][2])], n_dof)

        left_dofs, right_dofs = [UY, UZ, RX], [UY, UZ, RX]
        if spec.longitudinal_restraint in ("left", "both"):
            left_dofs = [UX] + left_dofs
        if spec.longitudinal_restraint in ("right", "both"):
            right_dofs = [UX] + right_dofs
        foundations = [(0, tuple(left_dofs))]
        foundations += [(int(base), tuple(range(DOFS_PER_NODE))) for base in self.pier_base_nodes]
        foundations += [(spec.deck_elements, tuple(right_dofs))]
        return AssembledBridge(
            node_xyz=self._mesh_xyz,
            dof_map=np.arange(n_dof).reshape(n_nodes, DOFS_PER_NODE),
            M=M, K=K,
            deck_nodes=np.arange(spec.deck_elements + 1),
            foundations=tuple(foundations),
            rayleigh=(spec.rayleigh_alpha, spec.rayleigh_beta),
            label_mass=self._M_deck,
            source="bridge",
        )


def _assemble_groups(groups, n_dof: int) -> sp.csr_matrix:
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


def build_bridge(spec=None) -> FEBridge:
    """Assemble, partition and reduce the bridge of ``spec``: a :class:`BridgeSpec` (default: the
    paper's bridge) or an imported spec with a ``build()`` (:mod:`tbsym.solve.model.bridge_import`)."""
    if spec is None or isinstance(spec, BridgeSpec):
        return BridgeModel(spec)
    return spec.build()
