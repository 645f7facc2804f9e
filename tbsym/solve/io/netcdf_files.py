"""The netCDF files tbsym writes (``results.nc``, ``history.nc``, ``sweep.nc``): their common CF
attributes and units, writing them, and reading them with the toolkit's error conventions.

Writing (:func:`write_netcdf`): netCDF4/HDF5 through xarray's h5netcdf engine, every numeric
variable but the dimension coordinates gzip-compressed (level 1) with the shuffle filter,
strings as variable-length strings, no ``_FillValue`` on coordinates nor on data variables
without missing values (a data variable that holds NaN, e.g. the padding of ``sweep.nc``, keeps NaN as its fill value). HDF5 keeps no
object time stamps here (h5py creates datasets without ``track_times``), so a file depends on its
content, h5py and HDF5 alone: two writes of the same Dataset are byte-identical.

CF attributes (:func:`cf_attributes`): ``Conventions`` (CF-1.10), ``title``, ``source`` (tbsym
and its version), ``references`` (the paper), ``history`` — which names what wrote the file but
carries no time stamp, on purpose: ``results.nc`` is promised byte-identical for the same case
and tbsym version (the wall time of a run is in ``summary.json``).

Units (:func:`udunits`, :func:`unit_power`, :func:`psd_unit`): the SI unit strings of tbsym
("m/s^2", "rad", "N", "m²/s³", "km/h") in the UDUNITS form CF asks for ("m s-2", "rad", "N",
"m2 s-3", "km h-1"). A PSD two-sided in ω per rad/s has unit² s: the radian of ω is
dimensionless and is dropped, as UDUNITS does (an acceleration PSD is "m2 s-3").

Reading (:func:`read_netcdf`): every way such a file can be unreadable — empty, foreign,
truncated, damaged, or a netCDF file of someone else's — is one :class:`~tbsym.errors.InputError`
line naming the file. The engine is chosen by the file's signature (netCDF3 → xarray's scipy
engine, so files of earlier tbsym versions stay readable; netCDF4/HDF5 → h5netcdf).
"""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable

from tbsym.errors import InputError

if TYPE_CHECKING:
    import xarray

NETCDF3_SIGNATURES = (b"CDF\x01", b"CDF\x02")  # classic and 64-bit offset, what scipy reads
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"  # netCDF4
# What a damaged file makes the engines raise once its signature has passed. A fuzzed netCDF3 file
# gives ValueError, IndexError, KeyError, LookupError (a garbled encoding name) and TypeError; the
# block guarded is the engine call alone, so none of them can come from tbsym's own code, and the
# engine's exception stays chained for a Python caller. AttributeError, NameError, ImportError,
# RuntimeError and MemoryError are not caught.
ENGINE_ERRORS = (OSError, ValueError, LookupError, TypeError, EOFError, OverflowError, struct.error)
# A damaged HDF5 file makes the HDF5 library, through h5py, raise RuntimeError too ("incorrect
# metadata checksum", "Link iteration failed"); caught for that engine only.
HDF5_ENGINE_ERRORS = (*ENGINE_ERRORS, RuntimeError)
CONVENTIONS = "CF-1.10"
REFERENCES = ("Zhang, Z.C., Zhang, Y.H., Lin, J.H., Zhao, Y., Howson, W.P., Williams, F.W.: Random vibration "
              "of a train traversing a bridge subjected to traveling seismic waves. Engineering Structures "
              "33 (2011) 3546-3558, doi:10.1016/j.engstruct.2011.07.018")
#: Level 1 behind the shuffle filter: the Sect. 6.1 results.nc (21.6 MB) is 0.7 % larger than at
#: level 4 and written in 0.40 s instead of 0.48–0.58 s.
COMPRESSION = {"zlib": True, "complevel": 1, "shuffle": True}
_SUPERSCRIPTS = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻", "0123456789-")
# tbsym's unit words that UDUNITS spells otherwise or reads as something else ("g" is the gram)
_UNIT_WORDS = {"g": "9.80665 m s-2"}


# --------------------------------------------------------------------------------------------
# Units
# --------------------------------------------------------------------------------------------


