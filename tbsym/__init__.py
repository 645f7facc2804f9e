"""tbsym: random vibration of trains crossing bridges during earthquakes.

Flow: ``tbsym.derive`` (SymPy, run only to regenerate) -> ``tbsym.generated``
(checked-in CasADi functions plus a manifest) -> ``tbsym.solve`` (numeric layer).

The public face, one function per thing a user does (each mirrors a command):

- :func:`load_case` a case file (TOML) into a validated :class:`Case`;
- :func:`run` the pseudo-excitation analysis (``tbsym run``);
- :func:`run_monte_carlo` the Monte Carlo analysis (``tbsym mc``);
- :func:`history` deterministic time histories under a record (``tbsym history``);
- :func:`read_results` a result directory back as an xarray Dataset;
- :func:`export_csv` a result directory as CSV files (``tbsym export``);
- :func:`compare` the SD curves of two results (``tbsym compare``).

Quantities are SI throughout: s, m, rad, m/s, m/s², N; PSDs two-sided in ω (rad/s).
``import tbsym`` is light: numpy, SciPy, CasADi and xarray are imported when a function is
first called, and the types (:class:`Case`, :class:`RandomResponse`, :class:`HistoryResult`,
:class:`GroundRecord`, :class:`Comparison`) when first named (PEP 562).
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING

from tbsym.errors import InputError

if TYPE_CHECKING:
    import xarray

    from tbsym.solve.config.case import Case
    from tbsym.solve.io.compare import Comparison
    from tbsym.solve.methods.history import HistoryResult
    from tbsym.solve.excitation.records import GroundRecord
    from tbsym.solve.io.results import RandomResponse

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "load_case",
    "run",
    "run_monte_carlo",
    "history",
    "read_results",
    "export_csv",
    "compare",
    "Case",
    "RandomResponse",
    "HistoryResult",
    "GroundRecord",
    "Comparison",
    "InputError",
]

# name -> module that defines it; imported on first access (PEP 562) so that `import tbsym`
# (and `tbsym --help`, which imports it for __version__) does not pull in numpy and the rest.
_LAZY = {
    "Case": "tbsym.solve.config.case",
    "RandomResponse": "tbsym.solve.io.results",
    "HistoryResult": "tbsym.solve.methods.history",
    "GroundRecord": "tbsym.solve.excitation.records",
    "Comparison": "tbsym.solve.io.compare",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'tbsym' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later accesses skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def _as_case(case) -> "Case":
    """A Case as is; a path (str or os.PathLike) read with :func:`load_case`; None the Sect. 6.1 case."""
    from tbsym.solve.config.case import Case, load_case as _load

    if isinstance(case, Case):
        return case
    if case is None or isinstance(case, (str, os.PathLike)):
        return _load(case)
    raise TypeError(f"case: expected a tbsym.Case, a case file's path or None; got {type(case).__name__}")


def load_case(path: str | os.PathLike | None = None) -> "Case":
    """Read and validate a case file (TOML); ``None`` gives the paper's Sect. 6.1 case.

    Every key of the file is optional and defaults to the Sect. 6.1 case
    (``tbsym/data/cases/sect61.toml``; the README's "Case files" lists the keys). The
    :class:`Case` holds SI quantities: ``speed`` in m/s, ``lead_in`` in m, ``dt`` and
    ``duration`` in s (``None``: derived at run time), the output names and their points.
    Raises :class:`InputError` naming the file and every bad field. A case held in memory
    comes from :func:`tbsym.solve.config.case.case_from_dict` (a dict shaped like the TOML file).

    >>> import tbsym
    >>> case = tbsym.load_case()                  # or tbsym.load_case("my_case.toml")
    >>> case.name, case.speed, len(case.vehicles)  # speed in m/s (180 km/h)
    ('sect61', 50.0, 11)
    >>> case.outputs[:2]
    ('locomotive.lateral_acceleration', 'locomotive.vertical_acceleration')
    """
    from tbsym.solve.config.case import load_case as _load

    return _load(path)


def run(case: "Case | str | os.PathLike | None" = None, out: str | os.PathLike | None = None, *,
        overwrite: bool = False, progress: bool = False, sources=None) -> "RandomResponse":
    """The pseudo-excitation (PEM) analysis of ``case``, as ``tbsym run`` makes it.

    ``case``: a :class:`Case`, a case file's path, or ``None`` for the Sect. 6.1 case.
    Returns the :class:`RandomResponse`: ``time`` (s), ``variance`` (source, output, time) in
    unit² of each output (``units``: m, m/s, m/s², rad, N), ``mean`` (output, time) the gravity
    response in the unit, ``omega`` (rad/s) with ``psd`` (unit²·s/rad, two-sided) at ``psd_time``
    (s). ``out``: also write the result directory (``results.nc``, ``summary.json``, the figures
    ``sd_GROUP.png``, ``psd_map_GROUP.png`` and ``psd_GROUP.png`` per output group — vehicles,
    bridge, wheel_forces — and, unless the case disables it, ``assessment.json``: running safety
    and ride comfort). It must be new or empty or, with ``overwrite``, an earlier tbsym result (replaced
    as a whole); it is checked before computing and written in one step. ``progress``: a
    progress bar on a terminal. ``sources``: the random sources
    (:class:`~tbsym.solve.excitation.sources.RandomSource`; default those the case names), for
    a source of your own. Raises :class:`InputError` on bad input; a coarse time step is
    reported with a :class:`UserWarning`.

    A tiny case (one locomotive, ten bridge modes, coarse bands, 0.2 s; ride comfort assessed,
    no wheel forces) computes in about a second:

    >>> import tempfile, tbsym
    >>> from pathlib import Path
    >>> from tbsym.solve.config.case import case_from_dict
    >>> tiny = case_from_dict({"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive"]},
    ...     "excitation": {"earthquake": {"band": [1.0, 25.0]}, "irregularity": {"band": [0.1, 0.8]}},
    ...     "analysis": {"duration": 0.2}, "grid": {"n_base": 4, "points_per_halfwidth": 0.25},
    ...     "outputs": {"names": ["locomotive.lateral_acceleration"]}, "assessment": {"vehicles": []}},
    ...     "tiny.toml")
    >>> out = Path(tempfile.mkdtemp()) / "tiny"
    >>> response = tbsym.run(tiny, out)
    >>> response.method, response.sources
    ('pem', ('earthquake', 'irregularity'))
    >>> response.outputs[0], response.units[0]
    ('locomotive.lateral_acceleration', 'm/s^2')
    >>> sd = response.all_variances()[-1] ** 0.5  # SD(t) of every output, all sources combined
    >>> sd.shape == (len(response.outputs), response.time.size)
    True
    >>> sorted(path.name for path in out.iterdir())
    ['assessment.json', 'psd_map_vehicles.png', 'psd_vehicles.png', 'results.nc', 'sd_vehicles.png', 'summary.json']
    """
    from tbsym.solve.io.files import check_output_directory
    from tbsym.solve.io.progress import step_progress
    from tbsym.solve.methods.runner import run_pem_case

    if out is not None:
        check_output_directory(out, overwrite, field="out")  # fails now, not after computing
    case = _as_case(case)
    with step_progress("PEM", enabled=progress) as bar:
        response = run_pem_case(case, progress=bar, sources=sources)
    if out is not None:
        from tbsym.solve.post.assessment_files import write_assessed_results

        write_assessed_results(response, case, out, overwrite=overwrite)
    return response


def run_monte_carlo(case: "Case | str | os.PathLike | None", n_samples: int, seed: int,
                    out: str | os.PathLike | None = None, *, chunk_size: int | None = None,
                    overwrite: bool = False, progress: bool = False, sources=None,
                    workers: int | None = None, scheduler: str | None = None) -> "RandomResponse":
    """The Monte Carlo analysis of ``case`` on the same engine, as ``tbsym mc`` makes it.

    ``case`` as in :func:`run` (``None``: Sect. 6.1). ``n_samples`` (≥ 2) seeded samples of
    every source; ``seed`` (integer ≥ 0) fixes them: sample i depends on (seed, i) only, and
    ``chunk_size`` (samples integrated together; default as many as fit in memory) changes
    the numbers by rounding only (relative 1e-14). Returns a :class:`RandomResponse` (method
    ``"monte_carlo"``): the ensemble variance (unit²) per source and combined, the gravity mean
    (unit), 95 % chi-square bands ``sd_lower``/``sd_upper`` of the SDs (unit) and every
    sample's maximum and minimum over time (unit; ``sample_max``/``sample_min``); no PSD. ``out``, ``overwrite``,
    ``progress`` and ``sources`` as in :func:`run` (no PSD figures; the running-safety events of
    ``assessment.json`` are counted over the samples). ``workers`` (integer ≥ 1) runs the chunks
    on a Dask LocalCluster of that many single-threaded processes, ``scheduler`` (an address
    such as ``"tcp://host:8786"``) on the workers of a running scheduler, as ``tbsym mc
    --workers``/``--scheduler`` do (default: serial, in this process); the numbers equal a
    serial run's to rounding. With ``out``, every finished chunk is kept in ``OUT.partial``
    until the result is written: a run stopped part-way, called again with the same arguments,
    integrates only the chunks it had not finished. Raises :class:`InputError` on bad input.

    >>> import tbsym
    >>> from tbsym.solve.config.case import case_from_dict
    >>> tiny = case_from_dict({"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive"]},
    ...     "excitation": {"earthquake": {"band": [1.0, 25.0]}, "irregularity": {"band": [0.1, 0.8]}},
    ...     "analysis": {"duration": 0.2}, "grid": {"n_base": 4, "points_per_halfwidth": 0.25},
    ...     "outputs": {"names": ["locomotive.lateral_acceleration"]}, "assessment": {"vehicles": []}},
    ...     "tiny.toml")
    >>> ensemble = tbsym.run_monte_carlo(tiny, n_samples=8, seed=1)
    >>> ensemble.method, ensemble.n_samples, ensemble.seed
    ('monte_carlo', 8, 1)
    >>> bool((ensemble.sd_lower <= ensemble.sd_upper).all())  # 95 % band of each SD(t)
    True
    """
    from tbsym.solve.io.files import check_output_directory
    from tbsym.solve.methods.montecarlo import run_mc_case
    from tbsym.solve.methods.montecarlo_checkpoints import checkpoints_beside
    from tbsym.solve.methods.task_execution import requested_executor
    from tbsym.solve.io.progress import step_progress
    from tbsym.validation import check_integer

    if workers is not None:
        workers = check_integer("workers", workers, 1)
        if scheduler is not None:
            raise InputError("workers sets the size of a LocalCluster; with scheduler the cluster has its own")
    checkpoints = None
    if out is not None:
        target = check_output_directory(out, overwrite, field="out")
        checkpoints = checkpoints_beside(target, out)
    case = _as_case(case)
    executor = requested_executor(scheduler, workers)
    if workers is not None and executor.serial:
        import warnings

        warnings.warn(f"workers = {workers}: {executor.description}; pip install -e '.[distributed]' for workers",
                      stacklevel=2)
    try:
        with step_progress("Monte Carlo", enabled=progress) as bar:
            response = run_mc_case(case, n_samples, seed, chunk_size, bar, sources=sources, executor=executor,
                                   checkpoints=checkpoints)
    finally:
        executor.close()
    if out is not None:
        from tbsym.solve.post.assessment_files import write_assessed_results

        write_assessed_results(response, case, out, overwrite=overwrite)
        checkpoints.remove()  # the result is published: its chunks are no longer needed
    return response


def history(case: "Case | str | os.PathLike | None", ground_motion=None, irregularity=None,
            out: str | os.PathLike | None = None, *, vertical: str | os.PathLike | None = None,
            units: str | None = None, scale: float = 1.0, baseline: str = "constant",
            dt: float | None = None, overwrite: bool = False, progress: bool = False) -> "HistoryResult":
    """Deterministic time histories of ``case``'s outputs, as ``tbsym history`` makes them.

    ``case`` as in :func:`run` (``None``: Sect. 6.1). At least one input:

    - ``ground_motion``: the left abutment's ground acceleration, applied to every foundation
      with the case's wave-passage lag x/ve: a CSV file with a header row ``time`` (s, from 0
      in a uniform step), ``lateral``, ``vertical`` in ``units`` (``"m/s2"``, the default,
      ``"g"`` or ``"gal"``); or a PEER NGA ``.AT2`` file (in g) of the lateral component, with
      ``vertical`` an AT2 file of the vertical one (or ``vertical`` alone); or a
      :class:`GroundRecord` (m/s²). ``scale`` (> 0) multiplies a file's record after the
      units; a peak above 5 g is refused as a unit mix-up. ``baseline``: ``"constant"``
      subtracts the constant acceleration that brings the final ground velocity to zero,
      ``"none"`` integrates the record as it is;
    - ``irregularity``: a CSV file with columns ``x`` (m, from the bridge's left end), ``ry``
      (m), ``rtheta`` (rad), ``rz`` (m) covering every wheelset's route.

    ``dt`` (s) overrides the case's time step (a whole multiple of the record's step). Returns a
    :class:`HistoryResult`: ``time`` (s), ``response`` (output, time) the total absolute
    response (gravity + inputs) and ``gravity`` the gravity-only part, in each output's unit
    (``units``). ``out``: also write ``history.csv``, ``history.nc`` and ``history.png`` (rules
    as in :func:`run`). Raises :class:`InputError` on bad input and
    :class:`tbsym.solve.engine.newmark_stability.NonFiniteStateError` if the integration blows up.

    >>> import math, tempfile, tbsym
    >>> from pathlib import Path
    >>> from tbsym.solve.config.case import case_from_dict
    >>> tiny = case_from_dict({"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive"]},
    ...     "excitation": {"earthquake": {"band": [1.0, 25.0]}, "irregularity": {"band": [0.1, 0.8]}},
    ...     "analysis": {"duration": 0.2}, "grid": {"n_base": 4, "points_per_halfwidth": 0.25},
    ...     "outputs": {"names": ["locomotive.lateral_acceleration"]}, "assessment": {"vehicles": []}},
    ...     "tiny.toml")
    >>> folder = Path(tempfile.mkdtemp())
    >>> rows = [f"{k * 0.005:.3f},{0.5 * math.sin(30 * k * 0.005):.6f},0" for k in range(41)]
    >>> _ = (folder / "pulse.csv").write_text("time,lateral,vertical\\n" + "\\n".join(rows) + "\\n")
    >>> result = tbsym.history(tiny, folder / "pulse.csv")  # out=DIR: also write the three files
    >>> round(result.attrs["dt_s"], 6)  # s: the largest multiple of 0.005 s ≤ 0.5/(25 rad/s)
    0.02
    >>> result.outputs, result.units
    (('locomotive.lateral_acceleration',), ('m/s^2',))
    >>> result.response.shape == result.gravity.shape == (len(result.outputs), result.time.size)
    True
    """
    from tbsym.solve.io.files import check_output_directory
    from tbsym.solve.methods.history import run_history, write_history
    from tbsym.solve.io.progress import step_progress
    from tbsym.solve.excitation.records import GroundRecord, read_ground_motion

    if ground_motion is None and vertical is None and irregularity is None:
        raise InputError("history: give ground_motion, vertical, irregularity or several")
    if out is not None:
        check_output_directory(out, overwrite, what="history", field="out")
    if isinstance(ground_motion, GroundRecord):
        if vertical is not None or units is not None or scale != 1.0:
            raise InputError("vertical, units and scale apply to a record file; a GroundRecord is in m/s² already")
        record = ground_motion
    elif ground_motion is not None or vertical is not None:
        record = read_ground_motion(ground_motion, vertical=vertical, units=units, scale=scale)
    else:
        if units is not None or scale != 1.0:
            raise InputError("units and scale apply to a ground-motion record; give ground_motion")
        record = None
    case = _as_case(case)
    with step_progress("history", enabled=progress) as bar:
        result = run_history(case, record, irregularity, dt=dt, baseline=baseline, progress=bar)
    if out is not None:
        write_history(result, out, overwrite=overwrite)
    return result


def read_results(directory: str | os.PathLike) -> "xarray.Dataset":
    """The result in ``directory`` (the ``out`` of :func:`run` or :func:`run_monte_carlo`, the
    ``--out`` of ``tbsym run`` or ``tbsym mc``) as an xarray Dataset, loaded into memory.

    Coordinates ``time`` (s), ``source`` (the sources and ``"combined"``), ``output``, and along
    ``output`` the units: ``unit`` (kept by a selection), ``variance_unit``, ``psd_unit``
    (UDUNITS); CF-1.10 attributes (``Conventions``, ``title``, ``history``, ``source``,
    ``references``) and ``units``/``long_name`` on every variable. Variables
    ``sd`` (source, output, time) in each output's ``unit``, ``variance`` (unit²), ``mean`` (the
    gravity response, unit), ``max_sd`` and ``t_max`` (s) per source and output, and for PEM
    ``psd`` (unit²·s/rad, two-sided, over ``omega`` in rad/s at ``psd_time`` in s); the case's
    TOML and the run's settings in ``attrs``. Raises :class:`InputError` naming the directory
    when it holds no tbsym result.

    >>> import tempfile, tbsym
    >>> from pathlib import Path
    >>> from tbsym.solve.config.case import case_from_dict
    >>> tiny = case_from_dict({"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive"]},
    ...     "excitation": {"earthquake": {"band": [1.0, 25.0]}, "irregularity": {"band": [0.1, 0.8]}},
    ...     "analysis": {"duration": 0.2}, "grid": {"n_base": 4, "points_per_halfwidth": 0.25},
    ...     "outputs": {"names": ["locomotive.lateral_acceleration"]}, "assessment": {"vehicles": []}},
    ...     "tiny.toml")
    >>> out = Path(tempfile.mkdtemp()) / "tiny"
    >>> _ = tbsym.run(tiny, out)
    >>> results = tbsym.read_results(out)
    >>> list(results["source"].values)
    ['earthquake', 'irregularity', 'combined']
    >>> locomotive = results.sel(source="combined", output="locomotive.lateral_acceleration")
    >>> str(locomotive["unit"].values), float(locomotive["max_sd"]) > 0, float(locomotive["t_max"]) <= 0.2
    ('m/s^2', True, True)
    """
    from tbsym.solve.io.results import read_results as _read

    return _read(directory)


def export_csv(directory: str | os.PathLike, out: str | os.PathLike, psd_times=None) -> dict[str, int]:
    """Export the result in ``directory`` (of :func:`run`, :func:`run_monte_carlo` or
    :func:`history`) to CSV files in ``out``, a new or empty directory, as ``tbsym export`` does:
    ``sd.csv``, ``max_sd.csv``, ``mean.csv``, ``psd.csv`` (PEM) from ``results.nc`` and
    ``history.csv`` from ``history.nc``, one long-format file per quantity with a header row
    naming the columns and units (s, rad/s, each row's unit), every number exact (it reads back
    as the same float); ``psd_times`` (s): the PSD only at the kept times nearest to these.
    Returns {file name: data rows}; :class:`InputError` naming the directory
    when it holds no tbsym result or ``out`` is not new or empty, and nothing is written then.

    >>> import csv, tempfile, numpy as np, tbsym
    >>> from pathlib import Path
    >>> from tbsym.solve.io.results import write_results
    >>> root = Path(tempfile.mkdtemp())
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> result = tbsym.RandomResponse(time=t, sources=("earthquake",), outputs=("locomotive.roll_displacement",),
    ...     units=("rad",), variance=(1e-3 * (1 + t))[None, None] ** 2, mean=np.zeros((1, 5)), method="pem",
    ...     omega=np.array([1.0, 2.0]), psd_time=t[::2], psd=np.ones((1, 1, 2, 3)))
    >>> _ = write_results(result, root / "run")
    >>> tbsym.export_csv(root / "run", root / "csv")
    {'sd.csv': 10, 'max_sd.csv': 2, 'mean.csv': 5, 'psd.csv': 12}
    >>> rows = list(csv.reader(open(root / "csv" / "max_sd.csv")))
    >>> rows[0], rows[1]
    (['source', 'output', 'unit', 'max_sd [unit]', 't_max [s]'], ['earthquake', 'locomotive.roll_displacement', 'rad', '0.002', '1.0'])
    """
    from tbsym.solve.io.csv_export import export_csv as _export

    return _export(directory, out, psd_times)


def _as_dataset(result, letter: str):
    """(Dataset, label) of a result directory, an xarray Dataset or a RandomResponse."""
    from tbsym.solve.io.results import RandomResponse, read_results as _read, to_dataset

    if isinstance(result, (str, os.PathLike)):
        return _read(result), str(result)
    if isinstance(result, RandomResponse):
        return to_dataset(result), letter
    if hasattr(result, "data_vars"):  # an xarray Dataset, e.g. from read_results
        return result, letter
    raise TypeError(f"{letter}: expected a result directory, an xarray Dataset or a RandomResponse; "
                    f"got {type(result).__name__}")


def compare(a, b, *, outputs=None, source: str = "combined", out: str | os.PathLike | None = None) -> "Comparison":
    """The SD curves of result ``a`` against the reference ``b``, as ``tbsym compare A B``.

    ``a``, ``b``: result directories, xarray Datasets (:func:`read_results`) or
    :class:`RandomResponse` objects (:func:`run`, :func:`run_monte_carlo`) on the same time
    axis (s); their frequency grids may differ. ``outputs``: the names compared (default every
    output both have); ``source``: whose SD (default ``"combined"``, all sources together).
    Returns a :class:`Comparison`: per output (``rows``) the peak SD of each (the output's
    unit) and its time (s), the curve difference ``max_t |a(t) − b(t)| / max_t b(t)`` and the
    maxima difference ``max_t a / max_t b − 1`` (fractions: 0.107 = 10.7 %).
    ``comparison.table()`` is the table the command prints, ``comparison.to_json()`` the
    content of ``compare.json``; ``out``: also write ``compare.json`` and ``compare.png``
    there. Raises :class:`InputError` naming what differs (time axes, outputs, units, source).

    A grid-convergence check of the tiny case: a coarse frequency grid against a denser one.

    >>> import tbsym
    >>> from tbsym.solve.config.case import case_from_dict
    >>> settings = {"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive"]},
    ...     "excitation": {"earthquake": {"band": [1.0, 25.0]}, "irregularity": {"band": [0.1, 0.8]}},
    ...     "analysis": {"duration": 0.2}, "grid": {"n_base": 4, "points_per_halfwidth": 0.25},
    ...     "outputs": {"names": ["locomotive.lateral_acceleration"]}, "assessment": {"vehicles": []}}
    >>> coarse = tbsym.run(case_from_dict(settings, "coarse.toml"))
    >>> settings["grid"] = {"n_base": 12, "points_per_halfwidth": 0.5}
    >>> dense = tbsym.run(case_from_dict(settings, "dense.toml"))
    >>> comparison = tbsym.compare(coarse, dense)
    >>> print(comparison.table())  # doctest: +ELLIPSIS
    A: A (PEM)
    B: B (PEM), the reference
    source: combined
    curve diff = max_t |a(t) - b(t)| / max_t b(t);  maxima diff = max_t a(t) / max_t b(t) - 1
    ...
    >>> row = comparison.rows[0]
    >>> row.output, row.unit, 0 <= row.curve_difference < 1
    ('locomotive.lateral_acceleration', 'm/s^2', True)
    """
    from tbsym.solve.io.compare import compare_datasets, write_comparison

    dataset_a, label_a = _as_dataset(a, "A")
    dataset_b, label_b = _as_dataset(b, "B")
    comparison = compare_datasets(dataset_a, dataset_b, outputs, source, label_a, label_b)
    if out is not None:
        write_comparison(comparison, dataset_a, dataset_b, out)
    return comparison
