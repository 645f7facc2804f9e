"""The cost account of the default analysis (Sect. 6.1), against this machine's own GEMM rate.

T_g is the time this machine takes for 3613 single-precision GEMMs of (258 × 600) by (600 × 3410):
the per-step product of the engine on the default case as it stood when the account was first
made (issue 14: 1705 complex pseudo-excitation columns, 3613 steps, 225 DOF). It is measured in
the same run, from a sample of products scaled to 3613, before and after every timed part (a
virtual machine's rate drifts within minutes); each part's ratio is against the mean of the two
T_g around it.

Prints, each as seconds and as a multiple of T_g:

* ``tbsym run -o DIR`` on the default case, the whole command (model, PEM, assessment, results,
  figures), in a child process;
* ``tbsym mc --samples 500 --seed 1 -o DIR``, the whole command, in a child process;
* the per-phase account of the PEM analysis itself (cProfile of ``run_pem_case`` in this
  process, its steps prepared in line: the profiler sees one thread; it adds a few per cent): the
  engine's product over the columns, the blocks formed when the matrices change, the contact and
  coupled matrices, the pseudo loads, the outputs' input terms, the outputs and their reduction to
  PSDs and variances, the predictors, the engine's remaining Python, and the set-up (model,
  grids, steady start); the phases marked "ahead" are those a run prepares one step ahead in a
  second thread (``tbsym.solve.engine.prefetch``);
* on two or more cores, the unprofiled PEM in this process with its steps prepared in line and
  one step ahead, and the ratio of the two.

    python bench/bench_pem.py [--skip-mc] [--skip-commands] [--samples 500] [--gemm-sample 200]
                              [--against CHECKOUT [--rounds 3]]
                              [--convergence] [--step-convergence] [--paper-subset 3]

``--against CHECKOUT`` also runs the commands alternately with those of another source tree
(``git worktree add /tmp/before REV``), each between two T_g, for ``--rounds`` rounds, and prints
the median ratio of each: the before/after comparison on a machine whose rate drifts. (A
command runs in its fresh output folder, so that a checkout's own ``tbsym`` in the working
directory cannot shadow the one PYTHONPATH names.)

``--convergence`` also runs the case on a grid twice as dense and prints the change of every
output's max SD (the grid-convergence check of the full case). ``--step-convergence`` also runs
it at half the default step, and with the plain (not prewarped) scheme at half the plain
default (0.25/ω_max, 7225 steps: minutes), and prints the largest change of any output's max SD and of its SD history where
the SD exceeds half its peak (the step check of docs/model.md §11). ``--paper-subset K`` also times
the paper's way, one Newmark run per frequency and pseudo excitation, on K frequencies per source,
extrapolated to all of them.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import platform
import pstats
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager

import numpy as np

from tbsym.solve.config.case import case_from_dict, load_case
from tbsym.solve.engine.frequency import FrequencyGrid
from tbsym.solve.engine.prefetch import prefetch_pays
from tbsym.solve.methods import analysis
from tbsym.solve.methods.analysis import pem
from tbsym.solve.methods.runner import build_model, frequency_grids, psd_times, run_pem_case, time_axis

T_G_SHAPE = (258, 600, 3410)  # rows × inner × columns of the reference product
T_G_STEPS = 3613


def machine() -> str:
    """The CPU, its core count and the BLAS threads, as one line."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as info:
            names = [line.split(":", 1)[1].strip() for line in info if line.startswith("model name")]
            flags = next((line for line in open("/proc/cpuinfo") if line.startswith("flags")), "")
        model = names[0] if names else model
        model += ", AVX-512" if "avx512f" in flags else ", no AVX-512"
    except OSError:
        pass
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{model}, {os.cpu_count()} cores, OPENBLAS_NUM_THREADS={threads}, load {load:.2f}"


def gemm_time(sample: int) -> float:
    """T_g (s): ``sample`` products of the reference shape, timed and scaled to 3613."""
    m, k, n = T_G_SHAPE
    rng = np.random.default_rng(0)
    a = rng.standard_normal((m, k)).astype(np.float32)
    b = rng.standard_normal((k, n)).astype(np.float32)
    out = np.empty((m, n), dtype=np.float32)
    for _ in range(10):  # warm the caches and the thread pool
        np.matmul(a, b, out=out)
    start = time.perf_counter()
    for _ in range(sample):
        np.matmul(a, b, out=out)
    return (time.perf_counter() - start) / sample * T_G_STEPS


