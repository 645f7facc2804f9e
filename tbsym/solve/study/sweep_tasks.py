"""One case of a sweep as a task: run it (or merge its one-source parts) into its case directory.

A finished case is recognised by its parameter digest (:func:`finished`).

A case directory holds ``case.toml`` and the result of `tbsym run` (``results.nc`` written last,
recording the case's digest in the attribute ``sweep_case_digest``). A task never raises for its
case's own failures: they come back in :attr:`CaseOutcome.error`.

Only numpy is imported at module level (through :mod:`tbsym.solve.study.sweep_spec`).
"""

from __future__ import annotations

import math
import time as clock
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from tbsym.solve.io.files import staged_file
from tbsym.solve.config.case import case_from_dict
from tbsym.solve.study.sweep_spec import SweepCase, deep_copy

CASE_FILE = "case.toml"
# Attributes a case's results.nc carries so that the sweep recognises it.
DIGEST_ATTRIBUTE = "sweep_case_digest"


@dataclass(frozen=True)
class CaseTask:
    """What a worker needs to run one case: its resolved table and TOML text, its digest and
    the directory to write (absolute)."""

    name: str
    label: str
    digest: str
    data: dict
    text: str
    directory: str


@dataclass(frozen=True)
class CaseOutcome:
    """A task's report: ``error`` None when the case finished (its result is on disk),
    ``wall_time_s`` (s), the warnings the run raised, the worker's host name."""

    name: str
    label: str
    wall_time_s: float
    warnings: tuple[str, ...] = ()
    error: str | None = None
    details: str = ""
    host: str = ""


def run_case_task(task: CaseTask) -> CaseOutcome:
    """Run one case by PEM and write its result directory (``case.toml``, then the result of
    :func:`~tbsym.solve.io.results.write_results`, atomic, ``results.nc`` last). Never raises for
    the case's own failures: they come back in :attr:`CaseOutcome.error`."""
    import socket

    from tbsym.solve.methods.runner import run_pem_case

    start = clock.perf_counter()
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            case = case_from_dict(deep_copy(task.data), f"case {task.label}", task.text)
            response = run_pem_case(case)
        _write_case(task, response)
        error, details = None, ""
    except Exception as exception:  # reported per case; the other cases go on
        error = f"{type(exception).__name__}: {exception}".splitlines()[0]
        details = traceback.format_exc()
    return CaseOutcome(
        name=task.name, label=task.label, wall_time_s=clock.perf_counter() - start,
        warnings=tuple(dict.fromkeys(str(w.message) for w in caught)), error=error, details=details,
        host=socket.gethostname(),
    )


def _write_case(task: CaseTask, response) -> None:
    """The case directory: ``case.toml``, then the result (``results.nc`` last) with the digest."""
    from tbsym.solve.io.results import write_results

    response.attrs[DIGEST_ATTRIBUTE] = task.digest
    response.attrs["sweep_case_label"] = task.label
    directory = Path(task.directory)
    directory.mkdir(parents=True, exist_ok=True)
    _atomic_write_text(directory / CASE_FILE, task.text)
    write_results(response, directory)


def merge_case_task(task: CaseTask, part_directories: Sequence[Path | None]) -> CaseOutcome:
    """Write the result of a case with several sources as the merge of its finished one-source
    cases (:func:`~tbsym.solve.methods.runner.merge_source_runs`); an error outcome when a part is missing."""
    from tbsym.solve.io.results import read_results
    from tbsym.solve.methods.runner import merge_source_runs

    start = clock.perf_counter()
    if any(directory is None for directory in part_directories):
        return CaseOutcome(task.name, task.label, 0.0,
                           error="not computed: a one-source case it merges did not finish")
    try:
        parts = [read_results(directory) for directory in part_directories]
        response = merge_source_runs(parts, task.text, {
            "merged_from": " ".join(Path(directory).name for directory in part_directories),
            "parts_wall_time_s": float(sum(float(part.attrs.get("wall_time_s", math.nan)) for part in parts)),
            "case_name": task.data.get("case", {}).get("name", task.label),
        })
        response.wall_time_s = clock.perf_counter() - start
        _write_case(task, response)
        error, details = None, ""
    except Exception as exception:  # reported per case, as a computed case's failure
        error = f"{type(exception).__name__}: {exception}".splitlines()[0]
        details = traceback.format_exc()
    return CaseOutcome(task.name, task.label, clock.perf_counter() - start, error=error, details=details)


def finished(directory: str | Path, digest: str) -> bool:
    """True when ``directory`` holds a complete result (``results.nc``, written last) of the
    case with this parameter digest."""
    path = Path(directory) / "results.nc"
    if not path.is_file():
        return False
    from tbsym.solve.io.netcdf_files import global_attribute

    # netCDF3 (earlier tbsym) or netCDF4, the header only; None when unreadable: not finished
    return global_attribute(path, DIGEST_ATTRIBUTE) == digest


def finished_directory(cases_dir: Path, case: SweepCase) -> Path | None:
    """The directory holding a finished result of ``case``: its own, or one of another sweep
    with the same parameters (same digest)."""
    own = cases_dir / case.name
    if finished(own, case.digest):
        return own
    for other in sorted(cases_dir.glob(f"*-{case.digest}")):
        if other != own and finished(other, case.digest):
            return other
    return None


def _atomic_write_text(path: Path, text: str) -> None:
    with staged_file(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
