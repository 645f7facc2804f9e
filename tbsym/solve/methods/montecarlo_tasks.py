"""Monte Carlo chunks as tasks: one chunk integrated and reduced to its ensemble sums, in-process or on a worker.

A task (:class:`ChunkTask`) integrates samples ``first … first + count − 1`` as one engine run
reduced as it marches (:func:`~tbsym.solve.methods.montecarlo_chunks.run_chunk_sums`) and returns,
instead of the samples' histories (count × n_out × nt numbers, never held), the ensemble sums of
:class:`~tbsym.solve.methods.montecarlo_statistics.EnsembleSums` of each of its *segments*: the
chunk cut at the sample counts a run reports (``run_mc_checkpoints([50, 500, 5000])``), so that
the statistics of the first n samples are sums of whole segments without an engine run being
cut there. Each segment's sums start from zero; the run adds them in sample order.

On a worker (:func:`run_chunk_task`) the plan is rebuilt from the case (a plan holds solver
factorisations that do not pickle) once per worker thread and kept for the run's next chunks
(:data:`_WORKER_PLANS`, keyed by the run's plan token); its warnings were shown by the client.

Units: SI; times in s, outputs in their own unit (m, m/s², rad, …), sums of squares in unit².
"""

from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.config.case import Case
from tbsym.solve.engine.newmark_stability import NonFiniteStateError
from tbsym.solve.methods.montecarlo_chunks import McPlan, chunk_inputs, plan_case, run_chunk_sums
from tbsym.solve.methods.montecarlo_statistics import EnsembleSums
from tbsym.solve.methods.runner import integration_guard

# The plans a worker built, by plan token, the last run's only: one per thread, since a worker
# process may run tasks in several threads at once and a plan's system (its coupled-matrix
# buffers, its caches) serves one engine run at a time.
_WORKER_PLANS = threading.local()


@dataclass(frozen=True)
class ChunkTask:
    """Chunk ``index`` of a run: samples ``first … first + count − 1`` of ``seed`` in engine runs
    ``width`` samples wide, its segments cut before the samples in ``cuts`` (absolute sample
    indices inside the chunk); ``case`` and ``sources`` (None: the case's) rebuild the plan on a
    worker, ``token`` names it."""

    index: int
    first: int
    count: int
    width: int
    seed: int
    cuts: tuple[int, ...]
    case: Case
    sources: list | None
    token: str


@dataclass
class ChunkResult:
    """What a chunk returns: the sums of each of its segments, in sample order, and the gravity
    mean (n_out, nt; the outputs' units)."""

    index: int
    segments: list[EnsembleSums]
    mean: np.ndarray


def segment_cuts(first: int, count: int, counts) -> tuple[int, ...]:
    """The sample counts strictly inside chunk ``first … first + count − 1``: where its segments end."""
    return tuple(n for n in sorted(counts) if first < n < first + count)


def chunk_sums(plan: McPlan, task: ChunkTask, progress=None, step_offset: int = 0,
               total_steps: int | None = None) -> ChunkResult:
    """Integrate chunk ``task`` on ``plan`` and reduce it to its segments' ensemble sums (each
    sample's extremes included; ``mean + y`` with the chunk's own gravity mean). ``progress`` as
    for :func:`run_chunk`. A blow-up is an InputError of one line naming the time and DOF."""
    inputs = chunk_inputs(plan, task.seed, task.first, task.count, task.width)
    ends = [cut - task.first for cut in task.cuts] + [task.count]
    ranges = list(zip([0] + ends[:-1], ends))
    with integration_guard(plan.model, float(plan.time[1] - plan.time[0])):
        segments, mean = run_chunk_sums(plan, inputs, ranges, progress, step_offset, total_steps)
    return ChunkResult(task.index, segments, mean)


def run_chunk_task(task: ChunkTask) -> ChunkResult:
    """:func:`chunk_sums` on a worker: the plan of ``task.token`` built here once
    (:func:`worker_plan`). A blow-up comes back as a plain InputError (its message kept), which
    pickles."""
    try:
        return chunk_sums(worker_plan(task), task)
    except NonFiniteStateError as error:
        raise InputError(str(error)) from None


def worker_plan(task: ChunkTask) -> McPlan:
    """This thread's plan of ``task.token``, built at its first task (:data:`_WORKER_PLANS`)."""
    plans = getattr(_WORKER_PLANS, "by_token", None)
    if plans is None:
        plans = _WORKER_PLANS.by_token = {}
    plan = plans.get(task.token)
    if plan is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the client showed them when it planned the run
            plan = plan_case(task.case, task.sources)
        plans.clear()
        plans[task.token] = plan
    return plan
