"""Executing a sweep's case tasks on the shared executor (:mod:`tbsym.solve.methods.task_execution`).

Each pending case is one task (:func:`~tbsym.solve.study.sweep_tasks.run_case_task`): serially
in-process (``--serial``, or without Dask: pip install -e '.[distributed]'), on a LocalCluster of
single-threaded worker processes, or on a running scheduler. The numbers agree to rounding, not
bit for bit: a worker's BLAS runs single-threaded and may sum in another order (relative
differences of order 1e-7 of an SD in single precision, 1e-13 in double; the tests compare serial
and Dask sweeps to 1e-9 in double). A case whose worker died comes back as a failed outcome; the
other cases go on. Ctrl-C: as the executor's (pending tasks cancelled, a LocalCluster shut down).
"""

from __future__ import annotations

import math
from typing import Callable

from tbsym.solve.methods import task_execution
from tbsym.solve.study.sweep_tasks import CaseOutcome, CaseTask, run_case_task


def choose_executor(scheduler: str | None, workers: int | None, serial: bool, n_tasks: int):
    """``(run(tasks, report), description)``: Dask when available and not ``serial``
    (:func:`tbsym.solve.methods.task_execution.choose_executor`); ``report(outcome)`` per case."""
    executor = task_execution.choose_executor(scheduler, workers, serial, n_tasks)

    def run(tasks: list[CaseTask], report: Callable[[CaseOutcome], None]) -> None:
        def failed(task: CaseTask, error: Exception) -> None:
            report(CaseOutcome(task.name, task.label, math.nan,
                               error=f"{type(error).__name__}: {str(error).splitlines()[0][:200] if str(error) else ''}"))

        # run_case_task looked up now, not at import: a test may count the cases it runs
        executor.run(run_case_task, tasks, lambda task, outcome: report(outcome),
                     keys=[f"tbsym-case-{task.name}" for task in tasks], on_error=failed)

    run.executor = executor
    return run, executor.description
