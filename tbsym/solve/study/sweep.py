"""Running a sweep into its output directory: pending cases as tasks, then ``sweep.nc`` and the figures.

A sweep file (:mod:`tbsym.solve.study.sweep_spec`) names a base case and axes of case fields; every
case is one PEM run (:mod:`tbsym.solve.study.sweep_tasks`), executed serially or on Dask
(:mod:`tbsym.solve.study.sweep_execution`), and the results are combined into one Dataset
(:mod:`tbsym.solve.study.sweep_dataset`) and drawn (:mod:`tbsym.solve.study.sweep_figures`).

On disk (``OUT`` = ``--out``)::

    OUT/cases/<label>-<digest>/   case.toml and the result of `tbsym run` (results.nc written last)
    OUT/sweep.nc                  the combined Dataset (layout: :mod:`tbsym.solve.study.sweep_dataset`)
    OUT/figures/*.png             the figures the axes allow (see :func:`tbsym.solve.study.sweep_figures.plot_sweep`;
                                  a warning names each one left out and why)

``digest`` is a hash of the case's resolved parameters (the case table without its ``[case]``
name and description; integers hashed as floats, ``"inf"`` as infinity): the same physics gets
the same directory whatever the sweep, so sweeps sharing an ``OUT`` share finished cases.
A case is finished when its ``results.nc`` exists and records that digest; finished cases are
skipped, so re-running a killed or failed sweep computes only what is missing. ``OUT`` must be on
a file system every worker can write (any LocalCluster; a shared disk for a remote cluster); one
sweep at a time writes into an ``OUT`` (a lock file says so).

Independent sources (Eq. 41): when a case with several sources has all its one-source versions
(the same case up to ``excitation.sources``) in the sweep, those run on its time step (their
``analysis.dt`` is set to it unless the case sets one) and the case itself is written as their
merge (:func:`~tbsym.solve.study.sweep_tasks.merge_case_task`, in-process after the tasks) instead of running again: Fig. 13's
three excitation cases cost two runs per speed. A test checks the merge against the case's own run.

Only numpy is imported at module level; xarray, matplotlib, Dask and tqdm when needed.
"""

from __future__ import annotations

import contextlib
import itertools
import shutil
import time as clock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from tbsym.errors import InputError
from tbsym.solve.study.sweep_dataset import SWEEP_FILE, combine, write_sweep_dataset
from tbsym.solve.study.sweep_execution import choose_executor
from tbsym.solve.study.sweep_figures import plot_sweep
from tbsym.solve.study.sweep_spec import Sweep
from tbsym.solve.study.sweep_tasks import CASE_FILE, CaseOutcome, CaseTask, finished, finished_directory, merge_case_task

CASES_SUBDIR = "cases"
FIGURES_SUBDIR = "figures"
LOCK_FILE = ".tbsym-sweep.lock"


class SweepFailed(Exception):
    """Some cases failed; the finished ones are on disk and a re-run computes only the rest."""

    def __init__(self, failures: list[CaseOutcome], out: Path):
        self.failures = failures
        self.out = out
        first = failures[0]
        super().__init__(
            f"{len(failures)} case(s) failed (first: {first.label}: {first.error}); the finished cases are "
            f"kept in {out / CASES_SUBDIR}, re-run the sweep to compute the rest"
        )


