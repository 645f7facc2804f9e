"""Monte Carlo simulation of a case: seeded sample excitations as real columns of the batched engine.

The check of the pseudo-excitation method that the paper makes in Sect. 6.1 (Figs. 5–6): N sample
excitations drawn from the same processes PEM describes, each integrated by the same Newmark engine
on the same model, time axis (the Δt of the case's PEM run), Newmark parameters and precision, and
outputs, and the ensemble SD of every output set against PEM's. The gravity mean rides along as
one more column, as in PEM (:class:`~tbsym.solve.methods.problem.TrainBridgeProblem`).

The run (:func:`run_mc_case`, :func:`run_mc_checkpoints`): N seeded samples of each source, cut
into chunks (:mod:`tbsym.solve.methods.montecarlo_chunks`: the plan, chunk size and run width, and
"Reproducibility and memory"), their inputs the samples of :mod:`tbsym.solve.excitation.samples`.
Each chunk is a task (:mod:`tbsym.solve.methods.montecarlo_tasks`) of the executor the sweeps use
(:mod:`tbsym.solve.methods.task_execution`: in-process, or on Dask workers) that returns the
ensemble sums of its samples (:mod:`tbsym.solve.methods.montecarlo_statistics`: SD about the known
zero mean, chi-square bands, every sample's extremes), not their histories; the sums are added in
chunk order, whatever order the chunks finish in, and returned as a
:class:`~tbsym.solve.io.results.RandomResponse`. With a checkpoint folder
(:mod:`tbsym.solve.methods.montecarlo_checkpoints`) every finished chunk's sums are kept on disk
and a killed run resumes from them.

Units: SI; times in s, outputs in their own unit (m, m/s², rad, …), variances in unit².
"""

from __future__ import annotations

import math
import time as clock

import numpy as np

from tbsym import __version__
from tbsym.errors import InputError
from tbsym.validation import check_integer
from tbsym.solve.config.case import Case
from tbsym.solve.methods.montecarlo_checkpoints import Checkpoints, digest, run_identity
from tbsym.solve.methods.montecarlo_chunks import MEMORY_BUDGET_BYTES, McPlan, chunk_plan, chunk_ranges, plan_case
from tbsym.solve.methods.montecarlo_tasks import ChunkResult, ChunkTask, chunk_sums, run_chunk_task, segment_cuts
from tbsym.solve.methods.montecarlo_statistics import (
    CONFIDENCE_DETAIL,
    CONFIDENCE_LEVEL,
    CONFIDENCE_METHOD,
    ESTIMATOR,
    EnsembleSums,
    chi_square_band,
)
from tbsym.solve.io.results import RandomResponse
from tbsym.solve.methods.task_execution import Executor


def run_mc_case(case: Case, n_samples: int, seed: int, chunk_size: int | None = None, progress=None, *,
                memory_budget: int = MEMORY_BUDGET_BYTES, plan: McPlan | None = None,
                sources: list | None = None, executor: Executor | None = None,
                checkpoints: Checkpoints | None = None, notify=None) -> RandomResponse:
    """Monte Carlo analysis of ``case`` with ``n_samples`` seeded samples of each source.

    ``seed`` (integer ≥ 0) fixes the samples: sample i depends on (seed, i) only; ``chunk_size``
    (samples integrated together; default the largest that fits ``memory_budget``, bytes)
    changes the numbers by rounding only (module notes). ``progress(step, n_steps)`` is called
    every engine step over all chunks (on Dask: once per finished chunk). ``plan``: a
    :func:`plan_case` of the same case to reuse; ``sources``: the random sources
    (:class:`~tbsym.solve.excitation.sources.RandomSource`, default those the case names);
    ``executor``, ``checkpoints``, ``notify``: as for :func:`run_mc_checkpoints`. Returns a
    :class:`RandomResponse` (method "monte_carlo"): variances per source and combined (unit²), the
    gravity mean (unit), 95 % chi-square bands of the SDs, and every sample's maximum and minimum
    over time of mean + response per source and combined (unit; ``sample_max``/``sample_min``).
    InputError for N < 2, a negative seed, a chunk size < 1 or too large for the free memory.
    """
    plan = plan_case(case, sources) if plan is None else plan  # refuses a step Newmark cannot integrate
    return run_mc_checkpoints(case, [n_samples], seed, chunk_size, progress, memory_budget=memory_budget,
                              plan=plan, sources=sources, executor=executor, checkpoints=checkpoints,
                              notify=notify)[n_samples]