def command_time(arguments: list[str], checkout: str | None = None) -> float:
    """Wall time (s) of ``tbsym ARGUMENTS -o DIR -q`` in a child process, DIR a fresh folder;
    with ``checkout``, the tbsym of that source tree (a worktree of another commit)."""
    env = dict(os.environ)
    if checkout is not None:
        env["PYTHONPATH"] = os.path.abspath(checkout)
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        # run in the fresh folder: ``-m`` puts the working directory first on sys.path, where a
        # checkout's own tbsym would shadow the one PYTHONPATH names (a before/after comparison)
        subprocess.run([sys.executable, "-m", "tbsym", *arguments, "-o", os.path.join(folder, "out"), "-q"],
                       check=True, cwd=folder, env=env, stdout=subprocess.DEVNULL)
        return time.perf_counter() - start


# (phase, [(module file suffix, function name)]): cumulative times summed (the contact, made inside
# the loads, is taken out of them in account()). The phases marked "ahead" are those
# a run prepares one step ahead in its second thread (tbsym.solve.engine.prefetch).
PHASES = [
    ("engine product over the columns", [("engine/decoupled_step.py", "product"),
                                         ("engine/newmark_kernels.py", "gemm")]),
    ("blocks at each change of the matrices (inverses, G, output rows) [ahead]",
     [("engine/decoupled_step.py", "form"), ("engine/projected_blocks.py", "form")]),
    ("contact and coupled matrices (deck projections) [ahead]", [("methods/problem.py", "at")]),
    ("pseudo loads [ahead]", [("methods/problem.py", "loads")]),
    ("outputs' input terms [ahead]", [("methods/analysis.py", "terms")]),
    ("outputs, PSDs and variances", [("methods/analysis.py", "observe")]),
    ("predictors", [("engine/newmark_kernels.py", "advance_predictors"),  # the dense engine's kernel
                    ("engine/newmark_kernels.py", "advance_held_predictors")]),  # the decoupled step's
]
BLOCKS, AT, LOADS = (PHASES[i][0] for i in (1, 2, 3))


def cumulative(stats: pstats.Stats, entries) -> float:
    total = 0.0
    for (filename, _, name), (_, _, _, ct, _) in stats.stats.items():
        if any(filename.endswith(suffix) and name == function for suffix, function in entries):
            total += ct
    return total


@contextmanager
def steps_prepared_ahead(ahead: bool):
    """PEM runs of this process with their steps prepared ahead in a second thread, or in line
    (the profiler sees one thread only: the account is made in line)."""
    saved = analysis.prefetch_pays
    analysis.prefetch_pays = lambda: ahead
    try:
        yield
    finally:
        analysis.prefetch_pays = saved


def account(case) -> tuple[list[tuple[str, float]], float, object]:
    """The per-phase seconds of a profiled PEM run of ``case`` with its steps prepared in line,
    its profiled wall time and result."""
    profile = cProfile.Profile()
    start = time.perf_counter()
    with steps_prepared_ahead(False):
        profile.enable()
        response = run_pem_case(case)
        profile.disable()
    wall = time.perf_counter() - start
    stats = pstats.Stats(profile)
    seconds = {name: cumulative(stats, entries) for name, entries in PHASES}
    if seconds[BLOCKS] == 0.0:  # the dense engine: its inverses (its G products are in its gemm)
        seconds[BLOCKS] = cumulative(stats, [("engine/newmark_kernels.py", "explicit_inverse")])
    # the StepState of a step is made inside its loads
    seconds[LOADS] = max(seconds[LOADS] - seconds[AT], 0.0)
    engine = cumulative(stats, [("engine/engine.py", "newmark")])
    inside = sum(seconds.values())
    rows = list(seconds.items())
    rows.append(("engine, the rest (Python, checks) [partly ahead]", max(engine - inside, 0.0)))
    rows.append(("set-up (model, grids, steady start)", max(wall - engine, 0.0)))
    return rows, wall, response


def pem_wall(case, ahead: bool) -> float:
    """Wall time (s) of an unprofiled ``run_pem_case`` in this process, steps prepared ahead or in line."""
    with steps_prepared_ahead(ahead):
        start = time.perf_counter()
        run_pem_case(case)
        return time.perf_counter() - start


