"""Reading recorded ground accelerations into a :class:`GroundRecord` (m/s²), refusing the ones
no earthquake can have produced.

Formats, told apart by the extension (``.csv``, ``.at2``; any case) or else by the content (an
AT2 file states ``NPTS`` on its 4th line):

* CSV: a header row naming the columns ``time`` (s), ``lateral`` and ``vertical`` (in ``units``),
  one sample per row, times from 0 in a uniform step. Both components in one file.
* PEER NGA ``.AT2``: four header lines (the 3rd describing the series, e.g. ``ACCELERATION TIME
  SERIES IN UNITS OF G``; the 4th giving the sample count and step, ``NPTS=  5590, DT=   .0050
  SEC``, or in the older PEER layout ``3930    0.01000    NPTS, DT``), then the accelerations in
  g, several per line, the first at t = 0. One component per file: the ``lateral`` file and/or
  the ``vertical`` file of :func:`read_ground_motion`; a component not given is zero.

Units: ``m/s2`` (the default for CSV), ``g`` (standard gravity, 9.80665 m/s² exactly, as
defined by the 3rd CGPM in 1901 and used by the PEER database) or ``gal`` (cm/s², 0.01 m/s²).
``scale`` multiplies the record after the unit conversion, e.g. to scale it to a target spectrum.

Bound: after the units and the scale, no sample may exceed :data:`PEAK_BOUND` = 5 g (49.03 m/s²)
in magnitude. The largest ground accelerations ever recorded are about 4 g (about 3.9 g vertical
at station IWTH25 in the 2008 Iwate–Miyagi earthquake; horizontal peaks stay near 3 g or below),
so a larger peak is a unit mix-up (a record in gal read as m/s² is 100 times too large) or a
corrupt value; refused at reading, it names its file and line instead of overflowing in the
integration. A weak record in gal read as m/s² (peak below 49 gal) cannot be told from a strong
one and passes.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tbsym.validation import InputError, positive_finite

STANDARD_GRAVITY = 9.80665  # m/s², exact by definition (3rd CGPM, 1901)
UNITS = {"m/s2": 1.0, "g": STANDARD_GRAVITY, "gal": 0.01}  # m/s² per unit
UNIT_LABELS = {"m/s2": "m/s²", "g": "g", "gal": "gal (cm/s²)"}
UNIT_SPELLINGS = {
    "m/s2": "m/s2", "m/s^2": "m/s2", "m/s²": "m/s2", "m/s/s": "m/s2",
    "g": "g",
    "gal": "gal", "cm/s2": "gal", "cm/s^2": "gal", "cm/s²": "gal", "cm/s/s": "gal",
}
PEAK_BOUND_G = 5.0  # see the module docstring: about 4 g is the largest ever recorded
PEAK_BOUND = PEAK_BOUND_G * STANDARD_GRAVITY  # m/s²

GROUND_COLUMNS = ("time", "lateral", "vertical")
GROUND_UNITS = {"time": "s", "lateral": "m/s^2", "vertical": "m/s^2"}
COMPONENTS = ("lateral", "vertical")
MIN_ROWS = 4  # four-point cubic interpolation / cubic spline
STEP_TOLERANCE = 1e-6  # relative: uniform steps, whole multiples, equal steps of two components
AT2_HEADER_LINES = 4
AT2_EXAMPLE = "NPTS=  5590, DT=   .0050 SEC"
# PEER's other series files: refused by extension with a pointer to the acceleration file
OTHER_PEER_SERIES = {".vt2": "velocity", ".dt2": "displacement"}


@dataclass(frozen=True)
class GroundRecord:
    """A recorded ground acceleration of the left abutment: ``dt`` (s) the uniform step from t = 0;
    ``acceleration`` (2, nt) lateral and vertical, m/s²; ``source`` the file(s) it came from (with
    the units and scale when they are not m/s² and 1)."""

    dt: float
    acceleration: np.ndarray
    source: str = "<memory>"

    @property
    def duration(self) -> float:
        """Length of the record (s)."""
        return self.dt * (self.acceleration.shape[1] - 1)


# --------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------


def _read_lines(path: Path, what: str, encoding: str = "utf-8-sig", errors: str = "strict") -> list[str]:
    try:
        with open(path, newline="", encoding=encoding, errors=errors) as handle:
            return list(handle)
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what} file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory; expected a {what} file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read the {what} file: {error}") from None


def _finite(text: str, where: str, unit: str) -> float:
    """``text`` as a finite float; InputError beginning with ``where`` (file, line, field) otherwise."""
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where}{text!r} is not a number ({unit})") from None
    if not math.isfinite(value):
        raise InputError(f"{where}{text}; expected a finite number ({unit})")
    return value


def read_columns(path, columns: tuple[str, ...], units: dict[str, str], what: str):
    """Named float columns of a CSV file with a header row (names case-insensitive, other columns
    ignored, blank lines and lines starting with ``#`` skipped): ``({name: (n,) array}, line
    numbers of the data rows)``. Every value must be a finite number; InputError naming the file,
    the line and the column otherwise."""
    path = Path(path)
    expected = ", ".join(f"{c} ({units[c]})" for c in columns)
    # utf-8-sig: a spreadsheet's byte-order mark is not part of the first column's name
    lines = [(number, line) for number, line in enumerate(_read_lines(path, what), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: empty {what} file; expected a header row {', '.join(columns)} and data rows")
    rows = list(csv.reader(line for _, line in lines))
    header = [name.strip().lower() for name in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}; expected a header row with {expected}")
    duplicated = sorted({c for c in columns if header.count(c) > 1})
    if duplicated:
        raise InputError(f"{path}: column(s) {', '.join(duplicated)} appear more than once in the header")
    index = {c: header.index(c) for c in columns}
    values = np.empty((len(rows) - 1, len(columns)))
    for r, (row, (number, _)) in enumerate(zip(rows[1:], lines[1:])):
        if len(row) != len(header):
            raise InputError(f"{path} line {number}: {len(row)} fields; expected {len(header)} as in the header")
        for j, c in enumerate(columns):
            values[r, j] = _finite(row[index[c]].strip(), f"{path} line {number}: {c} = ", units[c])
    if values.shape[0] < MIN_ROWS:
        raise InputError(f"{path}: {values.shape[0]} data rows; expected at least {MIN_ROWS}")
    return {c: values[:, j] for j, c in enumerate(columns)}, [number for number, _ in lines[1:]]


def strictly_increasing(path, name: str, values: np.ndarray, lines: list[int], unit: str) -> None:
    """InputError naming the file and the first line where ``values`` does not increase."""
    steps = np.diff(values)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InputError(
            f"{path} line {lines[k]}: {name} = {values[k]:g} {unit} after {values[k - 1]:g} {unit}; "
            f"expected strictly increasing {name}"
        )


def _uniform_step(path, time: np.ndarray, lines: list[int]) -> float:
    strictly_increasing(path, "time", time, lines, "s")
    first = time[1] - time[0]
    if abs(time[0]) > STEP_TOLERANCE * first:
        raise InputError(
            f"{path} line {lines[0]}: time = {time[0]:g} s; expected the record to start at 0 s "
            "(the earthquake starts with the analysis)"
        )
    off = np.flatnonzero(np.abs(np.diff(time) - first) > STEP_TOLERANCE * first)
    if off.size:
        k = int(off[0]) + 1
        raise InputError(
            f"{path} line {lines[k]}: time step {time[k] - time[k - 1]:.9g} s; expected a uniform step "
            f"({first:.9g} s as between the first two rows)"
        )
    return float((time[-1] - time[0]) / (time.size - 1))


# --------------------------------------------------------------------------------------------
# PEER NGA AT2
# --------------------------------------------------------------------------------------------

_NPTS = re.compile(r"\bNPTS\s*=\s*([^,\s]+)", re.IGNORECASE)
_DT = re.compile(r"\bDT\s*=\s*([^,\s]+)", re.IGNORECASE)
_OLD_LAYOUT = re.compile(r"^\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT\b", re.IGNORECASE)
_UNITS_OF = re.compile(r"\bUNITS\s+OF\s+([^\s.,;]+)", re.IGNORECASE)


@dataclass(frozen=True)
class At2Component:
    """One PEER AT2 component as written: ``dt`` (s), ``values`` (npts,) in g, ``lines`` (npts,)
    the file line of each value."""

    dt: float
    values: np.ndarray
    lines: np.ndarray


def read_at2(path, what: str = "ground-motion") -> At2Component:
    """The samples (g) and step (s) of a PEER NGA AT2 file (module docstring); InputError naming
    the file and line for a malformed header, a value that is not a finite number, or a count of
    values other than the header's NPTS."""
    path = Path(path)
    # station names in some headers are not UTF-8; only numbers are read from the file
    text = _read_lines(path, what, encoding="utf-8", errors="replace")
    if len(text) < AT2_HEADER_LINES:
        raise InputError(
            f"{path} line {len(text)}: the file ends inside the AT2 header; expected 4 header lines, "
            f"the 4th like {AT2_EXAMPLE!r}, then the accelerations in g"
        )
    description = text[2].strip()
    for kind, suffix in (("velocity", "VT2"), ("displacement", "DT2")):
        if kind.upper() in description.upper() and "ACCELERATION" not in description.upper():
            raise InputError(
                f"{path} line 3: {description!r} is a {kind} series (PEER {suffix}); expected the "
                "acceleration series (.AT2, in g)"
            )
    stated = _UNITS_OF.search(description)
    if stated and stated.group(1).upper() != "G":
        raise InputError(
            f"{path} line 3: units of {stated.group(1)}; expected a PEER acceleration record in G"
        )
    npts_text, dt_text = _npts_dt(path, text[3])
    try:
        npts = int(npts_text)
    except ValueError:
        npts = -1
    if npts < MIN_ROWS:
        raise InputError(f"{path} line 4: NPTS = {npts_text}; expected a whole number of samples ≥ {MIN_ROWS}")
    try:
        dt = positive_finite("DT", dt_text)
    except InputError:
        raise InputError(f"{path} line 4: DT = {dt_text}; expected a time step > 0 (s)") from None
    values, lines = [], []
    for number, line in enumerate(text[AT2_HEADER_LINES:], start=AT2_HEADER_LINES + 1):
        for token in line.split():
            values.append(_finite(token, f"{path} line {number}: ", "acceleration, g"))
            lines.append(number)
    if len(values) != npts:
        where = f"on lines {lines[0]}–{lines[-1]}" if values else "after it"
        raise InputError(
            f"{path} line 4: NPTS = {npts} but {len(values)} values follow {where}; expected as many "
            "values as NPTS (a truncated or edited file?)"
        )
    return At2Component(dt, np.array(values), np.array(lines))