@dataclass
class SweepRun:
    """What :func:`run_sweep` did: the case directory of every case (in sweep order), which
    were computed and which skipped as finished, the executor used ("serial", "local cluster,
    N workers" or "scheduler ADDRESS"), the task outcomes, the files written and the wall time (s)."""

    sweep: Sweep
    out: Path
    directories: list[Path]
    computed: list[str]
    skipped: list[str]
    executor: str
    outcomes: list[CaseOutcome] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    on_case: Callable[[CaseOutcome, int, int], None] | None = None,
    on_start: Callable[[int, int, str], None] | None = None,
    figures: bool = True,
) -> SweepRun:
    """Run every unfinished case of ``sweep`` into ``OUT/cases`` and write ``OUT/sweep.nc`` and
    the figures.

    ``scheduler``: address of a running Dask scheduler (else a LocalCluster of ``workers``
    single-threaded processes, default one per CPU, at most one per pending case).
    ``serial``: run in-process without Dask (also the fallback when Dask is not installed).
    ``on_start(n_pending, n_total, executor)`` is called once before the first task,
    ``on_case(outcome, n_done, n_total)`` after every case (skipped cases count as done).
    Raises InputError for a bad ``scheduler``/``workers`` or an ``OUT`` in use, and
    :class:`SweepFailed` (after every case has had its chance) if any case failed.
    """
    start = clock.perf_counter()
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InputError(f"--workers = {workers!r}: expected an integer >= 1")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory; expected the sweep's output directory")
    cases_dir = out / CASES_SUBDIR
    created = not out.exists()
    try:
        cases_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"{out}: cannot create the output directory ({error.strerror or error})") from None

    with _exclusive(out):
        _remove_partial_writes(cases_dir)
        directories: list[Path] = []
        tasks: list[CaseTask] = []
        merges: list[tuple[CaseTask, tuple[str, ...]]] = []
        skipped: list[str] = []
        for case in sweep.cases:
            done = finished_directory(cases_dir, case)
            if done is not None:
                directories.append(done)
                skipped.append(case.name)
                continue
            directory = cases_dir / case.name
            directories.append(directory)
            task = CaseTask(case.name, case.label, case.digest, case.data, case.text, str(directory.resolve()))
            if case.parts:
                merges.append((task, case.parts))
            else:
                tasks.append(task)

        total = len(sweep.cases)
        executor = "nothing to compute"
        outcomes: list[CaseOutcome] = []
        done_count = len(skipped)

        def report(outcome: CaseOutcome) -> None:
            nonlocal done_count
            done_count += 1
            outcomes.append(outcome)
            if on_case is not None:
                on_case(outcome, done_count, total)

        if tasks:
            try:
                run_tasks, executor = choose_executor(scheduler, workers, serial, len(tasks))
            except InputError:
                if created:  # leave no empty OUT behind a scheduler that cannot be reached
                    _remove_empty_output(out)
                raise
            if on_start is not None:
                on_start(len(tasks) + len(merges), total, executor)
            run_tasks(tasks, report)
        elif on_start is not None:
            on_start(len(merges), total, executor)
        by_name = {case.name: case for case in sweep.cases}
        for task, parts in merges:  # after their parts: reading and adding, in-process
            report(merge_case_task(task, [finished_directory(cases_dir, by_name[part]) for part in parts]))

        failures = [outcome for outcome in outcomes if outcome.error is not None]
        for outcome in outcomes:
            if outcome.error is None and not finished(cases_dir / outcome.name, _digest_of(sweep, outcome.name)):
                failures.append(CaseOutcome(
                    outcome.name, outcome.label, outcome.wall_time_s, outcome.warnings,
                    error=f"the worker on {outcome.host} finished, but {cases_dir / outcome.name} holds no result "
                          "here: OUT must be on a file system the workers share",
                ))
        if failures:
            raise SweepFailed(failures, out)

        dataset = combine(sweep, directories)
        files = [write_sweep_dataset(dataset, out / SWEEP_FILE)]
        if figures:
            files += plot_sweep(dataset, out / FIGURES_SUBDIR)
    return SweepRun(
        sweep=sweep, out=out, directories=directories,
        computed=[outcome.name for outcome in outcomes], skipped=skipped, executor=executor,
        outcomes=outcomes, files=files, wall_time_s=clock.perf_counter() - start,
    )


def _digest_of(sweep: Sweep, name: str) -> str:
    return next(case.digest for case in sweep.cases if case.name == name)


@contextlib.contextmanager
def _exclusive(out: Path):
    """Hold an advisory lock on ``OUT`` (released when the process ends, however it ends)."""
    import fcntl

    handle = open(out / LOCK_FILE, "a+")
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError(f"{out}: another sweep is writing into this directory; wait for it or use "
                             "another --out") from None
        yield
    finally:
        handle.close()


def _remove_empty_output(out: Path) -> None:
    """Remove ``OUT`` if it holds nothing but the lock and an empty ``cases``."""
    cases_dir = out / CASES_SUBDIR
    if cases_dir.is_dir() and not any(cases_dir.iterdir()) and {p.name for p in out.iterdir()} <= {
            CASES_SUBDIR, LOCK_FILE}:
        cases_dir.rmdir()
        (out / LOCK_FILE).unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            out.rmdir()


def _remove_partial_writes(cases_dir: Path) -> None:
    """Staging directories of writes a killed sweep left behind (nobody else writes here: the
    lock is ours)."""
    for stale in itertools.chain(cases_dir.glob(".*.tbsym-partial-*"), cases_dir.glob("*/.tbsym-partial-*")):
        shutil.rmtree(stale, ignore_errors=True)
    for stale in cases_dir.glob(f"*/.{CASE_FILE}.*"):
        with contextlib.suppress(OSError):
            stale.unlink()

