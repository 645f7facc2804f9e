"""The result of a random-vibration run on disk: ``results.nc``, ``summary.json`` and the figures.

``tbsym run`` (PEM) and ``tbsym mc`` (Monte Carlo) both hand a :class:`RandomResponse` to
:func:`write_results`; ``tbsym compare`` and users read it back with :func:`read_results`.

Layout of ``DIR/results.nc``: netCDF4/HDF5, CF-1.10, written by
:func:`~tbsym.solve.io.netcdf_files.write_netcdf` (compressed, variable-length strings, no fill
value on coordinates); the netCDF3 files of earlier tbsym versions, with ``unit`` a data
variable, read as before. Every variable and coordinate has a ``long_name``, every numeric one
its ``units`` (UDUNITS: "s", "rad s-1", "m s-2", …):

- dims ``source`` (the run's sources, then ``"combined"``), ``output``, ``time`` (s), and for PEM
  ``omega`` (rad s-1) and ``psd_time`` (s);
- coordinates along ``output``: ``unit`` the SI unit of every output (tbsym's notation, e.g.
  "m/s^2", which UDUNITS parses), ``variance_unit`` (unit², UDUNITS) and, for PEM, ``psd_unit``
  (unit² per rad/s = unit² s, the radian dropped; "m2 s-3" for an acceleration); as coordinates
  they stay with a selection (``ds.sd.sel(output=…)`` keeps its ``unit``);
- ``sd`` (source, output, time) and ``variance`` (idem) in the output's unit and unit²;
- ``psd`` (source, output, omega, psd_time), two-sided in ω, unit² per rad/s;
- ``mean`` (output, time) the deterministic (gravity) response, unit;
- ``max_sd`` and ``t_max`` (source, output): the maximum over time of ``sd`` and its time (s);
- a variable in the output's unit (or its square, or per rad/s) has ``units`` when every output
  shares one unit, and always ``units_coordinate`` naming the coordinate that holds them;
- Monte Carlo only: ``sd_lower``/``sd_upper`` (source, output, time), the confidence band of ``sd``;
  and, when the run recorded them, ``sample_max``/``sample_min`` (source, output, sample): every
  sample's maximum and minimum over time of mean + response, unit (dim ``sample``, the sample
  index 0 … N − 1). Optional variables: a result without them (PEM, or a Monte Carlo result of an
  earlier tbsym) reads as before, and an earlier reader ignores them, so the format stays 1;
- attributes: the CF ones (``Conventions``, ``title``, ``history`` — without a time stamp —,
  ``source``, ``references``: the paper), ``tbsym_result_format``, ``tbsym_version`` (the one
  version attribute), ``psd_convention``, ``method``, ``combined_rule``, ``case_toml``, for Monte
  Carlo ``n_samples`` and ``seed`` (integers; 64-bit, text only for a seed beyond 2⁶⁴), and every
  entry of :attr:`RandomResponse.attrs` (booleans as 0/1, tables as JSON text).

The run's wall time is kept out of ``results.nc``, in ``summary.json`` only (``wall_time_s``, s;
:func:`read_results` puts it back among the dataset's attributes), so that ``results.nc`` depends
on the case, the method's settings (seed, sample count) and the tbsym version alone: two
same-seed Monte Carlo runs, or two PEM runs of one case, give byte-identical ``results.nc`` with
the same h5py and HDF5 (HDF5 keeps no time stamps here), ``assessment.json`` too, the figures
with the same matplotlib. ``summary.json`` differs only in ``wall_time_s``. Results of earlier
versions, with ``wall_time_s`` in ``results.nc``, read as before.

The combined source is the sum of the sources' variances and PSDs (Eq. 41: the sources are
independent) unless the run supplies its own combined variance (a Monte Carlo ensemble driven by
all sources at once).

Only numpy is imported at module level; xarray and matplotlib are imported when needed.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.io.figure_style import RESULT_FIGURE_NAMES
from tbsym.solve.io.files import staged_directory
from tbsym.solve.io.netcdf_files import cf_attributes, psd_unit, udunits, unit_attributes, unit_power, write_netcdf

if TYPE_CHECKING:
    import xarray

RESULT_FORMAT = 1
RESULTS_FILE = "results.nc"
SUMMARY_FILE = "summary.json"
COMBINED = "combined"
METHODS = ("pem", "monte_carlo")
PSD_CONVENTION = "two-sided in omega (rad/s): sigma^2 = integral of S over (-inf, inf) d omega"
COMBINED_BY_SUM = "sum of the sources' variances and PSDs (independent sources, Eq. 41)"
COMBINED_BY_ENSEMBLE = "variance of the ensemble driven by all sources together"
# Attributes this module writes itself; an entry of RandomResponse.attrs with one of these names
# is ignored so that a result always says what it is.
RESERVED_ATTRIBUTES = (
    "tbsym_result_format",
    "tbsym_version",
    "psd_convention",
    "method",
    "combined_rule",
    "case_toml",
    "wall_time_s",
    "n_samples",
    "seed",
    "confidence_level",
    "confidence_method",
)
# Entries of RandomResponse.attrs that results.nc does not repeat: the version is tbsym_version.
DROPPED_ATTRIBUTES = ("tbsym_version_run",)


@dataclass
class RandomResponse:
    """Non-stationary random response of the named outputs, as a solver hands it over.

    Arrays (shapes; units):

    - ``time`` (nt,) s, strictly increasing;
    - ``variance`` (n_source, n_output, nt): σ²(t) of every output per source, unit²;
    - ``mean`` (n_output, nt): the deterministic mean (gravity) response, unit;
    - ``omega`` (nω,) rad/s, one grid for all sources; ``psd_time`` (ntp,) s, the times at which
      PSDs are kept; ``psd`` (n_source, n_output, nω, ntp): two-sided S(ω, t), unit² per rad/s.
      All three ``None`` when the method keeps no PSD (Monte Carlo);
    - ``combined_variance`` (n_output, nt), unit²: the combined source's variance when it is not
      the sum over sources (a Monte Carlo ensemble driven by all sources together); ``None``
      means the sum (Eq. 41);
    - ``sd_lower``/``sd_upper`` (n_source + 1, n_output, nt), unit: confidence band of the SD of
      every source and, last, of the combined source (Monte Carlo), with ``confidence_level``
      (e.g. 0.95) and ``confidence_method`` (e.g. "chi-square") — taken from ``attrs`` under those
      keys when the fields are left ``None``;
    - ``sample_max``/``sample_min`` (n_source + 1, n_output, n_samples), unit: the maximum and
      minimum over time of mean + response of every sample, per source and, last, combined
      (Monte Carlo); both or neither, and with them ``n_samples``.

    ``sources`` names the sources ("earthquake", "irregularity"), ``outputs`` the outputs
    ("locomotive.lateral_acceleration", ...), ``units`` their SI units ("m", "m/s^2", "rad", "N").
    ``method`` is "pem" or "monte_carlo". ``case_text`` is the case file's TOML text,
    ``wall_time_s`` the run's wall time (s; taken from ``attrs["wall_time_s"]`` when ``None``),
    ``attrs`` anything else worth recording (column counts, grids, ...).
    """

    time: np.ndarray
    sources: tuple[str, ...]
    outputs: tuple[str, ...]
    units: tuple[str, ...]
    variance: np.ndarray
    mean: np.ndarray
    method: str
    omega: np.ndarray | None = None
    psd_time: np.ndarray | None = None
    psd: np.ndarray | None = None
    combined_variance: np.ndarray | None = None
    n_samples: int | None = None
    seed: int | None = None
    sd_lower: np.ndarray | None = None
    sd_upper: np.ndarray | None = None
    sample_max: np.ndarray | None = None
    sample_min: np.ndarray | None = None
    confidence_level: float | None = None
    confidence_method: str | None = None
    case_text: str = ""
    wall_time_s: float | None = None
    attrs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.sources = tuple(str(name) for name in self.sources)
        self.outputs = tuple(str(name) for name in self.outputs)
        self.units = tuple(str(unit) for unit in self.units)
        self.variance = np.asarray(self.variance, dtype=float)
        self.mean = np.asarray(self.mean, dtype=float)
        n_source, n_output, nt = len(self.sources), len(self.outputs), self.time.size

        _check(self.method in METHODS, f"method = {self.method!r}: expected one of {METHODS}")
        _check(self.time.ndim == 1 and nt >= 1, f"time has shape {self.time.shape}: expected (nt,), nt ≥ 1")
        _check(np.all(np.isfinite(self.time)), "time has non-finite values")
        _check(np.all(np.diff(self.time) > 0.0), "time is not strictly increasing")
        _check(n_source >= 1, "sources is empty")
        _unique(self.sources, "sources")
        _check(COMBINED not in self.sources, f"sources: {COMBINED!r} is reserved for the sum over sources")
        _check(n_output >= 1, "outputs is empty")
        _unique(self.outputs, "outputs")
        _check(len(self.units) == n_output, f"units has {len(self.units)} entries for {n_output} outputs")
        _shape(self.variance, (n_source, n_output, nt), "variance")
        _non_negative(self.variance, "variance")
        _shape(self.mean, (n_output, nt), "mean")
        _check(np.all(np.isfinite(self.mean)), "mean has non-finite values")

        psd_parts = (self.omega, self.psd_time, self.psd)
        _check(
            all(part is None for part in psd_parts) or all(part is not None for part in psd_parts),
            "omega, psd_time and psd go together: give all three or none",
        )
        if self.psd is not None:
            self.omega = np.asarray(self.omega, dtype=float)
            self.psd_time = np.asarray(self.psd_time, dtype=float)
            self.psd = np.asarray(self.psd, dtype=float)
            _check(self.omega.ndim == 1 and self.omega.size >= 1, "omega must be a non-empty 1-D array")
            _check(np.all(np.diff(self.omega) > 0.0), "omega is not strictly increasing")
            _check(
                self.psd_time.ndim == 1 and self.psd_time.size >= 1, "psd_time must be a non-empty 1-D array"
            )
            _check(np.all(np.diff(self.psd_time) > 0.0), "psd_time is not strictly increasing")
            _shape(self.psd, (n_source, n_output, self.omega.size, self.psd_time.size), "psd")
            _non_negative(self.psd, "psd")

        if self.combined_variance is not None:
            self.combined_variance = np.asarray(self.combined_variance, dtype=float)
            _shape(self.combined_variance, (n_output, nt), "combined_variance")
            _non_negative(self.combined_variance, "combined_variance")

        _check(
            (self.sd_lower is None) == (self.sd_upper is None), "sd_lower and sd_upper go together"
        )
        if self.sd_lower is not None:
            self.sd_lower = np.asarray(self.sd_lower, dtype=float)
            self.sd_upper = np.asarray(self.sd_upper, dtype=float)
            _shape(self.sd_lower, (n_source + 1, n_output, nt), "sd_lower")
            _shape(self.sd_upper, (n_source + 1, n_output, nt), "sd_upper")
            if self.confidence_level is None:
                self.confidence_level = self.attrs.get("confidence_level")
            if self.confidence_method is None:
                self.confidence_method = self.attrs.get("confidence_method")
            _check(
                self.confidence_level is not None and self.confidence_method is not None,
                "a confidence band needs confidence_level and confidence_method",
            )
        _check((self.sample_max is None) == (self.sample_min is None), "sample_max and sample_min go together")
        if self.sample_max is not None:
            self.sample_max = np.asarray(self.sample_max, dtype=float)
            self.sample_min = np.asarray(self.sample_min, dtype=float)
            _check(self.n_samples is not None, "sample extremes need n_samples")
            for name in ("sample_max", "sample_min"):
                _shape(getattr(self, name), (n_source + 1, n_output, int(self.n_samples)), name)
                _check(np.all(np.isfinite(getattr(self, name))), f"{name} has non-finite values")
            _check(np.all(self.sample_max >= self.sample_min), "sample_max is below sample_min somewhere")
        if self.wall_time_s is None and "wall_time_s" in self.attrs:
            self.wall_time_s = float(self.attrs["wall_time_s"])

    @property
    def source_names(self) -> tuple[str, ...]:
        """The sources followed by "combined", the ``source`` coordinate of the dataset."""
        return (*self.sources, COMBINED)

    def total_variance(self) -> np.ndarray:
        """(n_output, nt) variance of the combined source (all sources together), unit²."""
        return self.variance.sum(axis=0) if self.combined_variance is None else self.combined_variance

    def total_sd(self) -> np.ndarray:
        """(n_output, nt) SD of the combined source, unit."""
        return np.sqrt(self.total_variance())

    def max_sd(self) -> tuple[np.ndarray, np.ndarray]:
        """Per output: the largest SD of the combined source over time (unit) and when (s)."""
        variance = self.total_variance()
        index = np.argmax(variance, axis=1)
        return np.sqrt(variance[np.arange(variance.shape[0]), index]), self.time[index]

    def total_psd(self) -> np.ndarray:
        """(n_output, nω, ntp) PSD of the combined source (Eq. 41: the sum over the independent
        sources), unit² per rad/s; only for a method that keeps PSDs."""
        if self.psd is None:
            raise ValueError("RandomResponse: this result keeps no PSD")
        return self.psd.sum(axis=0)

    def all_variances(self) -> np.ndarray:
        """(n_source + 1, n_output, nt) variance per source and, last, combined; unit²."""
        return np.concatenate([self.variance, self.total_variance()[np.newaxis]], axis=0)


def _check(condition: bool, message: str) -> None:
    # A malformed RandomResponse is a bug in the solver, not user input.
    if not condition:
        raise ValueError(f"RandomResponse: {message}")


def _shape(array: np.ndarray, expected: tuple[int, ...], name: str) -> None:
    _check(array.shape == expected, f"{name} has shape {array.shape}: expected {expected}")


def _non_negative(array: np.ndarray, name: str) -> None:
    _check(np.all(np.isfinite(array)), f"{name} has {np.count_nonzero(~np.isfinite(array))} non-finite values")
    _check(np.all(array >= 0.0), f"{name} has negative values (smallest {array.min():.3g})")


def _unique(names: tuple[str, ...], what: str) -> None:
    duplicates = sorted({name for name in names if names.count(name) > 1})
    _check(not duplicates, f"{what} has duplicates: {', '.join(duplicates)}")


# --------------------------------------------------------------------------------------------
# In memory: the xarray Dataset
# --------------------------------------------------------------------------------------------


def to_dataset(response: RandomResponse) -> "xarray.Dataset":
    """The :class:`RandomResponse` as the xarray Dataset stored in ``results.nc`` (layout in the
    module docstring): SD (unit), variance (unit²), PSD (unit² per rad/s), mean (unit), the
    maximum SD over time and its time (s), per source and combined."""
    import xarray as xr

    from tbsym import __version__

    variances = response.all_variances()
    sd = np.sqrt(variances)
    peak_index = np.argmax(sd, axis=2)
    max_sd = np.take_along_axis(sd, peak_index[..., np.newaxis], axis=2)[..., 0]
    t_max = response.time[peak_index]

    sources = np.array(response.source_names, dtype=object)
    outputs = np.array(response.outputs, dtype=object)
    output_units = [udunits(unit) for unit in response.units]
    variance_units = [unit_power(unit, 2) for unit in response.units]
    coords: dict[str, Any] = {
        "source": ("source", sources, {"long_name": "excitation source; 'combined' = all together"}),
        "output": ("output", outputs, {"long_name": "response quantity"}),
        "time": ("time", response.time, {"units": "s", "long_name": "time from the start of the run"}),
        "unit": ("output", np.array(response.units, dtype=object),
                 {"long_name": "SI unit of the output, of its sd, mean and extremes (UDUNITS-parsable)"}),
        "variance_unit": ("output", np.array(variance_units, dtype=object),
                          {"long_name": "unit of the output's variance (UDUNITS)"}),
    }
    in_unit = unit_attributes(output_units, "unit")
    source_output_time = ("source", "output", "time")
    data_vars: dict[str, Any] = {
        "sd": (source_output_time, sd, {"long_name": "standard deviation", **in_unit}),
        "variance": (source_output_time, variances,
                     {"long_name": "variance", **unit_attributes(variance_units, "variance_unit")}),
        "mean": (("output", "time"), response.mean, {"long_name": "mean (gravity) response", **in_unit}),
        "max_sd": (("source", "output"), max_sd, {"long_name": "maximum of sd over time", **in_unit}),
        "t_max": (("source", "output"), t_max, {"long_name": "time of max_sd", "units": "s"}),
    }
    if response.psd is not None:
        psd_units = [psd_unit(unit) for unit in response.units]
        coords["omega"] = ("omega", response.omega, {"units": "rad s-1", "long_name": "circular frequency"})
        coords["psd_time"] = ("psd_time", response.psd_time, {"units": "s", "long_name": "time of the kept PSDs"})
        coords["psd_unit"] = ("output", np.array(psd_units, dtype=object),
                                  {"long_name": "unit of the output's PSD, unit squared per rad/s (UDUNITS)"})
        combined_psd = response.psd.sum(axis=0, keepdims=True)
        data_vars["psd"] = (
            ("source", "output", "omega", "psd_time"),
            np.concatenate([response.psd, combined_psd], axis=0),
            {
                "long_name": "time-dependent PSD, two-sided in omega",
                **unit_attributes(psd_units, "psd_unit"),
                "convention": PSD_CONVENTION,
            },
        )
    if response.sd_lower is not None:
        band = {
            "confidence_level": float(response.confidence_level),
            "confidence_method": str(response.confidence_method),
        }
        for name, bound, which in (("sd_lower", response.sd_lower, "lower"), ("sd_upper", response.sd_upper, "upper")):
            data_vars[name] = (source_output_time, bound,
                               {"long_name": f"{which} confidence bound of sd", **in_unit, **band})

    if response.sample_max is not None:
        coords["sample"] = ("sample", np.arange(response.sample_max.shape[2], dtype=np.int32),
                            {"long_name": "sample index; sample i depends on (seed, i) only", "units": "1"})
        for name, values, which in (("sample_max", response.sample_max, "maximum"),
                                    ("sample_min", response.sample_min, "minimum")):
            data_vars[name] = (("source", "output", "sample"), values,
                               {"long_name": f"{which} over time of mean + response of each sample", **in_unit})

    attrs: dict[str, Any] = {}
    for key, value in response.attrs.items():
        name = _attribute_name(key)
        if name not in RESERVED_ATTRIBUTES and name not in DROPPED_ATTRIBUTES:
            attrs[name] = _netcdf_attribute(value)
    described = {"pem": "the time-dependent pseudo-excitation method (PEM)",
                 "monte_carlo": "Monte Carlo simulation on the same Newmark engine"}[response.method]
    written_by = {"pem": "`tbsym run` or tbsym.run", "monte_carlo": "`tbsym mc` or tbsym.run_monte_carlo"}
    attrs.update(cf_attributes(
        title=f"Non-stationary random response of a train crossing a bridge: {', '.join(response.sources)} "
              f"({response.method})",
        history=f"written by tbsym {__version__} ({written_by[response.method]}); no time stamp, so that the "
                "file is byte-identical for the same case and tbsym version (the wall time is in summary.json)",
        source=f"tbsym {__version__}, {described}",
    ))
    attrs.update(
        tbsym_result_format=RESULT_FORMAT,
        tbsym_version=__version__,
        psd_convention=PSD_CONVENTION,
        method=response.method,
        combined_rule=COMBINED_BY_SUM if response.combined_variance is None else COMBINED_BY_ENSEMBLE,
        case_toml=response.case_text,
    )
    if response.n_samples is not None:
        attrs["n_samples"] = _netcdf_attribute(int(response.n_samples))
    if response.seed is not None:
        attrs["seed"] = _netcdf_attribute(int(response.seed))  # an integer (text only beyond 64 bits)
    if response.sd_lower is not None:
        attrs["confidence_level"] = float(response.confidence_level)
        attrs["confidence_method"] = str(response.confidence_method)
    return xr.Dataset(data_vars=data_vars, coords=coords, attrs=attrs)


def _attribute_name(key) -> str:
    """``key`` as a portable netCDF attribute name: letters, digits and underscores, a letter first."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", str(key))
    return name if name[:1].isalpha() else f"attr_{name}"


