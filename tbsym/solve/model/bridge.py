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

from tbsym.solve.model.assembled_bridge import DOF_NAMES, DOFS_PER_NODE, RX, RY, RZ, UX, UY, UZ
from tbsym.solve.model.bridge_mesh import BEARING_DOFS, BEARING_KEYS, CONTINUOUS, JOINTS, SIMPLY_SUPPORTED, assemble_spec, build_mesh
from tbsym.solve.model.bridge_sections import _NON_NEGATIVE, _POSITIVE, PierSection, Section
from tbsym.solve.model.fe_bridge import DECK_COMPONENTS, MODE_DIRECTIONS, FEBridge
from tbsym.validation import Errors, check_choice, check_integer, check_number, check_table

LONGITUDINAL_RESTRAINTS = ("left", "right", "both")
# re-exported: the names the rest of tbsym has always imported from here
__all__ = ["DOF_NAMES", "DOFS_PER_NODE", "DECK_COMPONENTS", "MODE_DIRECTIONS", "RX", "RY", "RZ", "UX", "UY", "UZ",
           "BridgeModel", "BridgeSpec", "PierSection", "Section", "build_bridge"]


# --------------------------------------------------------------------------------------------
# Description of the bridge (validated input)
# --------------------------------------------------------------------------------------------

def _free_dofs(n_spans: int, deck_elements: int, pier_elements: int, longitudinal_restraint: str,
               simply_supported: int = 0) -> tuple[int, int]:
    """(free, support) DOF counts of a mesh: the support DOFs are those of the module notes;
    ``simply_supported`` joints add two nodes each (bridge_mesh)."""
    n_piers = n_spans - 1
    support = 6 + (2 if longitudinal_restraint == "both" else 1) + DOFS_PER_NODE * n_piers
    nodes = deck_elements + 1 + n_piers * pier_elements + 2 * simply_supported
    return DOFS_PER_NODE * nodes - support, support


def _checked_spans(spans, where: str, errors: Errors) -> tuple[float, ...] | None:
    if not isinstance(spans, (list, tuple)):
        errors.add(f"{where}.spans = {spans!r}: expected a list of span lengths (m)")
        return None
    if len(spans) == 0:
        errors.add(f"{where}.spans = []: expected a non-empty list of span lengths (m)")
        return None
    checked = [errors.delegate(check_number, f"{where}.spans[{i}]", s, **_POSITIVE) for i, s in enumerate(spans)]
    return None if None in checked else tuple(checked)


