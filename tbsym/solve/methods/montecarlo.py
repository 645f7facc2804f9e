"""Monte Carlo simulation of a case: seeded sample excitations as real columns of the batched engine.

The check of the pseudo-excitation method that the paper makes in Sect. 6.1 (Figs. 5–6): N sample
excitations drawn from the same processes PEM describes, each integrated by the same Newmark engine
on the same model, time axis (the Δt of the case's PEM run), Newmark parameters and precision, and
outputs, and the ensemble SD of every output set against PEM's. The gravity mean rides along as
one more column, as in PEM (:class:`~tbsym.solve.methods.problem.TrainBridgeProblem`).

The run (:func:`run_mc_case`, :func:`run_mc_checkpoints`): N seeded samples of each source, cut
into chunks integrated one at a time (:mod:`tbsym.solve.methods.montecarlo_chunks`: the plan, chunk size
and run width, and "Reproducibility and memory": the same seed gives the same numbers bit for bit
whatever the chunk size), their inputs the samples of :mod:`tbsym.solve.excitation.samples`,
accumulated sample by sample in sample order into the ensemble statistics of
:mod:`tbsym.solve.methods.montecarlo_statistics` (SD about the known zero mean, chi-square bands, every
sample's extremes), and returned as a :class:`~tbsym.solve.io.results.RandomResponse`.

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
from tbsym.solve.methods.montecarlo_chunks import (
    MEMORY_BUDGET_BYTES,
    McPlan,
    chunk_inputs,
    chunk_plan,
    chunk_ranges,
    plan_case,
    run_chunk,
)
from tbsym.solve.methods.montecarlo_statistics import (
    CONFIDENCE_DETAIL,
    CONFIDENCE_LEVEL,
    CONFIDENCE_METHOD,
    ESTIMATOR,
    EnsembleSums,
    chi_square_band,
)
from tbsym.solve.io.results import RandomResponse
from tbsym.solve.methods.runner import integration_guard


def run_mc_case(case: Case, n_samples: int, seed: int, chunk_size: int | None = None, progress=None, *,
                memory_budget: int = MEMORY_BUDGET_BYTES, plan: McPlan | None = None,
                sources: list | None = None) -> RandomResponse:
    """Monte Carlo analysis of ``case`` with ``n_samples`` seeded samples of each source.

    ``seed`` (integer ≥ 0) fixes the samples: sample i depends on (seed, i) only, and the numbers
    do not depend on ``chunk_size`` (samples integrated together; default the largest that fits
    ``memory_budget``, bytes). ``progress(step, n_steps)`` is called every engine step over all
    chunks. ``plan``: a :func:`plan_case` of the same case to reuse; ``sources``: the random
    sources (:class:`~tbsym.solve.excitation.sources.RandomSource`, default those the case
    names). Returns a
    :class:`RandomResponse` (method "monte_carlo"): variances per source and combined (unit²), the
    gravity mean (unit), 95 % chi-square bands of the SDs, and every sample's maximum and minimum
    over time of mean + response per source and combined (unit; ``sample_max``/``sample_min``).
    InputError for N < 2, a negative seed, a chunk size < 1 or too large for the free memory.
    """
    plan = plan_case(case, sources) if plan is None else plan  # refuses a step Newmark cannot integrate
    with integration_guard(plan.model, float(plan.time[1] - plan.time[0])):  # a blow-up: one line
        return run_mc_checkpoints(case, [n_samples], seed, chunk_size, progress, memory_budget=memory_budget,
                                  plan=plan)[n_samples]


def run_mc_checkpoints(case: Case, counts, seed: int, chunk_size: int | None = None, progress=None, *,
                       memory_budget: int = MEMORY_BUDGET_BYTES, plan: McPlan | None = None,
                       on_checkpoint=None) -> dict[int, RandomResponse]:
    """One run of max(counts) samples, with the ensemble statistics of its first n samples for every
    n in ``counts`` (e.g. 50, 500, 5000 for a convergence table): {n: RandomResponse}. The first n
    samples of a larger run are the samples of an n-sample run; their numbers agree to rounding
    (the engine width follows the largest count). ``on_checkpoint(n, response)`` is called as soon
    as the first n samples are done (to save partial results of a long run). Other arguments as
    :func:`run_mc_case`."""
    start = clock.perf_counter()
    counts = sorted({check_integer("n_samples", n, 2) for n in counts})
    if not counts:
        raise InputError("n_samples: expected at least one sample count")
    seed = check_integer("seed", seed, 0)
    if chunk_size is not None:
        chunk_size = check_integer("chunk_size", chunk_size, 1)
    plan = plan_case(case) if plan is None else plan
    n_total = counts[-1]
    chunk, width = chunk_plan(plan, n_total, chunk_size, memory_budget)
    t, outputs = plan.time, plan.model.outputs
    sums = EnsembleSums(plan.sources, len(outputs), t.size, capacity=n_total)
    ranges = chunk_ranges(n_total, chunk, width)
    n_chunks = len(ranges)
    responses = {}
    pending = list(counts)
    mean = None  # the gravity column's response: the same in every chunk
    for index, (first, count) in enumerate(ranges):
        inputs = chunk_inputs(plan, seed, first, count, width)
        histories, chunk_mean = run_chunk(plan, inputs, progress, index * t.size, n_chunks * t.size)
        mean = chunk_mean if mean is None else mean
        del inputs
        for j in range(count):
            sums.add_sample([histories[source][j] for source in plan.sources], mean)
            if sums.count == pending[0]:
                n = pending.pop(0)
                responses[n] = _response(plan, sums, mean, seed, chunk, width, n_chunks,
                                         clock.perf_counter() - start)
                if on_checkpoint is not None:
                    on_checkpoint(n, responses[n])
        del histories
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