def run_mc_checkpoints(case: Case, counts, seed: int, chunk_size: int | None = None, progress=None, *,
                       memory_budget: int = MEMORY_BUDGET_BYTES, plan: McPlan | None = None,
                       on_checkpoint=None, sources: list | None = None, executor: Executor | None = None,
                       checkpoints: Checkpoints | None = None, notify=None, on_chunk=None) -> dict[int, RandomResponse]:
    """One run of max(counts) samples, with the ensemble statistics of its first n samples for every
    n in ``counts`` (e.g. 50, 500, 5000 for a convergence table): {n: RandomResponse}. The first n
    samples of a larger run are the samples of an n-sample run; their numbers agree to rounding
    (the engine width follows the largest count). ``on_checkpoint(n, response)`` is called as soon
    as the first n samples are done (to save partial results of a long run).

    The chunks are tasks of ``executor`` (:mod:`tbsym.solve.methods.task_execution`; default
    serial, in-process), each returning its segments' sums (:mod:`montecarlo_tasks`), added in
    chunk order: the numbers of a Dask run equal a serial run's to rounding (a worker's BLAS sums
    in its own order, and its chunks may be narrower: measured on the small test case, 128
    samples, 2 workers, 1e-15 of an output's peak SD in double precision, 1e-7 in single).
    ``checkpoints`` (:class:`~tbsym.solve.methods.montecarlo_checkpoints.Checkpoints`): every
    finished chunk is saved there and a run of the same fingerprint resumes from them (the caller
    removes the folder once the result is kept). ``notify(line)`` hears of resumed chunks;
    ``on_chunk(index, computed)`` is called for every chunk, computed now (True) or read back.
    ``sources``: the run's sources when ``plan`` is not given (workers rebuild the plan with them).
    Other arguments as :func:`run_mc_case`."""
    start = clock.perf_counter()
    counts = sorted({check_integer("n_samples", n, 2) for n in counts})
    if not counts:
        raise InputError("n_samples: expected at least one sample count")
    seed = check_integer("seed", seed, 0)
    if chunk_size is not None:
        chunk_size = check_integer("chunk_size", chunk_size, 1)
    plan = plan_case(case, sources) if plan is None else plan
    executor = Executor("serial, in-process") if executor is None else executor
    n_total = counts[-1]
    chunk, width = chunk_plan(plan, n_total, chunk_size, memory_budget, executor.slots)
    ranges = chunk_ranges(n_total, chunk, width)
    chunk = max(count for _, count in ranges)
    identity = run_identity(plan, counts, seed)
    finished = {}
    if checkpoints is not None:
        recorded, finished = checkpoints.open(identity, {"ranges": ranges, "width": width, "chunk_size": chunk_size})
        ranges, width = [tuple(r) for r in recorded["ranges"]], int(recorded["width"])
        chunk = max(count for _, count in ranges)
        if notify is not None and finished:
            notify(f"resuming from {checkpoints.shown}: {len(finished)} of {len(ranges)} chunk(s) finished")
        if notify is not None and checkpoints.unreadable:
            notify(f"{checkpoints.shown}: chunk(s) {', '.join(map(str, checkpoints.unreadable))} unreadable, "
                   "integrated again")
    token = digest({**identity, "width": width})
    tasks = [ChunkTask(index, first, count, width, seed, segment_cuts(first, count, counts), plan.case,
                       sources, token)
             for index, (first, count) in enumerate(ranges) if index not in finished]
    total = EnsembleSums(plan.sources, len(plan.model.outputs), plan.time.size, capacity=n_total)
    responses: dict[int, RandomResponse] = {}
    pending_counts = list(counts)
    waiting: dict[int, tuple[list[EnsembleSums], np.ndarray]] = dict(finished)
    state = {"next": 0, "mean": None, "done": 0}
    n_chunks, nt = len(ranges), plan.time.size

    def advance() -> None:  # add the chunks that are next in sample order
        while state["next"] in waiting:
            segments, mean = waiting.pop(state["next"])
            state["mean"] = mean if state["mean"] is None else state["mean"]  # the first chunk's
            for sums in segments:
                total.merge(sums)
                if pending_counts and total.count == pending_counts[0]:
                    n = pending_counts.pop(0)
                    responses[n] = _response(plan, total, state["mean"], seed, chunk, width, n_chunks,
                                             clock.perf_counter() - start)
                    if on_checkpoint is not None:
                        on_checkpoint(n, responses[n])
            state["next"] += 1

    def report(task: ChunkTask, result: ChunkResult) -> None:
        if checkpoints is not None:
            checkpoints.save(task.index, result.segments, result.mean)
        waiting[task.index] = (result.segments, result.mean)
        state["done"] += 1
        if on_chunk is not None:
            on_chunk(task.index, True)
        if progress is not None and not executor.serial:
            progress(state["done"] * nt, len(tasks) * nt)
        advance()

    for index in sorted(finished):
        if on_chunk is not None:
            on_chunk(index, False)
    advance()
    if executor.serial:
        offsets = {task.index: k * nt for k, task in enumerate(tasks)}
        executor.run(lambda task: chunk_sums(plan, task, progress, offsets[task.index], len(tasks) * nt),
                     tasks, report)
    else:
        executor.run(run_chunk_task, tasks, report, keys=[f"tbsym-mc-chunk-{task.index}" for task in tasks])
    if pending_counts:  # cannot happen: every chunk was reported or raised
        raise RuntimeError(f"Monte Carlo run ended with {total.count} of {n_total} samples")
    return responses


