"""Cross-sections and materials of the parametric bridge's deck and piers (validated, SI).

Field names are the TOML keys of ``[bridge.deck]`` and ``[bridge.pier]`` (and of the entries of
``deck_sections`` and ``pier_sections``); every absent key takes the paper's value (Sect. 6,
docs/model.md §4) or, per span or pier, the common section's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

from tbsym.validation import Errors, check_number

_POSITIVE = dict(minimum=0.0, include_minimum=False)
_NON_NEGATIVE = dict(minimum=0.0)
_POISSON = dict(minimum=-1.0, maximum=0.5, include_minimum=False, include_maximum=False)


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
    def _read(cls, d, where: str, errors: Errors, base=None):
        """The section of a TOML table (absent keys take ``base``'s value, default the paper's), or
        None with every bad field recorded in ``errors``."""
        known = [f.name for f in fields(cls)]
        if not isinstance(d, Mapping):
            errors.add(f"{where} = {d!r}: expected a table of {', '.join(known)}")
            return None
        d = errors.keys(d, known, where)
        paper = cls.paper() if base is None else base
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