def _netcdf_attribute(value):
    """``value`` in a type a netCDF4 attribute stores: str, float, a 64-bit (or, above 2⁶³,
    unsigned 64-bit) integer or a numeric array; booleans become 0/1, integers beyond 64 bits
    decimal text, anything else (dicts, None, mixed lists) JSON text."""
    if isinstance(value, (bool, np.bool_)):
        return np.int8(value)
    if isinstance(value, (int, np.integer)):
        value = int(value)
        if -(2**63) <= value < 2**63:
            return np.int64(value)
        return np.uint64(value) if 0 <= value < 2**64 else str(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple, np.ndarray)):
        array = np.asarray(value)
        if array.ndim == 1 and array.size and array.dtype.kind == "f":
            return array.astype(float)
        if array.ndim == 1 and array.size and array.dtype.kind in "iu" and np.all(np.abs(array) < 2**63):
            return array.astype(np.int64)
    return json.dumps(_json_safe(value))


def _json_safe(value):
    """``value`` with numpy scalars/arrays as Python numbers and lists, non-finite floats as None."""
    if isinstance(value, dict):
        return {str(key): _json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_json_safe(item) for item in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


# --------------------------------------------------------------------------------------------
# summary.json
# --------------------------------------------------------------------------------------------


def summary(dataset: "xarray.Dataset", run_attrs: dict | None = None, wall_time_s: float | None = None) -> dict:
    """The content of ``summary.json``: per output the maximum over time of the combined SD
    (``max_sd``, unit), its time (``t_max``, s), the unit, and the same per source; the method,
    the sources, the wall time (s; ``wall_time_s`` as given, default the dataset's attribute),
    for Monte Carlo the sample count, seed and band, and under ``"attrs"`` the run's own
    attributes (``run_attrs`` as given, default the dataset's)."""
    sources = [str(name) for name in dataset["source"].values]
    per_source = [name for name in sources if name != COMBINED]
    outputs = {}
    for output, unit in zip(dataset["output"].values, dataset["unit"].values):
        max_sd = dataset["max_sd"].sel(output=output)
        t_max = dataset["t_max"].sel(output=output)
        outputs[str(output)] = {
            "max_sd": float(max_sd.sel(source=COMBINED)),
            "t_max": float(t_max.sel(source=COMBINED)),
            "unit": str(unit),
            "max_sd_by_source": {name: float(max_sd.sel(source=name)) for name in per_source},
            "t_max_by_source": {name: float(t_max.sel(source=name)) for name in per_source},
        }
    attrs = dataset.attrs
    document: dict[str, Any] = {
        "outputs": outputs,
        "wall_time_s": _json_safe(attrs.get("wall_time_s") if wall_time_s is None else float(wall_time_s)),
        "method": attrs.get("method"),
        "sources": per_source,
        "combined": attrs.get("combined_rule"),
        "tbsym_version": attrs.get("tbsym_version"),
        "psd_convention": attrs.get("psd_convention"),
        "units": {"max_sd": "the output's unit", "t_max": "s", "wall_time_s": "s"},
    }
    for key in ("n_samples", "seed", "confidence_level", "confidence_method"):
        if key in attrs:
            document[key] = _json_safe(int(attrs[key]) if key == "seed" else attrs[key])
    extras = {
        str(key): _json_safe(value)
        for key, value in (attrs if run_attrs is None else run_attrs).items()
        if str(key) not in RESERVED_ATTRIBUTES and str(key) not in document
    }
    if extras:
        document["attrs"] = extras
    return document


# --------------------------------------------------------------------------------------------
# On disk
# --------------------------------------------------------------------------------------------


def write_results(
    response: RandomResponse,
    directory,
    *,
    psd_at: float | None = None,
    figure_outputs: tuple[str, ...] | None = None,
    overwrite: bool | None = None,
) -> Path:
    """Write ``DIR/results.nc``, ``DIR/summary.json`` and the figures (:func:`write_result_files`).

    Everything is written into a staging folder beside ``DIR`` first and published at the end
    (:func:`~tbsym.solve.io.files.staged_directory`): an exception or interrupt leaves ``DIR`` as it
    was (and does not create it). ``overwrite`` True or False: ``DIR`` must be new or empty or,
    with True, an earlier tbsym result, which is then replaced as a whole, in one step; any other
    non-empty ``DIR`` is refused. ``overwrite`` None (the default, for callers that keep their own
    files in ``DIR``): the files are moved into ``DIR`` one by one, replacing same-named ones,
    ``results.nc`` last, and the figures of an earlier result that this one has not are removed.
    Creates ``DIR`` (and its parents) if needed. Returns ``DIR``. Raises InputError naming ``DIR`` if it cannot
    be written or is refused.
    """
    directory = Path(directory)
    dataset = to_dataset(response)
    _figure_outputs(response, figure_outputs)  # before anything is created
    with staged_directory(directory, "results", last=RESULTS_FILE, overwrite=overwrite) as staging:
        write_result_files(response, staging, psd_at=psd_at, figure_outputs=figure_outputs, dataset=dataset)
        written = {path.name for path in staging.iterdir()}
    if overwrite is None:
        for name in sorted(RESULT_FIGURE_NAMES - written):
            (directory / name).unlink(missing_ok=True)  # a stale figure of an earlier result
    return directory


def _figure_outputs(response: RandomResponse, figure_outputs) -> tuple[str, ...]:
    outputs = tuple(response.outputs if figure_outputs is None else figure_outputs)
    missing = [name for name in outputs if name not in response.outputs]
    if missing:
        raise InputError(f"figure outputs {missing}: not outputs of this run; it has {list(response.outputs)}")
    return outputs


def write_result_files(
    response: RandomResponse,
    folder,
    *,
    psd_at: float | None = None,
    figure_outputs: tuple[str, ...] | None = None,
    dataset: "xarray.Dataset | None" = None,
    psd_outputs: tuple[str, ...] | None = None,
    figure_groups: dict[str, str] | None = None,
    notify=None,
) -> None:
    """Write the result files straight into the existing ``folder`` (a staging folder; no
    atomicity of its own): the figures of :func:`~tbsym.solve.io.figures.draw_result_figures`
    (its ``psd_at``, ``psd_outputs``, ``figure_groups`` as ``groups``, ``notify``) of
    ``figure_outputs`` (default all), ``summary.json`` and ``results.nc``. ``dataset``:
    :func:`to_dataset` of ``response`` when the caller has it already."""
    from tbsym.solve.io import figures
    from tbsym.solve.io.progress import phase

    folder = Path(folder)
    dataset = to_dataset(response) if dataset is None else dataset

    def write_files():
        with phase("writing results.nc"):
            with open(folder / SUMMARY_FILE, "w", encoding="utf-8") as handle:
                json.dump(summary(dataset, response.attrs, _wall_time(response)), handle, indent=1, ensure_ascii=False)
                handle.write("\n")
            write_netcdf(dataset, folder / RESULTS_FILE)

    # the files are written while a forked child draws part of the figures (its own lines: notify)
    figures.draw_result_figures(dataset, folder, _figure_outputs(response, figure_outputs), psd_outputs,
                                figure_groups, psd_at, notify=notify, alongside=write_files)


def _wall_time(response: RandomResponse) -> float:
    return float("nan") if response.wall_time_s is None else float(response.wall_time_s)


def _recorded_wall_time(directory: Path) -> float:
    """The wall time (s) in ``DIR/summary.json``; NaN when it is missing or unreadable."""
    try:
        value = json.loads((directory / SUMMARY_FILE).read_text(encoding="utf-8")).get("wall_time_s")
        return float("nan") if value is None else float(value)
    except (OSError, ValueError, TypeError, AttributeError):
        return float("nan")


def read_results(directory) -> "xarray.Dataset":
    """The Dataset of ``DIR/results.nc``, loaded into memory with the file closed; ``seed``
    restored to an int. InputError naming ``DIR`` when there is no result or it is not tbsym's."""
    from tbsym.solve.io.netcdf_files import read_netcdf, require_contents

    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: no such directory; expected the --out directory of `tbsym run` or `tbsym mc`")
    path = directory / RESULTS_FILE
    if not path.is_file():
        raise InputError(f"{directory}: no {RESULTS_FILE}; expected the --out directory of `tbsym run` or `tbsym mc`")
    expected = "the results.nc that `tbsym run` or `tbsym mc` writes"
    dataset = read_netcdf(path, "tbsym result", expected)
    require_contents(dataset, path, "tbsym result", expected, attributes=("tbsym_result_format",),
                     variables=("time", "source", "output", "sd", "max_sd", "t_max", "unit", "mean"))
    try:
        result_format = int(dataset.attrs["tbsym_result_format"])
    except (TypeError, ValueError):
        raise InputError(f"{path}: not a tbsym result: tbsym_result_format = "
                         f"{dataset.attrs['tbsym_result_format']!r} is not an integer; expected {expected}") from None
    if result_format > RESULT_FORMAT:
        raise InputError(
            f"{path}: tbsym_result_format = {dataset.attrs['tbsym_result_format']}: this tbsym reads "
            f"format ≤ {RESULT_FORMAT}; upgrade tbsym"
        )
    if "seed" in dataset.attrs:
        dataset.attrs["seed"] = int(dataset.attrs["seed"])
    if "wall_time_s" not in dataset.attrs:  # kept out of results.nc since it differs run to run
        dataset.attrs["wall_time_s"] = _recorded_wall_time(directory)
    return dataset