def _response(plan: McPlan, sums: EnsembleSums, mean, seed, chunk, width, n_chunks, wall) -> RandomResponse:
    n = sums.count
    variance = {name: square / n for name, square in sums.square.items()}
    combined = variance.get("combined", variance[plan.sources[0]])
    # bands of every source, then of the combined response (one source is its own combination)
    lower, upper = chi_square_band(np.sqrt(np.array([variance[s] for s in plan.sources] + [combined])), n)
    z_max = {}
    for name, linear in sums.linear.items():
        sd = np.sqrt(variance[name])
        shown = sd > 0.0
        z = np.abs(linear[shown] / n) / (sd[shown] / math.sqrt(n))
        z_max[name] = float(z.max()) if z.size else 0.0
    # extremes of every source, then of the combined response (one source is its own combination)
    rows = list(range(len(plan.sources))) + [len(sums.names) - 1]
    sample_max, sample_min = sums.maximum[rows, :, :n], sums.minimum[rows, :, :n]  # copies
    case, model = plan.case, plan.model
    attrs = {
        "tbsym_version_run": __version__,
        "case_name": case.name,
        "n_steps": int(plan.n_steps),
        "dt_s": float(plan.time[1] - plan.time[0]),
        "chunk_size": int(chunk),
        "run_width": int(width),
        "n_chunks": int(n_chunks),
        "n_columns": int(len(plan.sources) * n),
        "estimator": ESTIMATOR,
        "confidence_band": CONFIDENCE_DETAIL,
        "ensemble_mean_max_z": z_max,
        "steady_start": bool(case.steady_start),
        "precision": case.precision,
    }
    for source, sampler in zip(model.sources, plan.samplers):
        attrs.update(source.attrs())
        attrs.update(sampler.attrs())
    return RandomResponse(
        time=plan.time,
        sources=plan.sources,
        outputs=tuple(o.name for o in model.outputs),
        units=tuple(o.unit for o in model.outputs),
        variance=np.array([variance[s] for s in plan.sources]),
        mean=mean,
        method="monte_carlo",
        combined_variance=variance["combined"] if "combined" in variance else None,
        n_samples=n,
        seed=seed,
        sd_lower=lower,
        sd_upper=upper,
        sample_max=sample_max,
        sample_min=sample_min,
        confidence_level=CONFIDENCE_LEVEL,
        confidence_method=CONFIDENCE_METHOD,
        case_text=case.text,
        wall_time_s=wall,
        attrs=attrs,
    )
