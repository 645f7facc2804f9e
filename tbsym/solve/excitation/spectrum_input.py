"""The ``spectrum`` key of an earthquake table: a design spectrum as the earthquake's PSDs.

``[excitation.earthquake] spectrum = { code = "EC8", type = 1, ground = "C", ag = 0.15,
damping = 0.05, duration = 10.0 }`` gives the earthquake by its target pseudo-acceleration
spectrum instead of the Clough–Penzien parameters. Keys by ``code``:

- ``"EC8"`` (EN 1998-1, :func:`~tbsym.solve.excitation.design_spectra.eurocode8`): ``type`` 1 or 2
  (default 1), ``ground`` "A" … "E", ``ag`` the reference peak ground acceleration on type A
  ground **in g** (> 0), ``importance_factor`` γ_I (default 1);
- ``"GB50011"`` (GB 50011-2010, :func:`~tbsym.solve.excitation.design_spectra.gb50011`):
  ``site_class`` "I0", "I1", "II", "III", "IV", ``group`` 1–3 (default 1), ``intensity`` 6–9
  and/or ``basic_acceleration_g`` (g), ``level`` "frequent" (default), "fortification", "rare";
- ``"table"`` (:func:`~tbsym.solve.excitation.design_spectra.tabulated`): ``periods`` (s,
  strictly increasing) and ``sa`` (m/s², > 0), ``interpolation`` "loglog" (default) or "linear";

and for every code ``damping`` ζ of the spectrum (default 0.05), ``duration`` the strong-motion
duration s (s, > 0), ``vertical_ratio`` r: the vertical spectrum is r × the horizontal one (so
its PSD is r² × the lateral PSD). Without it the vertical spectrum is the code's own (EC8
Table 3.4, GB 50011 §5.3: 0.65 × horizontal with T_g of group 1); a ``"table"`` needs
``vertical_ratio``.

Duration and modulation are one thing said twice, so a case gives either: with ``duration``
alone the earthquake's modulation is Eq. (8) with the paper's rise (tb) and decay (c) and the
strong phase tc − tb = s; with ``modulation`` alone s = tc − tb; with both they must agree.

Each spectrum becomes the two-sided PSD whose implied spectrum under the earthquake's own
modulation (the record the PEM and the samples use: rise, strong phase, decay, then free
vibration) matches it (:func:`~tbsym.solve.excitation.spectrum_compatible.spectrum_compatible_psd`
with ``theory="modulated"``, on the earthquake's band), wrapped as a
:class:`~tbsym.solve.excitation.tabulated_psd.TabulatedPSD`; a modulation that never ends
(``"none"``, tc = inf or c = 0) is matched as a window of the duration. The earthquake keeps the
case's modulation, coherence, apparent velocity and band. Matches are cached per (spectrum,
band, modulation), so reading a case twice costs one match.

Every bad key is named by its path (``excitation.earthquake.spectrum.ground = 'F': expected one
of A, B, C, D, E``); a target no PSD can meet names the period where the iteration fails.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from tbsym.solve.excitation.design_spectra import (
    EC8_HORIZONTAL,
    GB50011_ALPHA_MAX,
    GB50011_INTENSITY,
    GB50011_SITE_CLASSES,
    GB50011_TG,
    GRAVITY,
    INTERPOLATIONS,
    DesignSpectrum,
    eurocode8,
    gb50011,
    tabulated,
)
from tbsym.solve.excitation.modulation import Modulation
from tbsym.solve.excitation.spectrum_compatible import (
    SpectrumCompatiblePSD,
    StrongPhaseWindow,
    spectrum_compatible_psd,
)
from tbsym.solve.excitation.tabulated_psd import TabulatedPSD
from tbsym.validation import Errors, InputError, check_table, key_path

CODES = ("EC8", "GB50011", "table")
_COMMON_KEYS = ("code", "damping", "duration", "vertical_ratio")
SPECTRUM_KEYS = {
    "EC8": _COMMON_KEYS + ("type", "ground", "ag", "importance_factor"),
    "GB50011": _COMMON_KEYS + ("site_class", "group", "intensity", "basic_acceleration_g", "level"),
    "table": _COMMON_KEYS + ("periods", "sa", "interpolation"),
}
DEFAULT_DAMPING = 0.05
#: Upper limit of ``ag`` (g): the largest ground accelerations ever recorded are about 4 g; a
#: larger value is a unit slip (m/s² for g).
MAX_AG = 5.0
# design_spectra's parameter names -> the case keys, for the messages of its builders
_RENAMED = {"pseudo_accelerations": "sa", "ground_type": "ground", "spectrum_type": "type"}


@dataclass(frozen=True, eq=False)
class SpectrumEarthquake:
    """An earthquake given by a design spectrum: the targets, their matched PSDs and the table.

    ``table`` the ``spectrum`` table as given, with its defaults filled in (for ``tbsym case``);
    ``horizontal`` and ``vertical`` the target :class:`DesignSpectrum` (``vertical`` None when by
    ``vertical_ratio``); ``lateral_match``, ``vertical_match`` the
    :class:`SpectrumCompatiblePSD` of each (``vertical_match`` None when by ratio);
    ``duration`` (s); ``vertical_ratio`` r or None.
    """

    table: dict
    horizontal: DesignSpectrum
    vertical: DesignSpectrum | None
    lateral_match: SpectrumCompatiblePSD
    vertical_match: SpectrumCompatiblePSD | None
    duration: float
    vertical_ratio: float | None = None
    unverified: tuple[str, ...] = field(default=())

    @property
    def lateral_psd(self) -> TabulatedPSD:
        """The lateral PSD (two-sided, m²/s³) on the match's nodes."""
        m = self.lateral_match
        return TabulatedPSD(m.omega, m.density, f"spectrum-compatible PSD of {self.horizontal.label}")

    @property
    def vertical_psd(self) -> TabulatedPSD:
        """The vertical PSD: its own match, or r² × the lateral PSD (Sa scales as sqrt(PSD))."""
        if self.vertical_match is None:
            lateral = self.lateral_psd
            return TabulatedPSD(lateral.omega, lateral.density * self.vertical_ratio**2,
                                f"{self.vertical_ratio:g}² × {lateral.label}")
        m = self.vertical_match
        return TabulatedPSD(m.omega, m.density, f"spectrum-compatible PSD of {self.vertical.label}")

    def vertical_target(self, periods) -> np.ndarray:
        """The vertical target Sa (m/s²) at ``periods`` (s)."""
        if self.vertical is None:
            return self.vertical_ratio * self.horizontal.pseudo_acceleration(periods)
        return self.vertical.pseudo_acceleration(periods)

    def summary(self) -> dict:
        """The derived numbers, SI, for printing: the iterations and largest ``|implied/target − 1|``
        of each match (over its matched periods in 0.1–4 s), the lateral RMS acceleration (m/s²)."""
        out = {"horizontal": self.horizontal.label, "duration_s": self.duration,
               "lateral_iterations": self.lateral_match.iterations,
               "lateral_max_relative_error": self.lateral_match.relative_error(),
               "lateral_rms_acceleration_m_s2": float(np.sqrt(self.lateral_match.variance()))}
        if self.vertical_match is not None:
            out.update(vertical=self.vertical.label, vertical_iterations=self.vertical_match.iterations,
                       vertical_max_relative_error=self.vertical_match.relative_error())
        else:
            out["vertical"] = f"{self.vertical_ratio:g} × horizontal"
        out["unverified"] = list(self.unverified)
        return out