def _factors(unit: str) -> list[tuple[str, int]]:
    """``unit`` ("m/s^2", "kg/m³", "1/s", "km/h") as (symbol, exponent) pairs, symbols in order
    of first appearance, exponents summed; "1" and "" are dimensionless (no pairs)."""
    text = str(unit).translate(_SUPERSCRIPTS).replace("·", " ").replace("*", " ").strip()
    numerator, _, denominator = text.partition("/")
    if "/" in denominator:
        raise ValueError(f"unit {unit!r}: more than one '/'")
    exponents: dict[str, int] = {}
    for part, sign in ((numerator, 1), (denominator, -1)):
        for token in part.split():
            match = re.fullmatch(r"([A-Za-z]+)(?:\^?(-?\d+))?", token)
            if token == "1":
                continue
            if match is None:
                raise ValueError(f"unit {unit!r}: cannot read {token!r}")
            exponents[match.group(1)] = exponents.get(match.group(1), 0) + sign * int(match.group(2) or 1)
    return [(symbol, power) for symbol, power in exponents.items() if power != 0]


def _spelled(factors: list[tuple[str, int]]) -> str:
    if not factors:
        return "1"
    words = []
    for symbol, power in factors:
        if symbol in _UNIT_WORDS and power != 1:
            raise ValueError(f"unit {symbol!r} to the power {power}: not supported")
        words.append(_UNIT_WORDS.get(symbol, symbol) if power == 1 else f"{symbol}{power}")
    return " ".join(words)


def udunits(unit: str) -> str:
    """tbsym's SI unit string (e.g. "m/s^2", "m²/s³", "1/s") in UDUNITS form ("m s-2", "m2 s-3",
    "s-1"); dimensionless "1"."""
    return _spelled(_factors(unit))


def unit_power(unit: str, power: int) -> str:
    """The UDUNITS form of ``unit`` to the integer ``power`` (a variance: power 2, "m2 s-4")."""
    return _spelled([(symbol, exponent * power) for symbol, exponent in _factors(unit)])


def psd_unit(unit: str) -> str:
    """The unit of a two-sided PSD in ω of a quantity in ``unit``: unit² per rad/s, i.e. unit² s
    with the dimensionless radian of ω dropped ("m/s^2" → "m2 s-3", "rad" → "rad2 s")."""
    factors = dict((symbol, 2 * exponent) for symbol, exponent in _factors(unit))
    factors["s"] = factors.get("s", 0) + 1
    return _spelled([(symbol, exponent) for symbol, exponent in factors.items() if exponent != 0])


def unit_attributes(units_along_output: Iterable[str], coordinate: str) -> dict[str, str]:
    """The unit attributes of a variable along ``output`` whose per-output units (UDUNITS) are
    ``units_along_output``: ``units`` when they are all one, and always ``units_coordinate``
    naming the coordinate along ``output`` that holds them."""
    distinct = sorted(set(units_along_output))
    attributes = {"units": distinct[0]} if len(distinct) == 1 else {}
    return attributes | {"units_coordinate": coordinate}


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def cf_attributes(title: str, history: str, source: str) -> dict[str, str]:
    """The CF global attributes of a tbsym file: ``Conventions``, ``title``, ``history`` (what
    wrote it, without a time stamp), ``source`` and ``references`` (the paper)."""
    return {"Conventions": CONVENTIONS, "title": title, "history": history, "source": source,
            "references": REFERENCES}


def write_netcdf(dataset: "xarray.Dataset", path) -> None:
    """Write ``dataset`` to ``path`` as netCDF4/HDF5 (h5netcdf engine) with the encoding of the
    module docstring: compressed numeric data, variable-length strings, no fill value on
    coordinates or on variables without NaN. Deterministic: same Dataset, same bytes."""
    import numpy as np

    dataset = dataset.copy()
    encoding: dict[str, dict[str, Any]] = {}
    for name, variable in dataset.variables.items():
        values = variable.values
        if values.dtype.kind == "U":  # fixed-width numpy strings: stored as variable-length ones
            dataset[name] = variable.copy(data=values.astype(object))
            values = dataset[name].values
        options: dict[str, Any] = {}
        if values.dtype.kind in "fiu" and values.size > 1 and name not in dataset.dims:
            options.update(COMPRESSION)  # all but the (small, 1-D) dimension coordinates
        if values.dtype.kind in "fc":
            keeps_nan = name not in dataset.coords and bool(np.isnan(values).any())
            if not keeps_nan:
                options["_FillValue"] = None
        elif values.dtype.kind in "iuO":
            options["_FillValue"] = None
        encoding[name] = options
    dataset.to_netcdf(path, engine="h5netcdf", encoding=encoding)


