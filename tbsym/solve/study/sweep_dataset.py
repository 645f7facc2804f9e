"""The combined Dataset of a sweep (``OUT/sweep.nc``): combined from the cases' results, written, read.

Layout of ``sweep.nc`` (netCDF4/HDF5 with the CF attributes and units of
:mod:`tbsym.solve.io.netcdf_files`; the netCDF3 files of earlier sweeps read too). Case
dimensions: in product mode one dimension per axis, named by the field's last component
(``apparent_velocity``, ``speed_kmh``, ``sources``; the whole path with ``_`` for ``.`` when two
axes share it), its coordinate the axis values (numbers as floats, ``inf`` included; lists of
names joined by ``+``; anything else as JSON text) with the field path in the attribute ``field``,
a ``long_name`` and, for numbers, ``units`` (UDUNITS, e.g. "km h-1", "m s-1"; "1" for a field
without a unit); in list mode one dimension ``case`` with the axes as coordinates along it. Then, with C the case dimensions:

- ``max_sd`` and ``t_max`` (C…, source, output): maximum over time of the SD (the output's unit)
  and its time (s); ``source`` is the union of the cases' sources plus ``combined``; NaN where a
  case lacks a source;
- ``sd`` (C…, source, output, step) with coordinate ``time`` (C…, step), s. Cases at different
  speeds have different time axes (the duration and the step follow the speed) that share no
  common grid, and interpolating would change the maxima; so each case keeps its own time axis,
  indexed by ``step`` and padded with NaN past its end. ``ds.sd.sel(...).plot(x="time")`` plots one;
- ``psd_at`` (C…, source, output, frequency) with coordinate ``omega`` (C…, frequency), rad/s,
  NaN-padded likewise: the two-sided PSD (unit² per rad/s) at the time ``psd_at_time``
  (C…, output), s — the kept PSD time nearest to ``[figures] psd_time``, or by default to the
  time of that case's maximum combined SD of that output (the full S(ω, t) of a case stays in
  its ``results.nc``);
- ``wall_time_s`` (C…), s; ``case_dir`` (C…) the case directory under ``OUT/cases``;
  coordinates ``unit`` (output, the output's unit) and ``psd_unit`` (output, of ``psd_at``);
  ``max_sd``, ``sd`` and ``psd_at`` carry ``units`` when all outputs share one;
- attributes: the CF ones (``Conventions``, ``title``, ``history``, ``source``, ``references``),
  ``sweep_name``, ``sweep_toml`` (the sweep file), ``sweep_mode``, ``axes`` (JSON: dimension
  → field path), ``base_source`` and ``base_toml`` (the base case), ``tbsym_version``,
  ``psd_convention``, ``time_layout``, ``figures_omega_max`` (rad/s).

Only numpy is imported at module level; xarray when a Dataset is built or read.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.io.files import staged_file
from tbsym.solve.io.netcdf_files import cf_attributes, psd_unit, udunits, unit_attributes, write_netcdf
from tbsym.solve.study.sweep_spec import Sweep
from tbsym.solve.io.toml_writer import toml_text

if TYPE_CHECKING:
    import xarray

SWEEP_FILE = "sweep.nc"
COMBINED = "combined"
# What the readers of sweep.nc (report, figures, the summary table) use.
SWEEP_VARIABLES = ("source", "output", "max_sd", "t_max", "sd", "time", "psd_at", "omega", "psd_at_time",
                   "wall_time_s", "case_dir", "unit")
TIME_LAYOUT = (
    "per-case time axes: sd is indexed by step, its time coordinate has the case dimensions, "
    "NaN past each case's end"
)


def combine(sweep: Sweep, directories: Sequence[str | Path]) -> "xarray.Dataset":
    """The Dataset of ``sweep.nc`` (layout in the module docstring) from the finished result
    directories of the sweep's cases, in the order of ``sweep.cases``."""
    import xarray as xr

    from tbsym import __version__
    from tbsym.solve.io.results import PSD_CONVENTION, read_results

    if len(directories) != len(sweep.cases):
        raise ValueError(f"combine: {len(directories)} directories for {len(sweep.cases)} cases")
    results = [read_results(directory) for directory in directories]
    sources = _union(str(s) for ds in results for s in ds["source"].values if str(s) != COMBINED) + [COMBINED]
    outputs = _union(str(o) for ds in results for o in ds["output"].values)
    units = {}
    for ds in results:
        for output, unit in zip(ds["output"].values, ds["unit"].values):
            units.setdefault(str(output), str(unit))
    n_steps = max(ds.sizes["time"] for ds in results)
    n_freq = max((ds.sizes["omega"] for ds in results if "psd" in ds), default=0)
    n_cases, n_sources, n_outputs = len(results), len(sources), len(outputs)

    max_sd = np.full((n_cases, n_sources, n_outputs), np.nan)
    t_max = np.full_like(max_sd, np.nan)
    sd = np.full((n_cases, n_sources, n_outputs, n_steps), np.nan)
    time = np.full((n_cases, n_steps), np.nan)
    psd_at = np.full((n_cases, n_sources, n_outputs, n_freq), np.nan)
    omega = np.full((n_cases, n_freq), np.nan)
    psd_at_time = np.full((n_cases, n_outputs), np.nan)
    wall = np.array([float(ds.attrs.get("wall_time_s", np.nan)) for ds in results])
    for i, ds in enumerate(results):
        si = [sources.index(str(s)) for s in ds["source"].values]
        oi = [outputs.index(str(o)) for o in ds["output"].values]
        nt = ds.sizes["time"]
        time[i, :nt] = ds["time"].values
        max_sd[i][np.ix_(si, oi)] = ds["max_sd"].transpose("source", "output").values
        t_max[i][np.ix_(si, oi)] = ds["t_max"].transpose("source", "output").values
        sd[i][np.ix_(si, oi, range(nt))] = ds["sd"].transpose("source", "output", "time").values
        if "psd" in ds:
            nw = ds.sizes["omega"]
            omega[i, :nw] = ds["omega"].values
            kept = ds["psd_time"].values
            psd = ds["psd"].transpose("source", "output", "omega", "psd_time").values
            for k, output in enumerate(ds["output"].values):
                wanted = sweep.psd_time if sweep.psd_time is not None else float(
                    ds["t_max"].sel(source=COMBINED, output=output))
                j = int(np.argmin(np.abs(kept - wanted)))
                psd_at_time[i, oi[k]] = kept[j]
                psd_at[i, si, oi[k], :nw] = psd[:, k, :, j]

    dims = sweep.dims
    shape = sweep.shape
    order = _case_order(sweep)

    def arranged(array):
        return array[order].reshape(*shape, *array.shape[1:])

    unit_list = [units[o] for o in outputs]
    output_units = [udunits(unit) for unit in unit_list]
    in_unit = unit_attributes(output_units, "unit")
    psd_units = [psd_unit(unit) for unit in unit_list]
    coords: dict[str, Any] = {}
    for axis in sweep.axes:
        coords[axis.dim] = (axis.dim if sweep.mode == "product" else "case", axis.coordinate, _axis_attributes(axis))
    coords["source"] = ("source", np.array(sources, dtype=object),
                        {"long_name": "excitation source; 'combined' = all together"})
    coords["output"] = ("output", np.array(outputs, dtype=object), {"long_name": "response quantity"})
    coords["unit"] = ("output", np.array(unit_list, dtype=object),
                      {"long_name": "SI unit of the output, of its sd and max_sd (UDUNITS-parsable)"})
    coords["psd_unit"] = ("output", np.array(psd_units, dtype=object),
                          {"long_name": "unit of the output's PSD, unit squared per rad/s (UDUNITS)"})
    coords["time"] = ((*dims, "step"), arranged(time), {"units": "s", "long_name": "time of each case's steps"})
    coords["omega"] = ((*dims, "frequency"), arranged(omega), {"units": "rad s-1",
                                                               "long_name": "each case's frequency grid"})
    case_dims = (*dims, "source", "output")
    data_vars = {
        "max_sd": (case_dims, arranged(max_sd), {"long_name": "maximum of sd over time", **in_unit}),
        "t_max": (case_dims, arranged(t_max), {"long_name": "time of max_sd", "units": "s"}),
        "sd": ((*case_dims, "step"), arranged(sd), {"long_name": "standard deviation", **in_unit}),
        "psd_at": ((*case_dims, "frequency"), arranged(psd_at), {
            "long_name": "two-sided PSD at psd_at_time", **unit_attributes(psd_units, "psd_unit"),
            "convention": PSD_CONVENTION}),
        "psd_at_time": ((*dims, "output"), arranged(psd_at_time), {
            "long_name": "time of psd_at: kept PSD time nearest to "
                         + ("the sweep's figures.psd_time" if sweep.psd_time is not None
                            else "the case's time of maximum combined sd of the output"),
            "units": "s"}),
        "wall_time_s": (dims, arranged(wall), {"long_name": "wall time of the case's run", "units": "s"}),
        "case_dir": (dims, arranged(np.array([Path(d).name for d in directories], dtype=object)),
                     {"long_name": "the case's directory under OUT/cases"}),
    }
    attrs = cf_attributes(
        title=f"Parameter study {sweep.name!r} of a train crossing a bridge: maxima, SD and PSD per case",
        history=f"written by tbsym {__version__} (`tbsym sweep`) from the cases' results.nc; "
                "no time stamp",
        source=f"tbsym {__version__}, one PEM or Monte Carlo run per case",
    )
    attrs.update({
        "sweep_name": sweep.name,
        "sweep_description": sweep.description,
        "sweep_toml": sweep.text,
        "sweep_mode": sweep.mode,  # not "mode": scipy.io.netcdf_file (earlier files) keeps attributes as its own
        "axes": json.dumps({axis.dim: axis.path for axis in sweep.axes}),
        "base_source": sweep.base_source,
        "base_toml": toml_text(sweep.base),
        "tbsym_version": __version__,
        "psd_convention": PSD_CONVENTION,
        "time_layout": TIME_LAYOUT,
        "figures_omega_max": sweep.omega_max,
    })
    return xr.Dataset(data_vars=data_vars, coords=coords, attrs=attrs)