def _npts_dt(path, line: str) -> tuple[str, str]:
    npts, dt = _NPTS.search(line), _DT.search(line)
    if npts and dt:
        return npts.group(1), dt.group(1)
    old = _OLD_LAYOUT.match(line)
    if old:
        return old.group(1), old.group(2)
    raise InputError(f"{path} line 4: {line.strip()!r}; expected the AT2 header's NPTS and DT, like {AT2_EXAMPLE!r}")


# --------------------------------------------------------------------------------------------
# Format, units, bound
# --------------------------------------------------------------------------------------------


def record_format(path) -> str:
    """``"csv"`` or ``"at2"``: by the extension, else by whether the 4th line states NPTS."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in OTHER_PEER_SERIES:
        raise InputError(
            f"{path}: a PEER {OTHER_PEER_SERIES[suffix]} series; expected the acceleration record (.AT2, in g)"
        )
    if suffix in (".at2", ".csv"):
        return suffix[1:]
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            head = [handle.readline() for _ in range(AT2_HEADER_LINES)]
    except OSError:
        return "csv"  # the CSV reader reports the file
    return "at2" if "NPTS" in head[-1].upper() else "csv"


def canonical_units(units: str) -> str:
    """``m/s2``, ``g`` or ``gal`` for any accepted spelling; InputError otherwise."""
    key = str(units).strip().lower()
    if key not in UNIT_SPELLINGS:
        raise InputError(f"units = {units!r}: expected one of m/s2, g (9.80665 m/s²), gal (cm/s²)")
    return UNIT_SPELLINGS[key]


def _check_peak(path, components, units: str, scale: float, at2: bool) -> None:
    """InputError naming the line of the largest sample if it exceeds PEAK_BOUND after ``units``
    and ``scale``. ``components``: (name, raw values, their line numbers) each."""
    name, raw, line = max(
        ((name, float(values[k]), int(lines[k])) for name, values, lines in components
         for k in [int(np.argmax(np.abs(values)))]),
        key=lambda item: abs(item[1]),
    )
    factor = UNITS[units]
    # Python floats: an absurd value overflows to inf here without a numpy warning
    peak = abs(raw) * factor * scale
    if peak <= PEAK_BOUND:
        return
    label = UNIT_LABELS[units]
    written = f"{name} = {raw:.6g} {label}" if name else f"{raw:.6g} {label}"
    if factor == 1.0 and scale == 1.0:
        value = written
    else:
        converted = f"{math.copysign(peak, raw):.4g} m/s²" if math.isfinite(peak) else "beyond the floating-point range"
        value = f"{written}{f' × {scale:g}' if scale != 1.0 else ''} ({converted})"
    raise InputError(
        f"{path} line {line}: {value} is over the {PEAK_BOUND:.4g} m/s² ({PEAK_BOUND_G:g} g) bound on ground "
        f"acceleration (the largest recorded are about 4 g); {_suggestion(abs(raw), units, scale, at2)}"
    )


def _suggestion(raw_peak: float, units: str, scale: float, at2: bool) -> str:
    """What the record more likely is: the first reading, from the nearest unit down, that brings
    its peak within the bound."""
    if scale != 1.0 and raw_peak * UNITS[units] <= PEAK_BOUND:
        return f"unscaled it peaks at {raw_peak * UNITS[units]:.4g} m/s²: check --scale {scale:g}"
    readings = [("m/s2", "m/s²", "--units m/s2"), ("gal", "gal (cm/s²)", "--units gal"),
                ("mm", "mm/s²", "--units m/s2 --scale 0.001")]
    factors = {**UNITS, "mm": 0.001}
    for key, label, hint in readings:
        if factors[key] < UNITS[units] and raw_peak * factors[key] * scale <= PEAK_BOUND:
            if at2:
                return f"looks like {label}, not g: check the file (an AT2 record is in g)"
            return f"looks like {label}: try {hint}"
    return "no unit makes it a plausible ground acceleration: check the value"


def _described(path, units: str, scale: float, direction: str = "") -> str:
    notes = [direction] if direction else []
    if not direction and units != "m/s2":
        notes.append(f"in {units}")
    if scale != 1.0:
        notes.append(f"× {scale:g}")
    return f"{path} ({', '.join(notes)})" if notes else str(path)


# --------------------------------------------------------------------------------------------
# The record
# --------------------------------------------------------------------------------------------


def read_ground_motion(path=None, *, vertical=None, units: str | None = None, scale=1.0) -> GroundRecord:
    """A :class:`GroundRecord` (m/s²) from a CSV or PEER AT2 file (module docstring).

    ``path``: a CSV file (columns time, lateral, vertical) or an AT2 file, then the lateral
    component. ``vertical``: an AT2 file of the vertical component, beside an AT2 ``path`` or
    alone; two components must share their step, and the shorter is zero after its end (as the
    ground is after a record). ``units`` of a CSV file: ``m/s2`` (default), ``g`` or ``gal``;
    AT2 files are in g. ``scale``: a factor > 0 applied after the units. InputError naming the
    file and line for malformed files and for a sample above :data:`PEAK_BOUND`."""
    scale = positive_finite("scale", scale)
    units = canonical_units(units) if units is not None else None
    if path is None and vertical is None:
        raise InputError("no ground-motion record given; expected a CSV or AT2 file")
    kind = record_format(path) if path is not None else "at2"
    if vertical is not None:
        if record_format(vertical) != "at2":
            raise InputError(
                f"{vertical}: the vertical file must be a one-component PEER AT2 record; a CSV record "
                "gives both components (columns lateral, vertical) in one file"
            )
        if kind != "at2":
            raise InputError(
                f"{path}: a CSV record gives both components; a separate vertical file ({vertical}) goes "
                "with an AT2 record of the lateral component"
            )
    if kind == "csv":
        return _read_csv_record(Path(path), units or "m/s2", scale)
    if units not in (None, "g"):
        raise InputError(
            f"units {units}: {path if path is not None else vertical} is a PEER AT2 record, in g by its "
            "format; --units applies to CSV records (a factor goes in --scale)"
        )
    parts = {d: (Path(p), read_at2(p)) for d, p in zip(COMPONENTS, (path, vertical)) if p is not None}
    for source, part in parts.values():
        _check_peak(source, [("", part.values, part.lines)], "g", scale, at2=True)
    (first, a), *rest = parts.values()
    for other, b in rest:
        if abs(b.dt - a.dt) > STEP_TOLERANCE * a.dt:
            raise InputError(
                f"{other} line 4: DT = {b.dt:.9g} s but {first} has DT = {a.dt:.9g} s; expected the lateral "
                "and vertical components sampled at the same step"
            )
    acceleration = np.zeros((2, max(part.values.size for _, part in parts.values())))
    for direction, (_, part) in parts.items():
        acceleration[COMPONENTS.index(direction), : part.values.size] = part.values * STANDARD_GRAVITY * scale
    source = ", ".join(_described(p, "g", scale if len(parts) == 1 else 1.0, d) for d, (p, _) in parts.items())
    if len(parts) > 1 and scale != 1.0:
        source += f", × {scale:g}"
    return GroundRecord(a.dt, acceleration, source)


def _read_csv_record(path: Path, units: str, scale: float) -> GroundRecord:
    """The times must start at 0, increase strictly and be uniform; InputError naming the file
    and line otherwise."""
    label = "m/s^2" if units == "m/s2" else units
    data, lines = read_columns(path, GROUND_COLUMNS, {**GROUND_UNITS, "lateral": label, "vertical": label},
                               "ground-motion")
    h = _uniform_step(path, data["time"], lines)
    _check_peak(path, [(c, data[c], lines) for c in COMPONENTS], units, scale, at2=False)
    # within the bound, so neither product overflows
    acceleration = np.vstack([data[c] for c in COMPONENTS]) * UNITS[units] * scale
    return GroundRecord(h, acceleration, _described(path, units, scale))
