"""``tbsym mc [CASE] --samples N --seed S -o DIR [--chunk-size K] [--workers K | --scheduler ADDR | --serial]``:
Monte Carlo simulation of a case, its chunks on the sweeps' executor, resumable.

Serial in-process is the default (no option): it is as fast as Dask for N up to the engine's
widest run (1024 samples: wider chunks only pad), starts no cluster, and gives the numbers of
earlier runs bit for bit. ``--workers K`` (a LocalCluster of K single-threaded processes) or
``--scheduler ADDR`` split the samples into at least as many chunks as workers.

Every finished chunk's sums are kept in ``DIR.partial`` beside DIR
(:mod:`tbsym.solve.methods.montecarlo_checkpoints`): a killed run, run again with the same
command, integrates only the chunks it had not finished; the folder is removed once DIR is
written.
"""

from tbsym.commands.conventions import add_case, add_json, add_out, add_overwrite, add_quiet
from tbsym.commands.run import add_assessment_switch

HELP = ("Monte Carlo analysis of a case (N seeded samples); writes results.nc, summary.json, figures and "
        "assessment.json (running safety counted over the samples) like `tbsym run`")


def add_arguments(parser) -> None:
    from tbsym.commands.figure_options import add_figure_arguments

    add_case(parser)
    parser.add_argument("--samples", type=int, required=True, metavar="N", help="number of samples per source (>= 2)")
    parser.add_argument("--seed", type=int, required=True, metavar="S", help="random seed (integer >= 0)")
    add_out(parser, "result directory: a new or empty one (checked before computing; written in one step)")
    add_overwrite(parser)
    parser.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        metavar="K",
        help="samples integrated together (default: as many as fit in memory); the numbers depend on it by "
             "rounding only",
    )
    parser.add_argument("--workers", type=int, default=None, metavar="K",
                        help="run the chunks on a Dask LocalCluster of K single-threaded worker processes")
    parser.add_argument("--scheduler", default=None, metavar="ADDR",
                        help="run the chunks on the workers of a running Dask scheduler (e.g. tcp://host:8786)")
    parser.add_argument("--serial", action="store_true",
                        help="run the chunks one after another in this process (the default)")
    add_assessment_switch(parser)
    add_quiet(parser)
    add_json(parser)
    add_figure_arguments(parser)


def run(args) -> int:
    from tbsym.solve.io.files import check_output_directory
    from tbsym.solve.methods.task_execution import check_execution_options, requested_executor

    check_execution_options(args.scheduler, args.workers, args.serial)  # before anything else
    target = check_output_directory(args.out, args.overwrite, field="--out")  # fails now, not after computing

    import sys
    import warnings

    from tbsym.commands.conventions import print_json, report_written
    from tbsym.commands.run import with_assessment_switch, written_summary
    from tbsym.solve.config.case import load_case
    from tbsym.solve.io.progress import phase_log, step_progress
    from tbsym.solve.methods.montecarlo import run_mc_case
    from tbsym.solve.methods.montecarlo_checkpoints import checkpoints_beside
    from tbsym.commands.figure_options import check_figure_outputs, figure_notice
    from tbsym.solve.post.assessment_files import write_assessed_results
    from tbsym.solve.post.assessment_text import assessment_lines

    previous_format = warnings.formatwarning  # catch_warnings does not restore it
    with phase_log("mc", enabled=not args.quiet) as log:
        case = with_assessment_switch(load_case(args.case), args.assess)
        figure_outputs = check_figure_outputs(args.figures, case)  # before computing
        checkpoints = checkpoints_beside(target, args.out)
        executor = requested_executor(args.scheduler, args.workers)  # connects to --scheduler now: an
        # unreachable one fails before the model
        notice = (lambda line: None) if args.quiet else (lambda line: print(f"tbsym mc: {line}", file=sys.stderr))
        if args.workers is not None and executor.serial:
            notice(f"--workers {args.workers}: {executor.description}; pip install -e '.[distributed]' for workers")
        elif log is not None and not executor.serial:
            log.line(f"chunks on {executor.description}")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("always")
                warnings.formatwarning = lambda message, *rest: f"tbsym mc: warning: {message}\n"
                with step_progress("Monte Carlo", enabled=not args.quiet, building="building the model") as progress:
                    response = run_mc_case(case, args.samples, args.seed, args.chunk_size, progress,
                                           executor=executor, checkpoints=checkpoints, notify=notice)
        finally:
            warnings.formatwarning = previous_format
            executor.close()  # a scheduler connection the run did not reach (refused checkpoints)
        directory, report = write_assessed_results(response, case, args.out, overwrite=args.overwrite,
                                                   figure_outputs=figure_outputs,
                                                   notify=figure_notice("mc", args.quiet))
        checkpoints.remove()  # the result is published: its chunks are no longer needed
        if log is not None:
            attrs = response.attrs
            earthquake = f" ({attrs['earthquake_input']} earthquake)" if "earthquake_input" in attrs else ""
            log.line(f"{case.name}: {response.n_samples} samples (seed {response.seed}) of "
                     f"{', '.join(response.sources)}{earthquake}, {attrs['n_chunks']} chunk(s) of "
                     f"{attrs['chunk_size']}, {attrs['n_steps']} steps; {log.timings()}")
    if args.json:
        print_json(written_summary(directory, report))
    elif not args.quiet:
        _print_table(directory, case, response)
        if report is not None:
            print("\n".join(assessment_lines(report)))
    report_written(directory, args)
    return 0


def _print_table(directory, case, response) -> None:
    """Max SD with its confidence band and time of the case's outputs."""
    from tbsym.solve.io.results import read_results, summary

    table = summary(read_results(directory))["outputs"]
    shown = [name for name in table if name in case.outputs]  # the assessment's wheel forces: below
    level = 100 * response.confidence_level
    width = max((len(name) for name in shown), default=len("output"))
    print(f"{'output':<{width}}  {'max SD':>12}  {f'{level:g} % band':>23}  {'unit':<7} {'t_max (s)':>9}")
    sd = response.all_variances()[-1] ** 0.5
    for name in shown:
        index, row = response.outputs.index(name), table[name]
        peak = int(sd[index].argmax())
        band = f"[{response.sd_lower[-1, index, peak]:.4g}, {response.sd_upper[-1, index, peak]:.4g}]"
        print(f"{name:<{width}}  {row['max_sd']:>12.5g}  {band:>23}  {row['unit']:<7} {row['t_max']:>9.3f}")
    if len(shown) < len(table):
        print(f"(and {len(table) - len(shown)} wheel-force outputs of the assessment, in results.nc)")
