"""``tbsym sweep SWEEP -o DIR [--scheduler ADDRESS] [--workers N]``: a parameter study, one
PEM run per case on Dask distributed (serially without Dask), finished cases skipped."""

from contextlib import contextmanager

from tbsym.commands.conventions import add_out, add_quiet

#: The kinds of the assessment's wheel-force outputs (tbsym.solve.model.assessment_spec.CONTACT_KINDS),
#: left out of the printed table (light: this module is imported by `tbsym --help`).
WHEEL_FORCE_KINDS = (".vertical_force", ".lateral_force", ".derailment_margin")

HELP = "run a parameter sweep (a base case along axes of case fields) on Dask; writes DIR/sweep.nc and figures"


def add_arguments(parser) -> None:
    parser.add_argument(
        "sweep", metavar="SWEEP",
        help="sweep TOML file, or a built-in sweep: wave_passage, wave_velocity, train_speed, train_speed_velocity",
    )
    add_out(parser, "output directory: DIR/cases/<case>/ per case, DIR/sweep.nc, DIR/figures/")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="address of a running Dask scheduler (e.g. tcp://host:8786); default: a LocalCluster")
    where.add_argument("--serial", action="store_true", help="run the cases one by one in this process, without Dask")
    parser.add_argument("--workers", type=int, metavar="N", default=None,
                        help="LocalCluster worker processes, one thread each (default: one per CPU)")
    parser.add_argument("--list", action="store_true", help="list the cases and whether they are finished; run nothing")
    add_quiet(parser)


def run(args) -> int:
    import sys

    from tbsym.solve.study.sweep import CASES_SUBDIR, SweepFailed, run_sweep
    from tbsym.solve.study.sweep_spec import load_sweep
    from tbsym.solve.study.sweep_tasks import finished_directory

    sweep = load_sweep(args.sweep)
    if args.workers is not None and args.scheduler is not None:
        from tbsym.errors import InputError

        raise InputError("--workers sets the size of a LocalCluster; with --scheduler the cluster has its own")
    if args.list:
        from pathlib import Path

        cases_dir = Path(args.out) / CASES_SUBDIR
        for case in sweep.cases:
            done = cases_dir.is_dir() and finished_directory(cases_dir, case) is not None
            print(f"{'finished' if done else 'pending ':<8}  {case.name}")
        return 0

    bar = None
    tty = sys.stderr.isatty() and not args.quiet

    def on_start(n_pending: int, n_total: int, executor: str) -> None:
        nonlocal bar
        if not args.quiet:
            print(f"{sweep.name}: {n_total} cases, {n_total - n_pending} finished already, "
                  f"{n_pending} to run ({executor})", file=sys.stderr)
        if tty and n_pending:
            from tqdm import tqdm

            bar = tqdm(total=n_total, initial=n_total - n_pending, desc=sweep.name, unit="case")

    warned = set()

    def on_case(outcome, n_done: int, n_total: int) -> None:
        for message in outcome.warnings:
            if message not in warned:  # once per sweep: every case tends to say the same
                warned.add(message)
                text = f"tbsym sweep: warning: {outcome.label}: {message}"
                bar.write(text, file=sys.stderr) if bar is not None else print(text, file=sys.stderr)
        state = "done" if outcome.error is None else f"FAILED: {outcome.error}"
        if bar is not None:
            bar.update(1)
            if outcome.error is not None:
                bar.write(f"{outcome.label}: {state}", file=sys.stderr)
        elif not args.quiet:
            print(f"[{n_done}/{n_total}] {outcome.label}: {state} ({outcome.wall_time_s:.1f} s)", file=sys.stderr)

    try:
        with figure_warnings_printed("sweep"):
            result = run_sweep(sweep, args.out, scheduler=args.scheduler, workers=args.workers, serial=args.serial,
                               on_case=on_case, on_start=on_start)
    except SweepFailed as failure:
        for outcome in failure.failures:
            print(f"tbsym sweep: {outcome.label}: {outcome.error}", file=sys.stderr)
        print(f"tbsym sweep: error: {failure}", file=sys.stderr)
        return 1
    finally:
        if bar is not None:
            bar.close()

    if not args.quiet:
        _print_table(result)
        print(f"{len(result.computed)} computed, {len(result.skipped)} skipped, {result.wall_time_s:.1f} s",
              file=sys.stderr)
    for path in result.files:
        print(f"wrote {path}")
    return 0


@contextmanager
def figure_warnings_printed(command: str):
    """Print every SweepFigureWarning raised in the block as ``tbsym COMMAND: warning: …`` on
    stderr; other warnings go where they went."""
    import sys
    import warnings

    from tbsym.solve.study.sweep_figures import SweepFigureWarning

    with warnings.catch_warnings():  # restores showwarning and the filters
        warnings.simplefilter("always", SweepFigureWarning)
        shown = warnings.showwarning

        def show(message, category, *rest, **kwargs):
            if issubclass(category, SweepFigureWarning):
                print(f"tbsym {command}: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, *rest, **kwargs)

        warnings.showwarning = show
        yield


def _print_table(result) -> None:
    """Max SD (combined source) of every output, one row per case."""
    from tbsym.solve.study.sweep_dataset import read_sweep, sweep_axes

    dataset = read_sweep(result.out)
    axes = list(sweep_axes(dataset))
    flat = dataset if "case" in dataset.dims else dataset.stack(case=axes).reset_index("case")
    everything = [str(o) for o in dataset["output"].values]
    outputs = [o for o in everything if not o.endswith(WHEEL_FORCE_KINDS)]
    header = axes + [f"{o} ({dataset['unit'].sel(output=o).values})" for o in outputs]
    rows = []
    for i in range(flat.sizes["case"]):
        values = [_text(flat[a].values[i]) for a in axes]
        values += [f"{float(flat['max_sd'].sel(source='combined', output=o).values[i]):.4g}" for o in outputs]
        rows.append(values)
    widths = [max(len(h), *(len(r[k]) for r in rows)) for k, h in enumerate(header)]
    print("max SD over time, all sources of each case:")
    print("  ".join(h.ljust(w) for h, w in zip(header, widths)))
    for row in rows:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths)))
    if len(outputs) < len(everything):
        print(f"(and {len(everything) - len(outputs)} wheel-force outputs of the assessment, in sweep.nc)")


def _text(value) -> str:
    import math

    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:g}"
    return str(value)
