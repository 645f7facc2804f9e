"""CSV export of a result directory (``tbsym export``): one long-format CSV per quantity, for
spreadsheets.

From ``results.nc`` (``tbsym run`` or ``tbsym mc``):

- ``sd.csv``: ``source, output, unit, time [s], sd [unit]`` (Monte Carlo: and ``sd_lower [unit]``,
  ``sd_upper [unit]``, the confidence band), one row per source, output and time step;
- ``max_sd.csv``: ``source, output, unit, max_sd [unit], t_max [s]``;
- ``mean.csv``: ``output, unit, time [s], mean [unit]``, the deterministic (gravity) response;
- ``psd.csv`` (PEM): ``source, output, psd_unit, omega [rad/s], psd_time [s], psd [psd_unit]``,
  two-sided in ω, the output's unit squared per rad/s (``psd_unit`` in UDUNITS form, e.g.
  "m2 s-3" for an acceleration); every kept PSD time, or only the kept times nearest to the
  ``psd_times`` asked for (the full S(ω, t) of the paper's Sect. 6.1 case is about 4.6 million
  rows, some 450 MB);

from ``history.nc`` (``tbsym history``):

- ``history.csv``: ``output, unit, time [s], response [unit], gravity [unit]``, the total response
  and the gravity-only response.

``unit`` is the row's SI unit; a column header ``name [unit]`` says the column is in the row's
unit, ``name [s]`` that it is in seconds. Numbers are written as Python's ``repr`` writes
them: the shortest decimal that reads back as the same binary64 value (at most 17 significant
digits, "0.05" rather than "0.050000000000000003"), so the CSV holds exactly the netCDF numbers. Names are quoted as CSV requires. The files are staged and published in one rename
(:func:`~tbsym.solve.io.files.staged_directory`): a failure leaves nothing at the output path.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.io.files import staged_directory
from tbsym.solve.io.netcdf_files import psd_unit, read_netcdf, require_contents
from tbsym.validation import check_number

if TYPE_CHECKING:
    import xarray

RESULTS_FILE = "results.nc"
HISTORY_FILE = "history.nc"
EXPECTED_DIRECTORY = "the --out directory of `tbsym run`, `tbsym mc` or `tbsym history`"


def _field(text) -> str:
    """``text`` as one CSV field (quoted when it holds a comma, quote or line break)."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="").writerow([str(text)])
    return buffer.getvalue()


def _write_block(handle, labels: Iterable[str], columns: list[np.ndarray]) -> int:
    """Rows of the text fields ``labels`` followed by the float ``columns`` (equal lengths);
    returns the row count."""
    prefix = "".join(_field(label) + "," for label in labels)
    table = np.column_stack([np.asarray(column, dtype=float).ravel() for column in columns]).tolist()
    handle.writelines(prefix + ",".join(map(repr, row)) + "\n" for row in table)
    return len(table)


def _open(path: Path, header: list[str]):
    handle = open(path, "w", encoding="utf-8", newline="")
    handle.write(",".join(_field(name) for name in header) + "\n")
    return handle


def _strings(values) -> list[str]:
    return [str(value) for value in np.asarray(values).ravel()]


def kept_psd_times(dataset: "xarray.Dataset", psd_times=None) -> np.ndarray:
    """The indices along ``psd_time`` to export: all, or those nearest to each of ``psd_times``
    (s, within the kept range; repeats once). InputError naming ``--psd-time`` otherwise."""
    if psd_times is None:
        return np.arange(dataset.sizes.get("psd_time", 0))
    if "psd" not in dataset:
        raise InputError(f"--psd-time {psd_times[0]}: this result keeps no PSD (a Monte Carlo result); "
                         "leave --psd-time out")
    kept = dataset["psd_time"].values
    chosen = []
    for value in psd_times:
        time = check_number("--psd-time", value, minimum=float(kept[0]), maximum=float(kept[-1]), text=True,
                            why="(s, within the kept PSD times)")
        chosen.append(int(np.argmin(np.abs(kept - time))))
    return np.array(sorted(set(chosen)))


