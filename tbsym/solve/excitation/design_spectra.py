"""Design response spectra as data in code: Eurocode 8 Part 1, GB 50011-2010, and a user table.

Every spectrum here gives the **pseudo-spectral acceleration** ``Sa(T) = ω²·max|u|`` (m/s², SI)
of a linear single-degree-of-freedom oscillator of natural period ``T`` (s) and damping ratio ζ
(a fraction: 0.05 is 5 %), as a function of the period. Spectra given in units of g are
converted with :data:`GRAVITY` = 9.81 m/s², the value tbsym's vehicle models use
(``tbsym.solve.model.vehicle.STANDARD_GRAVITY``; not imported from there because that module
loads the generated CasADi functions, and a test holds the two equal). The recorded-motion
reader uses the exact standard gravity 9.80665 m/s² for the unit "g" of PEER files; the 0.04 %
difference is far below the codes' own rounding.

Contents
--------
- Eurocode 8 (EN 1998-1:2004): :func:`eurocode8` builds a :class:`DesignSpectrum` from the
  reference ground acceleration, the ground type A–E, the spectrum type 1 or 2, the importance
  factor and the damping; the clause formulas are :func:`ec8_horizontal_elastic` (§3.2.2.2),
  :func:`ec8_vertical_elastic` (§3.2.2.3) and :func:`ec8_damping_correction` (§3.2.2.2(3)).
- GB 50011-2010 (Code for seismic design of buildings): :func:`gb50011` from the intensity or
  the design basic acceleration, the earthquake level, the design earthquake group 1–3 and the
  site class I0, I1, II, III, IV; the clause formulas are :func:`gb50011_influence_coefficient`
  (§5.1.5, the four branches of Fig. 5.1.5) and :func:`gb50011_damping_adjustment` (§5.1.5).
- :func:`tabulated`: a user table of (period s, Sa m/s²), interpolated linearly in log T –
  log Sa (default) or linearly in T – Sa.
- :func:`design_spectrum`: one entry point by code name ("EC8", "GB50011", "table").

What is and is not verified
---------------------------
The standards' texts were not available to this toolkit's authors: **no value or formula here
was checked against the standard's own text.** They were written from the clauses as widely
reproduced (the recommended values of EN 1998-1, not a National Annex's) and compared with
independent public implementations, which agree on every value below (one public EC8 script
carries a National Annex's T_D = 2.5 s, another misprints Type 2 ground C as T_C = 0.6 s; the
values here are the recommended ones). :data:`UNVERIFIED` lists them; each
:class:`DesignSpectrum` carries the entries that apply to it in ``unverified``, for its output
to print, as the running-safety limits of :mod:`tbsym.solve.model.assessment_spec` do.

Bad input raises :class:`tbsym.errors.InputError` with one line ``field = value: expected …``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from tbsym.errors import InputError
from tbsym.validation import check_number

#: m/s² per g for spectra given in g (tbsym.solve.model.vehicle.STANDARD_GRAVITY; see the module notes).
GRAVITY = 9.81

#: Damping ratios accepted by the code spectra: both codes' damping corrections are stated for
#: ordinary structural damping; beyond 30 % EC8's η is on its floor 0.55 (reached at 28 %) and
#: GB 50011's η1 → 0. Our bound, not a value of either code.
DAMPING_RANGE = dict(minimum=0.0, maximum=0.30, include_minimum=False)

# ---------------------------------------------------------------------------------------------
# Values that could not be checked here against the standards' texts
# ---------------------------------------------------------------------------------------------

#: Every value or formula of this module not checked against the standard's own text
#: (module notes), by key; a :class:`DesignSpectrum` names the keys that apply to it.
UNVERIFIED = {
    "EC8 Table 3.2": "EN 1998-1 Table 3.2, Type 1 S, T_B, T_C, T_D of ground types A-E (recommended values; "
                     "a National Annex may set others)",
    "EC8 Table 3.3": "EN 1998-1 Table 3.3, Type 2 S, T_B, T_C, T_D of ground types A-E (recommended values)",
    "EC8 Table 3.4": "EN 1998-1 Table 3.4, vertical a_vg/a_g = 0.90 (Type 1) / 0.45 (Type 2), T_B = 0.05, "
                     "T_C = 0.15, T_D = 1.0 s (recommended values)",
    "EC8 Eqs. 3.2-3.6, 3.8-3.11": "EN 1998-1 §3.2.2.2 and §3.2.2.3 branch formulas and eta = sqrt(10/(5+xi)) >= 0.55",
    "GB50011 Table 5.1.4-1": "GB 50011-2010 Table 5.1.4-1, alpha_max for frequent, fortification and rare "
                             "earthquakes",
    "GB50011 Table 5.1.4-2": "GB 50011-2010 Table 5.1.4-2, characteristic period T_g by group and site class",
    "GB50011 5.1.4 rare +0.05 s": "GB 50011-2010 §5.1.4: T_g increased by 0.05 s for rare earthquakes",
    "GB50011 5.1.5": "GB 50011-2010 §5.1.5 branches of Fig. 5.1.5 and gamma, eta1, eta2 (Eqs. 5.1.5-1 to -3)",
    "GB50011 5.3.1/5.3.4 vertical": "GB 50011-2010 §5.3.1: vertical alpha_vmax = 0.65 alpha_max; §5.3.4: the "
                                    "vertical curve is 0.65 x the horizontal one with T_g of group 1",
}

# ---------------------------------------------------------------------------------------------
# Eurocode 8 Part 1 (EN 1998-1:2004)
# ---------------------------------------------------------------------------------------------

#: EN 1998-1 §3.2.2.2(2)P, Tables 3.2 (Type 1) and 3.3 (Type 2), recommended values:
#: ground type -> (S, T_B s, T_C s, T_D s). Unverified (module notes).
EC8_HORIZONTAL = {
    1: {"A": (1.00, 0.15, 0.40, 2.0), "B": (1.20, 0.15, 0.50, 2.0), "C": (1.15, 0.20, 0.60, 2.0),
        "D": (1.35, 0.20, 0.80, 2.0), "E": (1.40, 0.15, 0.50, 2.0)},
    2: {"A": (1.00, 0.05, 0.25, 1.2), "B": (1.35, 0.05, 0.25, 1.2), "C": (1.50, 0.10, 0.25, 1.2),
        "D": (1.80, 0.10, 0.30, 1.2), "E": (1.60, 0.05, 0.25, 1.2)},
}
#: EN 1998-1 §3.2.2.3(1)P, Table 3.4, recommended values: type -> (a_vg/a_g, T_B, T_C, T_D s).
EC8_VERTICAL = {1: (0.90, 0.05, 0.15, 1.0), 2: (0.45, 0.05, 0.15, 1.0)}
#: EN 1998-1 §3.2.2.2(1)P: the elastic spectrum is defined up to T = 4 s (longer: Annex A).
EC8_MAX_PERIOD = 4.0
#: Spectral amplification of the plateau, horizontal (Eq. 3.3) and vertical (Eq. 3.9).
EC8_PLATEAU_HORIZONTAL = 2.5
EC8_PLATEAU_VERTICAL = 3.0
EC8_ETA_FLOOR = 0.55  # §3.2.2.2(3), Eq. (3.6)


def ec8_damping_correction(damping: float) -> float:
    """EN 1998-1 §3.2.2.2(3), Eq. (3.6): ``η = sqrt(10/(5 + ξ)) ≥ 0.55``, ξ the damping in percent.

    ``damping`` is the ratio (0.05 for 5 %), η = 1 at 5 %.
    """
    damping = check_number("damping", damping, **DAMPING_RANGE)
    return max(math.sqrt(10.0 / (5.0 + 100.0 * damping)), EC8_ETA_FLOOR)


def _ec8_branches(periods: np.ndarray, peak: float, plateau: float, TB: float, TC: float, TD: float,
                  eta: float) -> np.ndarray:
    """The four branches shared by Eqs. (3.2)-(3.5) and (3.8)-(3.11); ``peak`` = a_g·S or a_vg."""
    T = periods
    top = peak * eta * plateau
    rising = peak * (1.0 + T / TB * (eta * plateau - 1.0))
    safe = np.where(T > 0.0, T, 1.0)  # keeps T = 0 out of the divisions of branches it is not on
    return np.select([T <= TB, T <= TC, T <= TD], [rising, top, top * TC / safe], top * TC * TD / safe**2)


def ec8_horizontal_elastic(periods, ag: float, soil_factor: float, TB: float, TC: float, TD: float,
                           eta: float = 1.0) -> np.ndarray:
    """EN 1998-1 §3.2.2.2(1)P, Eqs. (3.2)-(3.5): horizontal elastic spectrum Se(T) (units of ``ag``).

    ``0 ≤ T ≤ T_B``: ``ag·S·[1 + T/T_B·(2.5η − 1)]``; ``T_B ≤ T ≤ T_C``: ``2.5·ag·S·η``;
    ``T_C ≤ T ≤ T_D``: ``2.5·ag·S·η·T_C/T``; ``T_D ≤ T ≤ 4 s``: ``2.5·ag·S·η·T_C·T_D/T²``.
    ``ag`` the design ground acceleration on type A ground (= γ_I·a_gR), ``soil_factor`` S.
    """
    return _ec8_branches(_periods(periods, EC8_MAX_PERIOD), ag * soil_factor, EC8_PLATEAU_HORIZONTAL,
                         TB, TC, TD, eta)


def ec8_vertical_elastic(periods, avg: float, TB: float, TC: float, TD: float, eta: float = 1.0) -> np.ndarray:
    """EN 1998-1 §3.2.2.3(1)P, Eqs. (3.8)-(3.11): vertical elastic spectrum Sve(T) (units of ``avg``).

    The branches of the horizontal spectrum with amplification 3.0 instead of 2.5 and no soil
    factor: ``avg·[1 + T/T_B·(3η − 1)]``, ``3·avg·η``, ``3·avg·η·T_C/T``, ``3·avg·η·T_C·T_D/T²``.
    """
    return _ec8_branches(_periods(periods, EC8_MAX_PERIOD), avg, EC8_PLATEAU_VERTICAL, TB, TC, TD, eta)


# ---------------------------------------------------------------------------------------------
# GB 50011-2010
# ---------------------------------------------------------------------------------------------

#: GB 50011-2010 §5.1.4, Table 5.1.4-1: α_max by level and design basic acceleration (in g);
#: the bracketed columns of the table are 0.15 g (intensity 7) and 0.30 g (intensity 8).
GB50011_ALPHA_MAX = {
    "frequent": {0.05: 0.04, 0.10: 0.08, 0.15: 0.12, 0.20: 0.16, 0.30: 0.24, 0.40: 0.32},
    "fortification": {0.05: 0.12, 0.10: 0.23, 0.15: 0.34, 0.20: 0.45, 0.30: 0.68, 0.40: 0.90},
    "rare": {0.05: 0.28, 0.10: 0.50, 0.15: 0.72, 0.20: 0.90, 0.30: 1.20, 0.40: 1.40},
}
#: Intensity (degree) -> its design basic accelerations in g (GB 50011-2010 §3.2.2, Table 3.2.2);
#: the first is the intensity's own value, the second the bracketed one.
GB50011_INTENSITY = {6: (0.05,), 7: (0.10, 0.15), 8: (0.20, 0.30), 9: (0.40,)}
GB50011_SITE_CLASSES = ("I0", "I1", "II", "III", "IV")
#: GB 50011-2010 §5.1.4, Table 5.1.4-2: T_g (s) by design earthquake group and site class.
GB50011_TG = {
    1: dict(zip(GB50011_SITE_CLASSES, (0.20, 0.25, 0.35, 0.45, 0.65))),
    2: dict(zip(GB50011_SITE_CLASSES, (0.25, 0.30, 0.40, 0.55, 0.75))),
    3: dict(zip(GB50011_SITE_CLASSES, (0.30, 0.35, 0.45, 0.65, 0.90))),
}
GB50011_RARE_TG_INCREASE = 0.05  # s, §5.1.4(2): rare earthquakes
GB50011_VERTICAL_RATIO = 0.65  # §5.3.1 (α_vmax) and §5.3.4 (the whole vertical curve)
GB50011_VERTICAL_GROUP = 1  # §5.3.4: the vertical curve takes T_g of group 1
GB50011_MAX_PERIOD = 6.0  # §5.1.5(1): the curve of Fig. 5.1.5 is given to 6 s


def gb50011_damping_adjustment(damping: float) -> tuple[float, float, float]:
    """GB 50011-2010 §5.1.5(2), Eqs. (5.1.5-1)-(5.1.5-3): ``(γ, η1, η2)`` for the damping ratio ζ.

    ``γ = 0.9 + (0.05 − ζ)/(0.3 + 6ζ)`` the decay exponent of the curved branch;
    ``η1 = 0.02 + (0.05 − ζ)/(4 + 32ζ)`` (taken as 0 when negative) the slope of the straight
    branch; ``η2 = 1 + (0.05 − ζ)/(0.08 + 1.6ζ)`` (taken as 0.55 when smaller) the damping
    adjustment. At ζ = 0.05: γ = 0.9, η1 = 0.02, η2 = 1.
    """
    zeta = check_number("damping", damping, **DAMPING_RANGE)
    gamma = 0.9 + (0.05 - zeta) / (0.3 + 6.0 * zeta)
    eta1 = max(0.02 + (0.05 - zeta) / (4.0 + 32.0 * zeta), 0.0)
    eta2 = max(1.0 + (0.05 - zeta) / (0.08 + 1.6 * zeta), 0.55)
    return gamma, eta1, eta2


def gb50011_influence_coefficient(periods, alpha_max: float, Tg: float, damping: float = 0.05) -> np.ndarray:
    """GB 50011-2010 §5.1.5, Fig. 5.1.5: the seismic influence coefficient α(T) (in g).

    ``0 ≤ T < 0.1 s``: the straight rise from 0.45·α_max to η2·α_max,
    ``[0.45 + 10·(η2 − 0.45)·T]·α_max``; ``0.1 s ≤ T ≤ T_g``: ``η2·α_max``;
    ``T_g < T ≤ 5T_g``: ``(T_g/T)^γ·η2·α_max``; ``5T_g < T ≤ 6 s``:
    ``[η2·0.2^γ − η1·(T − 5T_g)]·α_max``.
    """
    T = _periods(periods, GB50011_MAX_PERIOD)
    gamma, eta1, eta2 = gb50011_damping_adjustment(damping)
    safe = np.where(T > 0.0, T, 1.0)  # keeps T = 0 out of the division of a branch it is not on
    branches = [
        (0.45 + 10.0 * (eta2 - 0.45) * T) * alpha_max,
        eta2 * alpha_max + 0.0 * T,
        (Tg / safe) ** gamma * eta2 * alpha_max,
    ]
    straight = (eta2 * 0.2**gamma - eta1 * (T - 5.0 * Tg)) * alpha_max
    return np.select([T < 0.1, T <= Tg, T <= 5.0 * Tg], branches, straight)


# ---------------------------------------------------------------------------------------------
# The spectrum object
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignSpectrum:
    """A target pseudo-acceleration spectrum ``Sa(T)`` (m/s²) of one damping ratio.

    ``label`` says which (e.g. "EC8 Type 1, ground C, a_g = 1.47 m/s², 5 % damping");
    ``damping`` the oscillator damping ratio the spectrum is for; ``period_range`` (s) where it
    is defined (outside it :meth:`pseudo_acceleration` refuses); ``parameters`` the values it
    was built from (S, T_B, α_max, T_g, …), SI; ``unverified`` the texts of :data:`UNVERIFIED`
    that apply, to print beside any output made from it.
    """

    label: str
    damping: float
    period_range: tuple[float, float]
    evaluate: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False)
    parameters: Mapping[str, object] = field(default_factory=dict)
    unverified: tuple[str, ...] = ()

    def pseudo_acceleration(self, periods) -> np.ndarray:
        """``Sa`` (m/s²) at ``periods`` (s, any shape, inside ``period_range``)."""
        T = np.asarray(periods, dtype=float)
        low, high = self.period_range
        bad = ~np.isfinite(T) | (T < low) | (T > high)
        if np.any(bad):
            value = float(T[bad].flat[0])
            raise InputError(f"period = {value!r}: expected a period in [{low:g}, {high:g}] s, "
                             f"where {self.label} is defined")
        return self.evaluate(T)

    __call__ = pseudo_acceleration


def _periods(periods, max_period: float) -> np.ndarray:
    T = np.asarray(periods, dtype=float)
    bad = ~np.isfinite(T) | (T < 0.0) | (T > max_period)
    if np.any(bad):
        raise InputError(f"period = {float(T[bad].flat[0])!r}: expected a period in [0, {max_period:g}] s")
    return T


def _choice(name: str, value, allowed, normalise=lambda v: v):
    try:
        key = normalise(value)
    except (TypeError, ValueError, AttributeError):
        key = None
    if key not in allowed:
        listed = ", ".join(str(a) for a in allowed)
        raise InputError(f"{name} = {value!r}: expected one of {listed}")
    return key


def _integer_choice(name: str, value, allowed):
    def normalise(v):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer, str)):
            raise TypeError
        return int(str(v).strip())
    return _choice(name, value, allowed, normalise)


def eurocode8(agR: float, ground_type: str, spectrum_type: int = 1, *, importance_factor: float = 1.0,
              damping: float = 0.05, component: str = "horizontal") -> DesignSpectrum:
    """The EN 1998-1 elastic spectrum (§3.2.2.2 horizontal, §3.2.2.3 vertical), in m/s².

    ``agR`` the reference peak ground acceleration on type A ground (m/s², > 0);
    ``importance_factor`` γ_I (> 0): the design ground acceleration is ``a_g = γ_I·a_gR``
    (§3.2.1(3)); ``ground_type`` "A" … "E" (Table 3.1; S1 and S2 need special studies and are
    not offered); ``spectrum_type`` 1 (surface-wave magnitude above 5.5) or 2 (§3.2.2.2(2)P);
    ``damping`` ζ (0.05 = 5 %, in (0, 0.3]) through η of Eq. (3.6); ``component`` "horizontal"
    (Tables 3.2/3.3) or "vertical" (Table 3.4, a_vg = 0.90·a_g for Type 1, 0.45·a_g for Type 2;
    the ground type does not enter). Defined for 0 ≤ T ≤ 4 s.
    """
    agR = check_number("agR", agR, minimum=0.0, include_minimum=False)
    gamma_I = check_number("importance_factor", importance_factor, minimum=0.0, include_minimum=False)
    kind = _integer_choice("spectrum_type", spectrum_type, (1, 2))
    ground = _choice("ground_type", ground_type, tuple(EC8_HORIZONTAL[1]), lambda v: v.strip().upper())
    component = _choice("component", component, ("horizontal", "vertical"), lambda v: v.strip().lower())
    eta = ec8_damping_correction(damping)
    ag = gamma_I * agR
    tables = ("EC8 Eqs. 3.2-3.6, 3.8-3.11",)
    if component == "horizontal":
        S, TB, TC, TD = EC8_HORIZONTAL[kind][ground]
        parameters = dict(ag=ag, S=S, TB=TB, TC=TC, TD=TD, eta=eta)
        evaluate = lambda T: ec8_horizontal_elastic(T, ag, S, TB, TC, TD, eta)  # noqa: E731
        tables = (f"EC8 Table 3.{1 + kind}",) + tables
    else:
        ratio, TB, TC, TD = EC8_VERTICAL[kind]
        parameters = dict(ag=ag, avg=ratio * ag, TB=TB, TC=TC, TD=TD, eta=eta)
        evaluate = lambda T: ec8_vertical_elastic(T, ratio * ag, TB, TC, TD, eta)  # noqa: E731
        tables = ("EC8 Table 3.4",) + tables
    parameters.update(agR=agR, importance_factor=gamma_I, ground_type=ground, spectrum_type=kind)
    label = (f"EC8 Type {kind} {component}" + (f", ground {ground}" if component == "horizontal" else "")
             + f", a_g = {ag:.4g} m/s², {100 * float(damping):g} % damping")
    return DesignSpectrum(label, float(damping), (0.0, EC8_MAX_PERIOD), evaluate, parameters,
                          tuple(UNVERIFIED[key] for key in tables))


def _gb50011_acceleration(intensity, basic_acceleration_g) -> float:
    """The design basic acceleration (g) from the intensity and/or the acceleration, consistent."""
    if intensity is None and basic_acceleration_g is None:
        raise InputError("intensity = None: expected 6, 7, 8 or 9, or give basic_acceleration_g "
                         "(0.05, 0.10, 0.15, 0.20, 0.30 or 0.40)")
    allowed = tuple(a for accelerations in GB50011_INTENSITY.values() for a in accelerations)
    if basic_acceleration_g is not None:
        value = check_number("basic_acceleration_g", basic_acceleration_g, minimum=0.0, include_minimum=False)
        match = [a for a in allowed if abs(value - a) <= 1e-6]
        if not match:
            raise InputError(f"basic_acceleration_g = {basic_acceleration_g!r}: expected one of "
                             f"{', '.join(f'{a:.2f}' for a in allowed)} (g)")
        acceleration = match[0]
    if intensity is not None:
        degree = _integer_choice("intensity", intensity, tuple(GB50011_INTENSITY))
        if basic_acceleration_g is None:
            return GB50011_INTENSITY[degree][0]
        if acceleration not in GB50011_INTENSITY[degree]:
            expected = " or ".join(f"{a:.2f}" for a in GB50011_INTENSITY[degree])
            raise InputError(f"basic_acceleration_g = {basic_acceleration_g!r}: expected {expected} (g) "
                             f"for intensity {degree}")
    return acceleration


def gb50011(*, site_class: str, group: int = 1, intensity: int | None = None,
            basic_acceleration_g: float | None = None, level: str = "frequent", damping: float = 0.05,
            component: str = "horizontal") -> DesignSpectrum:
    """The GB 50011-2010 design spectrum ``Sa = α(T)·g`` (§5.1.4-5.1.5, vertical §5.3), in m/s².

    ``intensity`` 6, 7, 8 or 9 and/or ``basic_acceleration_g`` the design basic acceleration in g
    (0.05, 0.10, 0.15, 0.20, 0.30, 0.40; 0.15 and 0.30 are the bracketed columns of intensities
    7 and 8); ``level`` "frequent" (多遇), "fortification" (设防) or "rare" (罕遇) earthquake:
    α_max of Table 5.1.4-1; ``group`` the design earthquake group 1-3 and ``site_class`` "I0",
    "I1", "II", "III", "IV": T_g of Table 5.1.4-2, plus 0.05 s for rare earthquakes (§5.1.4(2));
    ``damping`` ζ in (0, 0.3] (§5.1.5(2)). ``component`` "vertical": 0.65 times the horizontal
    curve (α_vmax = 0.65·α_max, §5.3.1) with T_g of group 1 whatever ``group`` is (§5.3.4).
    Defined for 0 ≤ T ≤ 6 s.
    """
    acceleration = _gb50011_acceleration(intensity, basic_acceleration_g)
    level = _choice("level", level, tuple(GB50011_ALPHA_MAX), lambda v: v.strip().lower())
    group = _integer_choice("group", group, tuple(GB50011_TG))
    site = _choice("site_class", site_class, GB50011_SITE_CLASSES, lambda v: v.strip().upper().replace("_", ""))
    component = _choice("component", component, ("horizontal", "vertical"), lambda v: v.strip().lower())
    damping = check_number("damping", damping, **DAMPING_RANGE)
    alpha_max = GB50011_ALPHA_MAX[level][acceleration]
    tg_group = GB50011_VERTICAL_GROUP if component == "vertical" else group
    Tg = GB50011_TG[tg_group][site] + (GB50011_RARE_TG_INCREASE if level == "rare" else 0.0)
    keys = ["GB50011 Table 5.1.4-1", "GB50011 Table 5.1.4-2", "GB50011 5.1.5"]
    if level == "rare":
        keys.append("GB50011 5.1.4 rare +0.05 s")
    if component == "vertical":
        alpha_max *= GB50011_VERTICAL_RATIO
        keys.append("GB50011 5.3.1/5.3.4 vertical")
    gamma, eta1, eta2 = gb50011_damping_adjustment(damping)
    parameters = dict(alpha_max=alpha_max, Tg=Tg, gamma=gamma, eta1=eta1, eta2=eta2,
                      basic_acceleration_g=acceleration, level=level, group=tg_group, site_class=site)
    label = (f"GB 50011 {component}, {acceleration:.2f} g {level}, group {tg_group}, site {site}, "
             f"{100 * damping:g} % damping")
    return DesignSpectrum(
        label, damping, (0.0, GB50011_MAX_PERIOD),
        lambda T: GRAVITY * gb50011_influence_coefficient(T, alpha_max, Tg, damping),
        parameters, tuple(UNVERIFIED[key] for key in keys))


# ---------------------------------------------------------------------------------------------
# A user table
# ---------------------------------------------------------------------------------------------

INTERPOLATIONS = ("loglog", "linear")


def tabulated(periods, pseudo_accelerations, *, damping: float = 0.05, interpolation: str = "loglog",
              label: str = "tabulated spectrum") -> DesignSpectrum:
    """A spectrum from a table of periods (s, strictly increasing) and ``Sa`` (m/s², ≥ 0).

    ``interpolation`` "loglog" (default): straight lines between the points in log T – log Sa,
    so that power laws such as Sa ∝ 1/T are reproduced exactly (needs T > 0 and Sa > 0);
    "linear": straight lines in T – Sa. Defined from the first to the last period (no
    extrapolation). ``damping`` the ratio the table is for, in (0, 1).
    """
    T = np.asarray(periods, dtype=float)
    Sa = np.asarray(pseudo_accelerations, dtype=float)
    how = _choice("interpolation", interpolation, INTERPOLATIONS, lambda v: v.strip().lower())
    damping = check_number("damping", damping, minimum=0.0, maximum=1.0, include_minimum=False,
                           include_maximum=False)
    if T.ndim != 1 or T.size < 2 or Sa.shape != T.shape:
        raise InputError(f"periods = {np.asarray(periods).tolist()!r}: expected a 1-D table of at least 2 periods, "
                         f"one pseudo-acceleration each ({Sa.size} given)")
    for name, values in (("periods", T), ("pseudo_accelerations", Sa)):
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            raise InputError(f"{name}[{bad}] = {float(values[bad])!r}: expected a finite number")
    steps = np.diff(T)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise InputError(f"periods[{i}] = {float(T[i])!r}: expected periods strictly increasing "
                         f"(previous {float(T[i - 1])!r} s)")
    if T[0] < 0.0:
        raise InputError(f"periods[0] = {float(T[0])!r}: expected a period >= 0 s")
    if np.any(Sa < 0.0):
        i = int(np.flatnonzero(Sa < 0.0)[0])
        raise InputError(f"pseudo_accelerations[{i}] = {float(Sa[i])!r}: expected a spectral acceleration >= 0 (m/s²)")
    if how == "loglog":
        if T[0] <= 0.0:
            raise InputError(f"periods[0] = {float(T[0])!r}: expected a period > 0 s for log-log interpolation "
                             "(or interpolation = 'linear')")
        if np.any(Sa <= 0.0):
            i = int(np.flatnonzero(Sa <= 0.0)[0])
            raise InputError(f"pseudo_accelerations[{i}] = {float(Sa[i])!r}: expected > 0 (m/s²) for log-log "
                             "interpolation (or interpolation = 'linear')")
        log_T, log_Sa = np.log(T), np.log(Sa)
        evaluate = lambda t: np.exp(np.interp(np.log(t), log_T, log_Sa))  # noqa: E731
    else:
        evaluate = lambda t: np.interp(t, T, Sa)  # noqa: E731
    table_T, table_Sa = T.copy(), Sa.copy()
    return DesignSpectrum(f"{label}, {100 * damping:g} % damping", damping, (float(T[0]), float(T[-1])),
                          evaluate, dict(periods=table_T, pseudo_accelerations=table_Sa, interpolation=how))


# ---------------------------------------------------------------------------------------------
# One entry point by code
# ---------------------------------------------------------------------------------------------

DESIGN_CODES = {"EC8": eurocode8, "GB50011": gb50011, "table": tabulated}
_CODE_SPELLINGS = {"EC8": "EC8", "EUROCODE8": "EC8", "EN1998-1": "EC8", "EN1998": "EC8",
                   "GB50011": "GB50011", "GB50011-2010": "GB50011", "TABLE": "table"}


def design_spectrum(code: str, **parameters) -> DesignSpectrum:
    """The spectrum of ``code`` ("EC8", "GB50011" or "table"; spaces and case ignored) built by
    :func:`eurocode8`, :func:`gb50011` or :func:`tabulated` from ``parameters``."""
    def normalise(v):
        return _CODE_SPELLINGS.get(v.replace(" ", "").replace("_", "").upper())
    key = _choice("code", code, tuple(DESIGN_CODES), normalise)
    try:
        return DESIGN_CODES[key](**parameters)
    except TypeError as error:  # a keyword the builder does not take
        raise InputError(f"code = {code!r}: {error}".replace("()", "")) from None
