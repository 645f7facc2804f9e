"""Reading the netCDF files tbsym writes (``results.nc``, ``sweep.nc``) with the toolkit's error
conventions: every way such a file can be unreadable — empty, foreign, truncated, damaged, or a
netCDF file of someone else's — is one :class:`~tbsym.errors.InputError` line naming the file.

The engine is chosen by the file's signature (netCDF3 → xarray's scipy engine, netCDF4/HDF5 →
h5netcdf when installed), so a switch of the writing engine needs no change here.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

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


def _has_h5netcdf() -> bool:
    try:
        import h5netcdf  # noqa: F401
    except ImportError:
        return False
    return True


def read_netcdf(path, what: str, expected: str) -> "xarray.Dataset":
    """The Dataset of the netCDF file ``path``, loaded into memory with the file closed.

    ``what`` names the kind of file in messages ("tbsym result"), ``expected`` says what was
    wanted ("the results.nc of `tbsym run`"). InputError, one line, when the file cannot be read,
    is empty, is not netCDF, or is truncated or damaged."""
    import xarray as xr

    path = Path(path)
    readable = "netCDF" if _has_h5netcdf() else "netCDF3"
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(HDF5_SIGNATURE))
    except OSError as error:
        raise InputError(f"{path}: cannot read the {what} ({error.strerror or error}); expected {expected}") from None
    if head[:4] in NETCDF3_SIGNATURES:
        # read, not memory-mapped: a file that fails halfway leaves no map behind whose release
        # warns later ("Cannot close a netcdf_file opened with mmap=True")
        engine, options = "scipy", {"mmap": False}
    elif head == HDF5_SIGNATURE and _has_h5netcdf():
        engine, options = "h5netcdf", {}
    elif head == HDF5_SIGNATURE:
        raise InputError(f"{path}: not a {what}: a netCDF4 (HDF5) file, and tbsym writes netCDF3; "
                         f"expected {expected}")
    else:
        reason = "the file is empty" if not head else "it does not begin with a netCDF signature"
        raise InputError(f"{path}: not a {what}: not a readable {readable} file ({reason}); expected {expected}")
    try:
        with xr.open_dataset(path, engine=engine, decode_times=False, decode_timedelta=False, **options) as opened:
            return opened.load()
    except ENGINE_ERRORS as error:
        raise InputError(f"{path}: not a {what}: not a readable {readable} file (truncated or damaged); "
                         f"expected {expected}") from error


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