def _checked_per_span(values: dict, out: dict, spans, where: str, errors: Errors):
    """Check the per-span, per-pier and per-joint fields into ``out``; the joints (or None)."""
    n_spans = len(spans) if spans is not None else None
    expected = {"deck_sections": (n_spans, "span"), "pier_sections": (None if n_spans is None else n_spans - 1, "pier"),
                "pier_heights": (None if n_spans is None else n_spans - 1, "pier"),
                "joints": (None if n_spans is None else n_spans - 1, "interior joint")}
    joints = ()
    for name, (count, per) in expected.items():
        value = values[name]
        if not isinstance(value, (list, tuple)):
            errors.add(f"{where}.{name} = {value!r}: expected a list, one per {per}")
            joints = None if name == "joints" else joints
            continue
        if value and count is not None and len(value) != count:
            errors.add(f"{where}.{name} = {list(value)!r}: expected {count} entries, one per {per} (or none)")
            joints = None if name == "joints" else joints
            continue
        if name in ("deck_sections", "pier_sections"):
            kind = Section if name == "deck_sections" else PierSection
            bad = [i for i, v in enumerate(value) if not isinstance(v, kind)]
            if bad:
                errors.add(f"{where}.{name}[{bad[0]}] = {value[bad[0]]!r}: expected a {kind.__name__} (a table)")
        elif name == "pier_heights":
            checked = [errors.delegate(check_number, f"{where}.pier_heights[{i}]", v, **_POSITIVE)
                       for i, v in enumerate(value)]
            if None not in checked:
                out[name] = tuple(checked)
        else:
            checked = [errors.delegate(check_choice, f"{where}.joints[{i}]", v, JOINTS) for i, v in enumerate(value)]
            joints = tuple(checked) if None not in checked else None
            if joints is not None:
                out[name] = joints
    stiffness = values["bearing_stiffness"]
    if not isinstance(stiffness, (list, tuple)) or len(stiffness) != len(BEARING_KEYS):
        errors.add(f"{where}.bearing_stiffness = {stiffness!r}: expected a table of {', '.join(BEARING_KEYS)} "
                   "(N/m, N/m, N/m, N·m/rad)")
    else:
        checked = [errors.delegate(check_number, f"{where}.bearing_stiffness.{key}", v, **_POSITIVE)
                   for key, v in zip(BEARING_KEYS, stiffness)]
        if None not in checked:
            out["bearing_stiffness"] = tuple(checked)
    if joints is not None and not joints and n_spans is not None:
        joints = (CONTINUOUS,) * (n_spans - 1)
    return joints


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
    joints = _checked_per_span(values, out, spans, where, errors)
    if None not in (n_modes, spans, deck_elements, pier_elements, restraint, joints):
        n_free, _ = _free_dofs(len(spans), deck_elements, pier_elements, restraint, joints.count(SIMPLY_SUPPORTED))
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
    # Per span, per pier, per joint (bridge_mesh); empty: ``deck``, ``pier_height``, ``pier`` and
    # continuous joints everywhere. TOML: lists, the sections as tables over [bridge.deck]/[bridge.pier].
    deck_sections: tuple[Section, ...] = ()  # one per span
    pier_heights: tuple[float, ...] = ()  # m, one per pier
    pier_sections: tuple[PierSection, ...] = ()  # one per pier
    joints: tuple[str, ...] = ()  # one per interior joint: "continuous" or "simply_supported"
    # bearings of simply supported joints: longitudinal, lateral, vertical (N/m), torsion (N·m/rad);
    # TOML: a table with those keys. Default: stiff (a 32 m box span is about 1e9 N/m at midspan).
    bearing_stiffness: tuple[float, float, float, float] = (1e12, 1e12, 1e12, 1e13)

    def __post_init__(self) -> None:
        for name in ("spans", "deck_sections", "pier_heights", "pier_sections", "joints", "bearing_stiffness"):
            value = getattr(self, name)
            if not isinstance(value, (str, bytes, Mapping)) and hasattr(value, "__iter__"):
                object.__setattr__(self, name, tuple(value))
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
    def n_bearings(self) -> int:
        """Bearings (two per simply supported joint) whose forces are outputs."""
        return 2 * self.joint_types.count(SIMPLY_SUPPORTED)

    @property
    def n_support(self) -> int:
        """Number of support (restrained) DOFs Xs."""
        return _free_dofs(len(self.spans), self.deck_elements, self.pier_elements, self.longitudinal_restraint,
                          self.joint_types.count(SIMPLY_SUPPORTED))[1]

    @property
    def n_free(self) -> int:
        """Number of free DOFs Xb."""
        return _free_dofs(len(self.spans), self.deck_elements, self.pier_elements, self.longitudinal_restraint,
                          self.joint_types.count(SIMPLY_SUPPORTED))[0]

    @property
    def joint_types(self) -> tuple[str, ...]:
        """Per interior joint: "continuous" or "simply_supported"."""
        return self.joints or (CONTINUOUS,) * self.n_piers

    @property
    def pier_heights_m(self) -> tuple[float, ...]:
        """Per pier: its height (m), deck centroid to base."""
        return self.pier_heights or (self.pier_height,) * self.n_piers

    def span_section(self, span: int) -> Section:
        """The deck section of span ``span`` (0-based, left to right)."""
        return self.deck_sections[span] if self.deck_sections else self.deck

    def pier_section(self, pier: int) -> PierSection:
        """The section of pier ``pier`` (0-based, ascending x)."""
        return self.pier_sections[pier] if self.pier_sections else self.pier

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
        for name, kind, base in (("deck_sections", Section, values["deck"]), ("pier_sections", PierSection, values["pier"])):
            entries = values[name]
            if isinstance(entries, list):  # tables over the common section; a bad one is recorded
                values[name] = tuple(kind._read(entry, f"{where}.{name}[{i}]", errors, base) or base
                                     for i, entry in enumerate(entries))
        stiffness = values["bearing_stiffness"]
        if isinstance(stiffness, Mapping):
            errors.keys(stiffness, BEARING_KEYS, f"{where}.bearing_stiffness")
            default = paper.bearing_stiffness
            values["bearing_stiffness"] = tuple(stiffness.get(key, default[i]) for i, key in enumerate(BEARING_KEYS))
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
    """The FE model of a :class:`BridgeSpec`: its mesh (:mod:`tbsym.solve.model.bridge_mesh`),
    assembled into an :class:`AssembledBridge` and handed to
    :class:`~tbsym.solve.model.fe_bridge.FEBridge` (partition, modes, support response, deck
    interpolation; its attributes are documented there).

    Mesh attributes besides: ``spec``; ``element_length`` deck element (m); ``pier_x`` pier axes
    (m); ``pier_top_nodes``, ``pier_base_nodes`` node indices; ``deck_element_nodes``,
    ``pier_element_nodes``, ``bearing_nodes`` (n, 2) node pairs.
    """

    def __init__(self, spec: BridgeSpec | None = None):
        self.spec = spec if spec is not None else BridgeSpec.paper()
        mesh = build_mesh(self.spec)
        for name in ("element_length", "pier_x", "pier_top_nodes", "pier_base_nodes", "deck_element_nodes",
                     "pier_element_nodes", "bearing_nodes"):
            setattr(self, name, mesh[name])
        self._bearing_longitudinal = mesh["bearing_longitudinal"]
        assembled, self._M_deck = assemble_spec(self.spec, mesh)
        super().__init__(assembled, self.spec.n_modes)

    @property
    def n_bearings(self) -> int:
        """Bearings of the simply supported joints (ascending x, each joint's left-span end first)."""
        return len(self.bearing_nodes)

    def _bearing_rows(self, bearing: int) -> np.ndarray:
        """(4, n_dof): the force (N) and torsional moment (N·m) bearing ``bearing`` exerts on its
        span end, per unit global displacement: k·(u_pier_top − u_span_end) in ux, uy, uz, θx (ux
        zero for a sliding bearing)."""
        span_end, top = self.bearing_nodes[bearing]
        rows = np.zeros((len(BEARING_DOFS), self.n_dof))
        for i, (dof, k) in enumerate(zip(BEARING_DOFS, self.spec.bearing_stiffness)):
            if dof == UX and not self._bearing_longitudinal[bearing]:
                continue
            rows[i, DOFS_PER_NODE * top + dof], rows[i, DOFS_PER_NODE * span_end + dof] = k, -k
        return rows


def build_bridge(spec=None) -> FEBridge:
    """Assemble, partition and reduce the bridge of ``spec``: a :class:`BridgeSpec` (default: the
    paper's bridge) or an imported spec with a ``build()`` (:mod:`tbsym.solve.model.bridge_import`)."""
    if spec is None or isinstance(spec, BridgeSpec):
        return BridgeModel(spec)
    return spec.build()