def global_attribute(path, name: str):
    """The global attribute ``name`` of the netCDF file ``path`` (netCDF3 or netCDF4/HDF5), read
    from its header alone; None when the file has no such attribute or is no readable netCDF
    file (str for text, bytes decoded)."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(HDF5_SIGNATURE))
        if head[:4] in NETCDF3_SIGNATURES:
            from scipy.io import netcdf_file

            with netcdf_file(path, "r", mmap=True) as opened:  # memory-mapped: the header only
                value = opened._attributes.get(name)
                value = value.copy() if hasattr(value, "copy") else value  # the map closes
        elif head == HDF5_SIGNATURE:
            import h5py

            with h5py.File(path, "r") as opened:
                value = opened.attrs.get(name)
        else:
            return None
    except HDF5_ENGINE_ERRORS:
        return None
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else value


def _has_h5netcdf() -> bool:
    try:
        import h5netcdf
    except ImportError:
        return False
    return h5netcdf is not None  # a dependency; the check keeps a broken install's message clear


def read_netcdf(path, what: str, expected: str) -> "xarray.Dataset":
    """The Dataset of the netCDF file ``path``, loaded into memory with the file closed.

    ``what`` names the kind of file in messages ("tbsym result"), ``expected`` says what was
    wanted ("the results.nc of `tbsym run`"). InputError, one line, when the file cannot be read,
    is empty, is not netCDF, or is truncated or damaged."""
    import xarray as xr

    path = Path(path)
    readable = "netCDF" if _has_h5netcdf() else "netCDF3"  # h5netcdf is a dependency; kept tolerant
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(HDF5_SIGNATURE))
    except OSError as error:
        raise InputError(f"{path}: cannot read the {what} ({error.strerror or error}); expected {expected}") from None
    if head[:4] in NETCDF3_SIGNATURES:
        # read, not memory-mapped: a file that fails halfway leaves no map behind whose release
        # warns later ("Cannot close a netcdf_file opened with mmap=True")
        engine, options, errors = "scipy", {"mmap": False}, ENGINE_ERRORS
    elif head == HDF5_SIGNATURE and _has_h5netcdf():
        engine, options, errors = "h5netcdf", {}, HDF5_ENGINE_ERRORS
    elif head == HDF5_SIGNATURE:
        raise InputError(f"{path}: cannot read the {what}: a netCDF4 (HDF5) file and h5netcdf is not "
                         f"installed; expected {expected}")
    else:
        reason = "the file is empty" if not head else "it does not begin with a netCDF signature"
        raise InputError(f"{path}: not a {what}: not a readable {readable} file ({reason}); expected {expected}")
    try:
        with xr.open_dataset(path, engine=engine, decode_times=False, decode_timedelta=False, **options) as opened:
            dataset = opened.load()
    except errors as error:
        raise InputError(f"{path}: not a {what}: not a readable {readable} file (truncated or damaged); "
                         f"expected {expected}") from error
    return _python_strings(dataset)


def _python_strings(dataset: "xarray.Dataset") -> "xarray.Dataset":
    """``dataset`` with its fixed-width numpy strings (as h5netcdf hands variable-length strings
    over) as arrays of Python ``str``, as the netCDF3 reader gives them: ``list(ds.output.values)``
    is a list of plain names."""
    texts = {name: variable for name, variable in dataset.variables.items() if variable.dtype.kind == "U"}
    if not texts:
        return dataset
    as_objects = {name: (variable.dims, variable.values.astype(object), variable.attrs)
                  for name, variable in texts.items()}
    coordinates = {name: value for name, value in as_objects.items() if name in dataset.coords}
    data = {name: value for name, value in as_objects.items() if name not in dataset.coords}
    return dataset.assign_coords(coordinates).assign(data)


def require_contents(dataset: "xarray.Dataset", path, what: str, expected: str, *,
                     attributes: Iterable[str] = (), variables: Iterable[str] = ()) -> None:
    """InputError naming ``path`` and what is missing unless ``dataset`` has every attribute and
    variable (data variable or coordinate) named."""
    missing_attributes = [name for name in attributes if name not in dataset.attrs]
    missing_variables = [name for name in variables if name not in dataset.variables]
    if not missing_attributes and not missing_variables:
        return
    parts = []
    if missing_attributes:
        parts.append("no attribute " + ", ".join(missing_attributes))
    if missing_variables:
        parts.append("no variable " + ", ".join(missing_variables))
    raise InputError(f"{path}: not a {what}: a netCDF file with {'; '.join(parts)}; expected {expected}")


def json_attribute(dataset: "xarray.Dataset", name: str, path, what: str, expected: str):
    """The attribute ``name`` parsed as JSON; InputError naming ``path`` when it is not JSON."""
    try:
        return json.loads(dataset.attrs[name])
    except (TypeError, ValueError):
        raise InputError(f"{path}: not a {what}: its attribute {name} = {str(dataset.attrs[name])[:60]!r} "
                         f"is not JSON; expected {expected}") from None