def paper_way(case, n_subset: int) -> tuple[float, int]:
    """Seconds for all columns of the case run one frequency at a time, extrapolated from
    ``n_subset`` frequencies of each source; and the number of runs that would take."""
    model = build_model(case)
    grids = frequency_grids(model)
    t = time_axis(model, max(g.omega[-1] for g in grids.values()))
    total_runs, seconds = 0, 0.0
    for source, grid in zip(model.sources, grids.values()):
        pick = np.linspace(0, grid.size - 1, n_subset).astype(int)
        elapsed = 0.0
        for k in pick:
            single = FrequencyGrid(grid.omega[k : k + 1], grid.weights[k : k + 1])
            start = time.perf_counter()
            pem(model.system, [source], [single], model.outputs, t, psd_times(case, t)[:1])
            elapsed += time.perf_counter() - start
        seconds += elapsed / n_subset * grid.size
        total_runs += grid.size
    return seconds, total_runs


def step_convergence(case, response) -> None:
    """The default run's max SDs and SD histories against a run at half its step and against the
    plain scheme at 0.25/ω_max (half the plain default), the largest change of each."""
    import dataclasses

    from tbsym.solve.config.case import STEP_PER_RADIAN
    from tbsym.solve.methods.runner import default_step

    dt = float(response.attrs["dt_s"])
    plain_dt = default_step(dataclasses.replace(case, prewarp=False)) / 2
    print(f"step convergence (default Δt = {dt * 1e3:.3g} ms; plain reference at {STEP_PER_RADIAN / 2:g}/ω_max "
          f"= {plain_dt * 1e3:.3g} ms):")
    default_sd = np.sqrt(response.total_variance())
    for label, other in (("half the default step", dataclasses.replace(case, dt=dt / 2)),
                         ("plain Newmark at half its default step", dataclasses.replace(case, dt=plain_dt, prewarp=False))):
        finer = run_pem_case(other)
        finer_sd = np.sqrt(finer.total_variance())
        on_default = np.array([np.interp(response.time, finer.time, row) for row in finer_sd])
        peak = on_default.max(axis=1)
        max_change = np.abs(default_sd.max(axis=1) / np.sqrt(finer.total_variance().max(axis=1)) - 1)
        large = on_default > 0.5 * peak[:, None]
        history = np.where(large, np.abs(default_sd / np.where(large, on_default, 1.0) - 1), 0.0).max(axis=1)
        worst, worst_history = int(np.argmax(max_change)), int(np.argmax(history))
        print(f"  against {label} ({finer.attrs['n_steps']} steps): max SD {max_change[worst]:.3%} "
              f"({response.outputs[worst]}), SD history {history[worst_history]:.2%} ({response.outputs[worst_history]})")