def _axis_attributes(axis) -> dict[str, str]:
    """``field`` (the axis's case-file path), ``long_name`` and, for a numeric axis, ``units``
    (UDUNITS) from the case-file unit table (:data:`tbsym.solve.model.defaults.UNITS`); a numeric
    field the table does not name is dimensionless ("1")."""
    attributes = {"field": axis.path, "long_name": f"swept case field {axis.path}"}
    if axis.numeric:
        unit = _field_unit(axis.path)
        if unit is not None:
            attributes["units"] = udunits(unit)
    return attributes


def _field_unit(path: str) -> str | None:
    """The unit of the case-file field ``path`` ("1" when it has none; None when it is the
    output's unit, which differs per output)."""
    from fnmatch import fnmatchcase

    from tbsym.solve.model.defaults import UNITS

    if path.endswith("_kmh"):  # e.g. train.speed_kmh, the speed given in km/h
        return "km/h"
    for pattern, unit in UNITS.items():
        if fnmatchcase(path, pattern):
            if unit == "the output's unit":
                return None
            return "1" if unit == "variance share" else unit
    return "1"


def _case_order(sweep: Sweep) -> np.ndarray:
    """Indices of ``sweep.cases`` in C order of ``sweep.shape`` (they are already; checked)."""
    if sweep.mode == "list":
        return np.array([case.position[0] for case in sweep.cases])
    flat = np.ravel_multi_index(np.array([case.position for case in sweep.cases]).T, sweep.shape)
    order = np.empty_like(flat)
    order[flat] = np.arange(flat.size)
    return order