def write_results_csv(dataset: "xarray.Dataset", folder: Path, psd_times=None) -> dict[str, int]:
    """Write ``sd.csv``, ``max_sd.csv``, ``mean.csv`` and (PEM) ``psd.csv`` of a ``results.nc``
    Dataset into ``folder`` (the PSD at the kept times nearest to ``psd_times``, s, or at all);
    returns {file name: data rows}."""
    sources, outputs, units = _strings(dataset["source"].values), _strings(dataset["output"].values), \
        _strings(dataset["unit"].values)
    time = dataset["time"].values
    band = "sd_lower" in dataset and "sd_upper" in dataset
    rows: dict[str, int] = {}

    header = ["source", "output", "unit", "time [s]", "sd [unit]"]
    header += ["sd_lower [unit]", "sd_upper [unit]"] if band else []
    with _open(folder / "sd.csv", header) as handle:
        count = 0
        for source in sources:
            for output, unit in zip(outputs, units):
                point = {"source": source, "output": output}
                columns = [time, dataset["sd"].sel(point).values]
                if band:
                    columns += [dataset["sd_lower"].sel(point).values, dataset["sd_upper"].sel(point).values]
                count += _write_block(handle, (source, output, unit), columns)
        rows["sd.csv"] = count

    with _open(folder / "max_sd.csv", ["source", "output", "unit", "max_sd [unit]", "t_max [s]"]) as handle:
        count = 0
        for source in sources:
            for output, unit in zip(outputs, units):
                point = {"source": source, "output": output}
                count += _write_block(handle, (source, output, unit),
                                      [dataset["max_sd"].sel(point).values, dataset["t_max"].sel(point).values])
        rows["max_sd.csv"] = count

    with _open(folder / "mean.csv", ["output", "unit", "time [s]", "mean [unit]"]) as handle:
        rows["mean.csv"] = sum(_write_block(handle, (output, unit), [time, dataset["mean"].sel(output=output).values])
                               for output, unit in zip(outputs, units))

    if "psd" in dataset:
        # files of earlier tbsym versions have no psd_unit coordinate: derived from the unit
        psd_units = (_strings(dataset["psd_unit"].values) if "psd_unit" in dataset.variables
                     else [psd_unit(unit) for unit in units])
        chosen = kept_psd_times(dataset, psd_times)
        omega, psd_time = dataset["omega"].values, dataset["psd_time"].values[chosen]
        omega_grid, time_grid = np.meshgrid(omega, psd_time, indexing="ij")
        psd = dataset["psd"].transpose("source", "output", "omega", "psd_time").isel(psd_time=chosen)
        header = ["source", "output", "psd_unit", "omega [rad/s]", "psd_time [s]", "psd [psd_unit]"]
        with _open(folder / "psd.csv", header) as handle:
            count = 0
            for source in sources:
                for output, unit in zip(outputs, psd_units):
                    values = psd.sel(source=source, output=output).values
                    count += _write_block(handle, (source, output, unit), [omega_grid, time_grid, values])
            rows["psd.csv"] = count
    return rows


def write_history_csv(dataset: "xarray.Dataset", folder: Path) -> dict[str, int]:
    """Write ``history.csv`` (long format) of a ``history.nc`` Dataset into ``folder``."""
    time = dataset["time"].values
    header = ["output", "unit", "time [s]", "response [unit]", "gravity [unit]"]
    with _open(folder / "history.csv", header) as handle:
        count = sum(_write_block(handle, (output, unit), [time, dataset["response"].sel(output=output).values,
                                                          dataset["gravity"].sel(output=output).values])
                    for output, unit in zip(_strings(dataset["output"].values), _strings(dataset["unit"].values)))
    return {"history.csv": count}


def read_result_directory(directory) -> dict[str, "xarray.Dataset"]:
    """The Datasets of ``DIR/results.nc`` and/or ``DIR/history.nc`` by file name; InputError
    naming ``DIR`` when it is no tbsym result directory, or the file when it is not tbsym's."""
    from tbsym.solve.io.results import read_results

    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: no such directory; expected {EXPECTED_DIRECTORY}")
    found: dict[str, "xarray.Dataset"] = {}
    if (directory / RESULTS_FILE).is_file():
        found[RESULTS_FILE] = read_results(directory)
    if (directory / HISTORY_FILE).is_file():
        path = directory / HISTORY_FILE
        what, expected = "tbsym history result", "the history.nc that `tbsym history` writes"
        dataset = read_netcdf(path, what, expected)
        require_contents(dataset, path, what, expected, attributes=("tbsym_version",),
                         variables=("time", "output", "unit", "response", "gravity"))
        found[HISTORY_FILE] = dataset
    if not found:
        raise InputError(f"{directory}: not a tbsym result directory (no {RESULTS_FILE} or {HISTORY_FILE}); "
                         f"expected {EXPECTED_DIRECTORY}")
    return found


def export_csv(directory, out, psd_times=None) -> dict[str, int]:
    """Export the result directory ``directory`` to CSV files in the new or empty directory
    ``out`` (published in one rename); ``psd_times`` (s): export the PSD only at the kept times
    nearest to these (default all). Returns {file name: data rows}. InputError, before anything
    is written, when ``directory`` is no tbsym result, ``psd_times`` are outside the kept times
    or ``out`` is unusable (exists and is not an empty directory, or lies inside ``directory``)."""
    datasets = read_result_directory(directory)
    if psd_times is not None:
        if RESULTS_FILE not in datasets:
            raise InputError(f"--psd-time {psd_times[0]}: {directory} holds a history, which keeps no PSD; "
                             "leave --psd-time out")
        kept_psd_times(datasets[RESULTS_FILE], psd_times)  # checked before anything is written
    target = Path(out)
    if str(out).strip() and Path(directory).resolve() in [target.resolve(), *target.resolve().parents]:
        raise InputError(f"--out {out}: inside the result directory {directory}, which holds tbsym's files "
                         "alone; choose a directory outside it")
    if target.is_dir() and os.listdir(target):
        raise InputError(f"--out {out}: exists and is not empty; tbsym export writes only into a new or empty "
                         "directory")
    rows: dict[str, int] = {}
    with staged_directory(target, "CSV files", overwrite=False, field="--out") as staging:
        if RESULTS_FILE in datasets:
            rows |= write_results_csv(datasets[RESULTS_FILE], staging, psd_times)
        if HISTORY_FILE in datasets:
            rows |= write_history_csv(datasets[HISTORY_FILE], staging)
    return rows