def _plain_key(table: dict) -> tuple:
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in table.items()))


def read_spectrum(d, band, modulation=None, where: str = "earthquake.spectrum",
                  modulation_given: bool = False) -> SpectrumEarthquake:
    """The :class:`SpectrumEarthquake` of a ``spectrum`` table (module notes).

    ``band`` (rad/s) of the earthquake, on which the PSDs are matched; ``modulation`` the
    earthquake's envelope ge(t), for which the PSDs are matched when it ends (an Eq. (8)
    :class:`~tbsym.solve.excitation.modulation.Modulation` with a finite tc and c > 0; otherwise
    they are matched for a window of the duration); its strong phase tc − tb is the default
    duration, and when ``modulation_given`` (the case gave it) a ``duration`` must equal it.
    Raises one InputError naming every bad key by ``where.key``.
    """
    finite = isinstance(modulation, Modulation) and modulation.ends
    strong_phase = modulation.tc - modulation.tb if finite else None
    check_table(d, where)
    problems = Errors()
    code = d.get("code")
    spelled = {"EC8": "EC8", "EUROCODE8": "EC8", "GB50011": "GB50011", "GB50011-2010": "GB50011", "TABLE": "table"}
    canonical = spelled.get(str(code).replace(" ", "").replace("_", "").upper()) if isinstance(code, str) else None
    if canonical is None:
        shown = "missing" if "code" not in d else f"= {code!r}"
        raise InputError(f"{key_path(where, 'code')} {shown}: expected one of {', '.join(CODES)}")
    problems.keys(d, SPECTRUM_KEYS[canonical], where)
    table = {"code": canonical}
    damping = problems.number(d, "damping", where, DEFAULT_DAMPING, minimum=0.0, maximum=0.30,
                              include_minimum=False)
    table["damping"] = damping
    if "duration" in d:
        duration = problems.number(d, "duration", where, None, minimum=0.0, include_minimum=False,
                                   why="(s, the strong-motion duration)")
    elif strong_phase is None:
        problems.add(f"{key_path(where, 'duration')}: missing key; expected the strong-motion duration (s, > 0): "
                     "the modulation has no finite strong phase to take it from")
        duration = None
    else:
        duration = strong_phase
    if modulation_given and finite and duration is not None and abs(duration - strong_phase) > 1e-9:
        problems.add(f"{key_path(where, 'duration')} = {d['duration']!r}: expected the modulation's strong "
                     f"phase tc − tb = {strong_phase:g} s, or leave out one of the two (the PSD is matched "
                     "for the modulation the case runs with)")
    table["duration"] = duration
    ratio = problems.number(d, "vertical_ratio", where, None, minimum=0.0, include_minimum=False)
    if ratio is not None:
        table["vertical_ratio"] = ratio
    elif canonical == "table" and "vertical_ratio" not in d:
        problems.add(f"{key_path(where, 'vertical_ratio')}: missing key; expected the vertical/horizontal "
                     "spectrum ratio (> 0): a table has no code rule for the vertical component")
    builder = {"EC8": _ec8, "GB50011": _gb50011, "table": _table}[canonical]
    parameters = builder(d, problems, where, table, damping)
    problems.raise_if_any()
    envelope = modulation if finite else StrongPhaseWindow(float(duration))
    return _matched(canonical, _plain_key(parameters), ratio, float(duration), tuple(float(b) for b in band),
                    tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in table.items()), where, envelope)


