"""The one family of input checks: :class:`InputError`, typed checkers and a collector of errors.

Anything the user can fix (a bad case file, a bad parameter) raises :class:`InputError`; the CLI
prints its message on one line and exits with 2. Every message has one form::

    [file: ]field = value: expected what is allowed

the file (or another context, ``where``) when known, the field by its dotted path as the user
wrote it (``excitation.earthquake.omega_gh``, ``sites[1].foundations``), the offending value
with ``repr`` and what is allowed. A few messages that concern no single value (a missing key,
an unknown key, two keys that exclude each other) keep the path and say what is expected.

Two forms of the same checkers, with the same wording:

- one-shot functions that return the checked value or raise at once: :func:`check_number`,
  :func:`check_integer`, :func:`check_band`, :func:`check_choice`, :func:`check_boolean`,
  :func:`check_keys`, :func:`check_table`, :func:`check_values`, :func:`positive_finite`,
  :func:`require`;
- :class:`Errors`, which records every bad field of a file (``number``, ``integer``,
  ``boolean``, ``choice``, ``band``, ``keys``, ``delegate`` to a nested validator), hands back a
  usable fallback so that checking goes on, and raises one InputError listing them all
  (:meth:`Errors.raise_if_any`): ``file: N invalid field(s): first; second; …``, or the fields
  joined by ``"; "`` alone when the collector has no file (a nested table). The error keeps the
  fields apart in ``error.problems`` so that an enclosing collector can count and list them.

This module imports nothing of tbsym (and not NumPy at import time), so every layer can use it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

__all__ = [
    "InputError",
    "Errors",
    "key_path",
    "check_number",
    "check_integer",
    "check_band",
    "check_choice",
    "check_boolean",
    "check_keys",
    "check_table",
    "check_values",
    "positive_finite",
    "require",
]

_INFINITY_WORDS = ("inf", "+inf", "infinity")


class InputError(ValueError):
    """Bad user input. The message names the file or field, the value and what is allowed.

    ``problems``: the one-line messages of the fields it reports (one for a one-shot check);
    ``where``: the file or context that :class:`Errors` was given ("" when none).
    """

    def __init__(self, message: str = "", *, problems=(), where: str = ""):
        super().__init__(message)
        self.problems = tuple(problems) or (str(message),)
        self.where = where


def require(condition: bool, message: str) -> None:
    """Raise :class:`InputError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise InputError(message)


def key_path(where: str, key) -> str:
    """The dotted path of ``key`` in the table at ``where`` (``excitation.earthquake.omega_gh``)."""
    return f"{where}.{key}" if where else str(key)


def _prefixed(where: str, message: str) -> str:
    return f"{where}: {message}" if where else message


def _fail(where: str, message: str):
    raise InputError(_prefixed(where, message))


# ---------------------------------------------------------------------------------------
# One-shot checks
# ---------------------------------------------------------------------------------------


def _allowed_range(kind: str, minimum, maximum, include_minimum: bool, include_maximum: bool,
                   allow_infinite: bool = False) -> str:
    """``a number in [0, 1)``, ``a finite number > 0``, ``an integer >= 2``, ``a number > 0 or inf``."""
    if minimum is not None and maximum is not None:
        left = "[" if include_minimum else "("
        right = "]" if include_maximum else ")"
        return f"{kind} in {left}{minimum:g}, {maximum:g}{right}"
    bound = ""
    if minimum is not None:
        bound += f" {'>=' if include_minimum else '>'} {minimum:g}"
    if maximum is not None:
        bound += f" {'<=' if include_maximum else '<'} {maximum:g}"
    if kind != "a number":
        return f"{kind}{bound}"
    return f"a number{bound} or inf" if allow_infinite else f"a finite number{bound}"


def _inside(number: float, minimum, maximum, include_minimum: bool, include_maximum: bool) -> bool:
    if minimum is not None and (number < minimum or (number == minimum and not include_minimum)):
        return False
    if maximum is not None and (number > maximum or (number == maximum and not include_maximum)):
        return False
    return True


def check_number(
    name: str,
    value,
    where: str = "",
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    include_minimum: bool = True,
    include_maximum: bool = True,
    allow_infinite: bool = False,
    text: bool = False,
    why: str = "",
) -> float:
    """``value`` as a float inside the stated range, else :class:`InputError`.

    ``name``: the field's full path; ``where``: the file or context put in front. ``minimum`` and
    ``maximum`` bound the value, inclusive unless ``include_minimum``/``include_maximum`` are
    False. ``allow_infinite`` admits +inf (and the strings "inf", "+inf", "infinity"); ``text``
    also reads a number written as text (a command-line argument). ``why`` ends the message
    (``for a double barrier |y| > b``). Never True/False, never NaN.
    """
    allowed = _allowed_range("a number", minimum, maximum, include_minimum, include_maximum, allow_infinite)
    message = f"{name} = {value!r}: expected {allowed}" + (f" {why}" if why else "")
    if isinstance(value, bool):
        _fail(where, message)
    if isinstance(value, str) and not text:
        if not (allow_infinite and value.strip().lower() in _INFINITY_WORDS):
            _fail(where, message)
        value = math.inf
    try:
        number = float(value)
    except (TypeError, ValueError):
        _fail(where, message)
    if math.isnan(number) or (math.isinf(number) and not (allow_infinite and number > 0)):
        _fail(where, message)
    if not _inside(number, minimum, maximum, include_minimum, include_maximum):
        _fail(where, message)
    return number


def check_integer(name: str, value, minimum: int | None = None, where: str = "", *, maximum: int | None = None,
                  accept_float: bool = False) -> int:
    """``value`` as an int in ``[minimum, maximum]`` (either may be None), else :class:`InputError`
    (``NAME = VALUE: expected an integer >= MIN``). NumPy integers count; True/False never do;
    ``accept_float`` also takes a float of whole value (2.0), as some API arguments are computed."""
    message = f"{name} = {value!r}: expected " + _allowed_range("an integer", minimum, maximum, True, True)
    whole = accept_float and isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer()
    if isinstance(value, bool) or not (isinstance(value, numbers.Integral) or whole):
        _fail(where, message)
    number = int(value)
    if not _inside(number, minimum, maximum, True, True):
        _fail(where, message)
    return number


def check_band(band, name: str = "band", where: str = "") -> tuple[float, float]:
    """``band`` as ``(low, high)`` with ``0 <= low < high < inf`` (a frequency band, rad/s or rad/m),
    else :class:`InputError`."""
    message = f"{name} = {band!r}: expected [low, high] with 0 <= low < high, both finite"
    if isinstance(band, (str, bytes)) or not hasattr(band, "__len__") or len(band) != 2:
        _fail(where, message)
    if any(isinstance(b, bool) for b in band):
        _fail(where, message)
    try:
        low, high = float(band[0]), float(band[1])
    except (TypeError, ValueError):
        _fail(where, message)
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low < high):
        _fail(where, message)
    return low, high


def check_choice(name: str, value, allowed, where: str = "", *, shown: str = ""):
    """``value`` if it is one of the names ``allowed``, else :class:`InputError` listing them
    (``shown``: the list as the message prints it, e.g. with what each name means)."""
    names = tuple(allowed)
    try:
        known = (isinstance(value, str) or not all(isinstance(a, str) for a in names)) and value in names
    except TypeError:  # an unhashable value tested against a mapping's keys
        known = False
    if not known:
        _fail(where, f"{name} = {value!r}: expected one of {shown or ', '.join(map(str, names))}")
    return value


def check_boolean(name: str, value, where: str = "") -> bool:
    """``value`` if it is True or False (a TOML boolean), else :class:`InputError`."""
    if not isinstance(value, bool):
        _fail(where, f"{name} = {value!r}: expected true or false")
    return value


def check_table(value, where: str = "") -> Mapping:
    """``value`` if it is a table (a mapping), else :class:`InputError` naming it by ``where``."""
    if not isinstance(value, Mapping):
        raise InputError(f"{where or 'table'} = {value!r}: expected a table")
    return value


def _unknown_keys(table: Mapping, allowed, where: str, what: str) -> list[str]:
    allowed = tuple(allowed)
    return [f"{key_path(where, key)}: unknown {what}; allowed {', '.join(allowed)}"
            for key in table if key not in allowed]


def check_keys(d, allowed, where: str = "", *, what: str = "key") -> Mapping:
    """``d`` if it is a table of ``allowed`` keys only; else :class:`InputError` naming every unknown
    key by its path (``case.b: unknown key; allowed a``), one field each."""
    check_table(d, where)
    problems = _unknown_keys(d, allowed, where, what)
    if problems:
        raise InputError("; ".join(problems), problems=problems)
    return d


def check_values(name: str, value, where: str = "", *, minimum: float | None = None,
                 include_minimum: bool = True, why: str = ""):
    """``value`` (a number or an array of them) as a float NumPy array, every entry finite and
    above ``minimum`` (when given), else :class:`InputError` (``why`` ends the message)."""
    import numpy as np  # here, not at import: `import tbsym` stays free of NumPy

    allowed = _allowed_range("a number", minimum, None, include_minimum, True)
    message = f"{name} = {value!r}: expected {allowed}" + (f" {why}" if why else "")
    if isinstance(value, bool):
        _fail(where, message)
    try:
        values = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(where, message)
    if not np.all(np.isfinite(values)):
        _fail(where, message)
    if minimum is not None and np.any(values < minimum if include_minimum else values <= minimum):
        _fail(where, message)
    return values


def positive_finite(name: str, value, where: str = "") -> float:
    """``value`` as a float if it is a finite number > 0 (a number written as text counts), else
    :class:`InputError` naming ``name``: ``NAME = VALUE: expected a finite number > 0``."""
    return check_number(name, value, where, minimum=0.0, include_minimum=False, text=True)


# ---------------------------------------------------------------------------------------
# Every error of a file
# ---------------------------------------------------------------------------------------


class Errors:
    """The bad fields of one file (``where``: its path, "<memory>", or "" for a nested table),
    raised together as one :class:`InputError` by :meth:`raise_if_any`.

    The table checkers take the table, the key and the path of the table (``"train"``), and
    return the checked value, or ``default`` when the key is absent or bad (its message kept), so
    that the rest of the file is still checked.
    """

    def __init__(self, where: str = ""):
        self.where = where
        self.items: list[str] = []

    def __len__(self) -> int:
        return len(self.items)

    def add(self, message: str) -> None:
        """Record one bad field: ``path = value: expected …``."""
        self.items.append(message)

    def extend(self, error: InputError, prefix: str = "") -> None:
        """Record every field ``error`` reports, each after ``prefix: `` when given."""
        for problem in getattr(error, "problems", (str(error),)):
            self.add(_prefixed(prefix, problem))

    def delegate(self, function, *args, prefix: str = "", **kwargs):
        """``function(*args, **kwargs)``, or None with every field its InputError reports recorded
        (after ``prefix``), so that a nested validator's errors join this file's."""
        try:
            return function(*args, **kwargs)
        except InputError as error:
            self.extend(error, prefix)
            return None

    check = delegate

    def _checked(self, function, default, *args, **kwargs):
        try:
            return function(*args, **kwargs)
        except InputError as error:
            self.extend(error)
            return default

    def number(self, table: Mapping, key: str, path: str, default, **limits):
        """``table[key]`` checked by :func:`check_number` (same keywords) under ``path.key``; the value
        as written (an int stays an int, "inf" becomes math.inf)."""
        if key not in table:
            return default
        value = table[key]
        checked = self._checked(check_number, None, key_path(path, key), value, **limits)
        if checked is None:
            return default
        return value if isinstance(value, (int, float)) and not isinstance(value, bool) else checked

    def integer(self, table: Mapping, key: str, path: str, default, minimum: int | None = None, *,
                maximum: int | None = None):
        """``table[key]`` checked by :func:`check_integer` under ``path.key``."""
        if key not in table:
            return default
        return self._checked(check_integer, default, key_path(path, key), table[key], minimum, maximum=maximum)

    def boolean(self, table: Mapping, key: str, path: str, default):
        """``table[key]`` checked by :func:`check_boolean` under ``path.key``."""
        if key not in table:
            return default
        return self._checked(check_boolean, default, key_path(path, key), table[key])

    def choice(self, table: Mapping, key: str, path: str, default, allowed, *, shown: str = ""):
        """``table[key]`` checked by :func:`check_choice` under ``path.key``."""
        if key not in table:
            return default
        return self._checked(check_choice, default, key_path(path, key), table[key], allowed, shown=shown)

    def band(self, table: Mapping, key: str, path: str, default):
        """``table[key]`` checked by :func:`check_band` under ``path.key``."""
        if key not in table:
            return default
        return self._checked(check_band, default, table[key], key_path(path, key))

    def keys(self, table, allowed, path: str, *, what: str = "key") -> Mapping:
        """``table`` with every unknown key recorded (:func:`check_keys`); {} when it is not a table."""
        if not isinstance(table, Mapping):
            self.extend(InputError(f"{path or 'table'} = {table!r}: expected a table"))
            return {}
        for problem in _unknown_keys(table, allowed, path, what):
            self.add(problem)
        return table

    def raise_if_any(self) -> None:
        """Raise one InputError listing every recorded field, if there is any."""
        if not self.items:
            return
        fields = "; ".join(self.items)
        message = f"{self.where}: {len(self.items)} invalid field(s): {fields}" if self.where else fields
        raise InputError(message, problems=self.items, where=self.where)