def _union(names: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(names))


def write_sweep_dataset(dataset: "xarray.Dataset", path: str | Path) -> Path:
    """Write ``dataset`` to ``path`` (netCDF4, :func:`~tbsym.solve.io.netcdf_files.write_netcdf`)
    through a temporary file: a crash leaves the previous file or none."""
    path = Path(path)
    with staged_file(path) as temporary:
        write_netcdf(dataset, temporary)
    return path


def read_sweep(out: str | Path) -> "xarray.Dataset":
    """The Dataset of ``OUT/sweep.nc``, loaded into memory; InputError naming ``OUT`` if absent
    and naming the file when it is not a readable ``sweep.nc`` of tbsym."""
    from tbsym.solve.io.netcdf_files import json_attribute, read_netcdf, require_contents

    path = Path(out) / SWEEP_FILE
    if not path.is_file():
        raise InputError(f"{out}: no {SWEEP_FILE}; expected the --out directory of a finished `tbsym sweep`")
    what, expected = "tbsym sweep result", "the sweep.nc that `tbsym sweep` writes"
    dataset = read_netcdf(path, what, expected)
    require_contents(dataset, path, what, expected, attributes=("sweep_name", "axes", "base_toml"),
                     variables=SWEEP_VARIABLES)
    axes = json_attribute(dataset, "axes", path, what, expected)
    if not isinstance(axes, dict) or not axes or not all(isinstance(v, str) for v in axes.values()):
        raise InputError(f"{path}: not a {what}: its attribute axes = {dataset.attrs['axes'][:60]!r} is not a "
                         f"table of dimension → field path; expected {expected}")
    require_contents(dataset, path, what, expected, variables=list(axes))
    return dataset


def sweep_axes(dataset: "xarray.Dataset") -> dict[str, str]:
    """Dimension (or, in list mode, coordinate) name → field path of every axis of ``dataset``."""
    return json.loads(dataset.attrs["axes"])


def varying_axes(dataset: "xarray.Dataset") -> list[str]:
    """The axes of ``dataset`` with more than one value."""
    names = sweep_axes(dataset)
    return [name for name in names if len(np.unique(dataset[name].values.astype(str))) > 1]