def against(checkout: str, rounds: int, commands, sample: int) -> None:
    """This tree's commands and ``checkout``'s, alternated for ``rounds`` rounds, each between two
    T_g: the before/after comparison of one session (the machine's drift falls on both alike)."""
    print(f"this tree against {checkout}, {rounds} rounds, alternated:")
    ratios = {}
    t_g = gemm_time(sample)
    for _ in range(rounds):
        for name, arguments in commands:
            for label, tree in (("this tree", None), (checkout, checkout)):
                seconds = command_time(arguments, tree)
                after = gemm_time(sample)
                ratios.setdefault((name, label), []).append((seconds, seconds / (0.5 * (t_g + after))))
                t_g = after
    for (name, label), values in ratios.items():
        walls = ", ".join(f"{seconds:.1f} s = {ratio:.3f}" for seconds, ratio in values)
        print(f"  {name}, {label}: median {np.median([r for _, r in values]):.3f} T_g ({walls})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-mc", action="store_true", help="leave out tbsym mc")
    parser.add_argument("--skip-commands", action="store_true", help="the per-phase account only")
    parser.add_argument("--samples", type=int, default=500, help="Monte Carlo samples (default 500)")
    parser.add_argument("--gemm-sample", type=int, default=200, help="products timed for T_g")
    parser.add_argument("--convergence", action="store_true", help="also run a grid twice as dense")
    parser.add_argument("--step-convergence", action="store_true",
                        help="also run half the default step, and the plain scheme at half its step")
    parser.add_argument("--paper-subset", type=int, default=0, metavar="K",
                        help="also time the paper's one-run-per-frequency way on K frequencies per source")
    parser.add_argument("--against", metavar="CHECKOUT",
                        help="also alternate the commands with those of another source tree (a worktree)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of --against (default 3)")
    args = parser.parse_args()

    print(f"machine: {machine()}")
    rate = lambda seconds: f"{2 * np.prod(T_G_SHAPE) * T_G_STEPS / seconds / 1e9:.0f} GFLOP/s"
    t_g = [gemm_time(args.gemm_sample)]  # before and after every timed part: the rate drifts
    print(f"T_g (3613 × sgemm {T_G_SHAPE[0]}×{T_G_SHAPE[1]} by {T_G_SHAPE[1]}×{T_G_SHAPE[2]}): {t_g[0]:.1f} s "
          f"({rate(t_g[0])})")

    walls = {}  # name -> (seconds, T_g around it)
    commands = [] if args.skip_commands else [("tbsym run", ["run"])]
    if commands and not args.skip_mc:
        commands.append((f"tbsym mc --samples {args.samples}", ["mc", "--samples", str(args.samples), "--seed", "1"]))
    for name, arguments in commands:
        seconds = command_time(arguments)
        t_g.append(gemm_time(args.gemm_sample))
        walls[name] = (seconds, 0.5 * (t_g[-2] + t_g[-1]))
        print(f"{name} (whole command): {seconds:.1f} s; T_g after it {t_g[-1]:.1f} s ({rate(t_g[-1])})")

    if args.against:
        against(args.against, args.rounds, commands, args.gemm_sample)

    case = load_case()
    rows, wall, response = account(case)
    t_g.append(gemm_time(args.gemm_sample))
    t_g_account = 0.5 * (t_g[-2] + t_g[-1])
    print(f"T_g after the account: {t_g[-1]:.1f} s. Each ratio below is against the mean T_g just before "
          "and just after the part it times:")
    for name, (seconds, around) in walls.items():
        print(f"  {name}: {seconds:.1f} s = {seconds / around:.2f} T_g (T_g {around:.1f} s)")
    t_g = t_g_account

    attrs = response.attrs
    print(f"\nPEM account (cProfile, {attrs['n_columns']} columns, {attrs['n_steps']} steps of {attrs['dt_s'] * 1e3:.3g} ms; "
          f"profiled wall {wall:.1f} s = {wall / t_g:.2f} T_g)")
    print(f"  {'phase (steps prepared in line)':<72} {'s':>7} {'share':>6}")
    for name, seconds in rows:
        print(f"  {name:<72} {seconds:7.1f} {seconds / wall:6.1%}")
    if prefetch_pays():
        in_line, ahead = pem_wall(case, False), pem_wall(case, True)
        t_g_pem = gemm_time(args.gemm_sample)
        print(f"PEM in this process, unprofiled: steps prepared in line {in_line:.1f} s, one step ahead in a "
              f"second thread {ahead:.1f} s ({ahead / in_line:.2f} of it; T_g after them {t_g_pem:.1f} s)")

    if args.paper_subset > 0:
        seconds, runs = paper_way(case, args.paper_subset)
        print(f"paper's way (one Newmark run per frequency, {runs} runs, extrapolated from {args.paper_subset} "
              f"per source): {seconds:.0f} s = {seconds / t_g:.1f} T_g; batched PEM {seconds / wall:.0f}x faster")

    if args.step_convergence:
        step_convergence(case, response)

    if args.convergence:
        import tomllib

        data = tomllib.loads(case.text)
        grid = data.get("grid", {})
        data["grid"] = {"n_base": 2 * grid.get("n_base", case.n_base),
                        "points_per_halfwidth": 2 * grid.get("points_per_halfwidth", case.points_per_halfwidth)}
        fine = run_pem_case(case_from_dict(data, "fine grid"))
        print(f"grid convergence (default vs {fine.attrs['n_columns']} columns), max SD per output:")
        for s, source in enumerate(response.sources):
            for o, output in enumerate(response.outputs):
                a = np.sqrt(response.variance[s, o]).max()
                b = np.sqrt(fine.variance[s, o]).max()
                print(f"  {source:>12} {output:<40} {a:.5g} vs {b:.5g}: {abs(a / b - 1):.2%}")


if __name__ == "__main__":
    main()
