"""``tbsym mc [CASE] --samples N --seed S --out DIR [--chunk-size K]``: Monte Carlo simulation of a case."""

HELP = ("Monte Carlo analysis of a case (N seeded samples); writes results.nc, summary.json, figures and "
        "assessment.json (running safety counted over the samples) like `tbsym run`")


def add_arguments(parser) -> None:
    from tbsym.commands.figure_options import add_figure_arguments

    parser.add_argument("case", nargs="?", default=None, help="case TOML file (default: built-in Sect. 6.1 case)")
    parser.add_argument("--samples", type=int, required=True, metavar="N", help="number of samples per source (>= 2)")
    parser.add_argument("--seed", type=int, required=True, metavar="S", help="random seed (integer >= 0)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="result directory: a new or empty one (checked before computing; written in one step)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an --out holding an earlier tbsym result, as a whole (a directory with "
                             "other files is never written into)")
    parser.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        metavar="K",
        help="samples integrated together (default: as many as fit in memory); the numbers do not depend on it",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary table, no assessment lines")
    add_figure_arguments(parser)


def run(args) -> int:
    from tbsym.solve.io.files import check_output_directory

    check_output_directory(args.out, args.overwrite, field="--out")  # fails now, not after computing

    import sys
    import warnings

    from tbsym.commands.figure_options import check_figure_outputs, figure_notice
    from tbsym.solve.post.assessment_files import write_assessed_results
    from tbsym.solve.post.assessment_text import assessment_lines
    from tbsym.solve.config.case import load_case
    from tbsym.solve.methods.montecarlo import run_mc_case
    from tbsym.solve.io.progress import step_progress
    from tbsym.solve.io.results import read_results, summary

    case = load_case(args.case)
    figure_outputs = check_figure_outputs(args.figures, case)  # before computing
    previous_format = warnings.formatwarning  # catch_warnings does not restore it
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.formatwarning = lambda message, *rest: f"tbsym mc: warning: {message}\n"
            with step_progress("Monte Carlo", enabled=not args.quiet) as progress:
                response = run_mc_case(case, args.samples, args.seed, args.chunk_size, progress)
    finally:
        warnings.formatwarning = previous_format
    directory, report = write_assessed_results(response, case, args.out, overwrite=args.overwrite,
                                               figure_outputs=figure_outputs,
                                               notify=figure_notice("mc", args.quiet))
    if not args.quiet:
        attrs = response.attrs
        earthquake = f" ({attrs['earthquake_input']} earthquake)" if "earthquake_input" in attrs else ""
        print(f"{case.name}: {response.n_samples} samples (seed {response.seed}) of {', '.join(response.sources)}"
              f"{earthquake}, "
              f"{attrs['n_chunks']} chunk(s) of {attrs['chunk_size']}, {attrs['n_steps']} steps, "
              f"{response.wall_time_s:.1f} s", file=sys.stderr)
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
        if report is not None:
            print("\n".join(assessment_lines(report)))
    print(f"wrote {directory}")
    return 0