def _required_name(d, key: str, where: str, names: tuple[str, ...], problems: Errors) -> str | None:
    """The value of the required ``key``, one of ``names`` in any case and spacing, upper-cased;
    None (recorded in ``problems``) when missing or not one of them."""
    value = d.get(key)
    if key not in d:
        problems.add(f"{key_path(where, key)}: missing key; expected one of {', '.join(names)}")
    elif not isinstance(value, str) or value.strip().upper() not in names:
        problems.add(f"{key_path(where, key)} = {value!r}: expected one of {', '.join(names)}")
    else:
        return value.strip().upper()
    return None


def _ec8(d, problems: Errors, where: str, table: dict, damping) -> dict:
    kind = problems.choice(d, "type", where, 1, (1, 2))
    ground = _required_name(d, "ground", where, tuple(EC8_HORIZONTAL[1]), problems)
    if "ag" not in d:
        problems.add(f"{key_path(where, 'ag')}: missing key; expected the reference peak ground acceleration "
                     f"in g (0 < ag <= {MAX_AG:g})")
    ag = problems.number(d, "ag", where, None, minimum=0.0, maximum=MAX_AG, include_minimum=False,
                         why="(g, the reference peak ground acceleration)")
    importance = problems.number(d, "importance_factor", where, 1.0, minimum=0.0, include_minimum=False)
    table.update(type=kind, ground=ground, ag=ag, importance_factor=importance)
    return dict(agR=None if ag is None else ag * GRAVITY, ground_type=ground, spectrum_type=kind,
                importance_factor=importance, damping=damping)


