"""``tbsym mc [CASE] --samples N --seed S -o DIR [--chunk-size K]``: Monte Carlo simulation of a case."""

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
        help="samples integrated together (default: as many as fit in memory); the numbers do not depend on it",
    )
    add_assessment_switch(parser)
    add_quiet(parser)
    add_json(parser)
    add_figure_arguments(parser)


def run(args) -> int:
    from tbsym.solve.io.files import check_output_directory

    check_output_directory(args.out, args.overwrite, field="--out")  # fails now, not after computing

    import warnings

    from tbsym.commands.conventions import print_json, report_written
    from tbsym.commands.run import with_assessment_switch, written_summary
    from tbsym.solve.config.case import load_case
    from tbsym.solve.io.progress import phase_log, step_progress
    from tbsym.solve.methods.montecarlo import run_mc_case
    from tbsym.commands.figure_options import check_figure_outputs, figure_notice
    from tbsym.solve.post.assessment_files import write_assessed_results
    from tbsym.solve.post.assessment_text import assessment_lines

    previous_format = warnings.formatwarning  # catch_warnings does not restore it
    with phase_log("mc", enabled=not args.quiet) as log:
        case = with_assessment_switch(load_case(args.case), args.assess)
        figure_outputs = check_figure_outputs(args.figures, case)  # before computing
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("always")
                warnings.formatwarning = lambda message, *rest: f"tbsym mc: warning: {message}\n"
                with step_progress("Monte Carlo", enabled=not args.quiet, building="building the model") as progress:
                    response = run_mc_case(case, args.samples, args.seed, args.chunk_size, progress)
        finally:
            warnings.formatwarning = previous_format
        directory, report = write_assessed_results(response, case, args.out, overwrite=args.overwrite,
                                                   figure_outputs=figure_outputs,
                                                   notify=figure_notice("mc", args.quiet))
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