def _gb50011(d, problems: Errors, where: str, table: dict, damping) -> dict:
    site = _required_name(d, "site_class", where, GB50011_SITE_CLASSES, problems)
    group = problems.choice(d, "group", where, 1, tuple(GB50011_TG))
    level = problems.choice(d, "level", where, "frequent", tuple(GB50011_ALPHA_MAX))
    intensity = problems.choice(d, "intensity", where, None, tuple(GB50011_INTENSITY))
    accelerations = sorted({a for values in GB50011_INTENSITY.values() for a in values})
    acceleration = problems.number(d, "basic_acceleration_g", where, None, minimum=0.0, include_minimum=False)
    if intensity is None and acceleration is None and "intensity" not in d and "basic_acceleration_g" not in d:
        problems.add(f"{key_path(where, 'intensity')}: missing key; expected 6, 7, 8 or 9, or give "
                     f"basic_acceleration_g ({', '.join(f'{a:.2f}' for a in accelerations)} g)")
    table.update(site_class=site, group=group, level=level)
    if intensity is not None:
        table["intensity"] = intensity
    if acceleration is not None:
        table["basic_acceleration_g"] = acceleration
    return dict(site_class=site, group=group, intensity=intensity, basic_acceleration_g=acceleration,
                level=level, damping=damping)


def _table(d, problems: Errors, where: str, table: dict, damping) -> dict:
    lists = {}
    for key in ("periods", "sa"):
        value = d.get(key)
        if key not in d:
            problems.add(f"{key_path(where, key)}: missing key; expected a list of "
                         + ("periods (s, strictly increasing)" if key == "periods" else "spectral accelerations (m/s²)"))
        elif not isinstance(value, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                    for v in value):
            problems.add(f"{key_path(where, key)} = {value!r}: expected a list of numbers")
        else:
            lists[key] = [float(v) for v in value]
    how = problems.choice(d, "interpolation", where, "loglog", INTERPOLATIONS)
    table.update(periods=lists.get("periods"), sa=lists.get("sa"), interpolation=how)
    return dict(periods=lists.get("periods"), pseudo_accelerations=lists.get("sa"), interpolation=how,
                damping=damping)


def _renamed(message: str, where: str) -> str:
    for old, new in _RENAMED.items():
        if message.startswith(old):
            message = new + message[len(old):]
    if message.startswith("agR = "):  # the case gives ag in g
        return f"{key_path(where, 'ag')}: {message}"
    return key_path(where, message) if not message.startswith("target") else f"{where}: {message}"


@functools.lru_cache(maxsize=16)
def _matched(code: str, parameters: tuple, ratio, duration: float, band: tuple, table: tuple,
             where: str, modulation) -> SpectrumEarthquake:
    """Build and match the targets (cached: the case reader may read one table several times)."""
    args = {k: (list(v) if isinstance(v, tuple) else v) for k, v in parameters}
    try:
        if code == "EC8":
            horizontal = eurocode8(**args)
            vertical = None if ratio is not None else eurocode8(**args, component="vertical")
        elif code == "GB50011":
            horizontal = gb50011(**args)
            vertical = None if ratio is not None else gb50011(**args, component="vertical")
        else:
            horizontal = tabulated(args["periods"], args["pseudo_accelerations"], damping=args["damping"],
                                   interpolation=args["interpolation"], label="table")
            vertical = None
        lateral = spectrum_compatible_psd(horizontal, duration, band=band, modulation=modulation)
        vertical_match = None if vertical is None else spectrum_compatible_psd(vertical, duration, band=band,
                                                                              modulation=modulation)
    except InputError as error:
        raise InputError(_renamed(str(error), where)) from None
    unverified = tuple(dict.fromkeys(horizontal.unverified + (vertical.unverified if vertical else ())))
    return SpectrumEarthquake({k: (list(v) if isinstance(v, tuple) else v) for k, v in table}, horizontal,
                              vertical, lateral, vertical_match, duration, ratio, unverified)
