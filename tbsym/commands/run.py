"""``tbsym run [CASE] --out DIR``: non-stationary random response by the pseudo-excitation method."""

HELP = ("PEM analysis of a case (default: the paper's Sect. 6.1 case); writes results.nc, summary.json, "
        "figures and assessment.json (running safety, ride comfort)")


def add_arguments(parser) -> None:
    from tbsym.commands.figure_options import add_figure_arguments

    parser.add_argument("case", nargs="?", default=None, help="case TOML file (default: built-in Sect. 6.1 case)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="result directory: a new or empty one (checked before computing; written in one step)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an --out holding an earlier tbsym result, as a whole (a directory with "
                             "other files is never written into)")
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
    from tbsym.solve.io.progress import step_progress
    from tbsym.solve.methods.runner import run_pem_case

    case = load_case(args.case)
    figure_outputs = check_figure_outputs(args.figures, case)  # before computing
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        # restored on leaving catch_warnings
        warnings.showwarning = lambda message, *rest: print(f"tbsym run: warning: {message}", file=sys.stderr)
        with step_progress("PEM", enabled=not args.quiet) as progress:
            response = run_pem_case(case, progress=progress)
    directory, report = write_assessed_results(response, case, args.out, overwrite=args.overwrite,
                                               figure_outputs=figure_outputs,
                                               notify=figure_notice("run", args.quiet))
    if not args.quiet:
        print(f"{case.name}: {response.attrs['n_columns']} pseudo-excitation columns, "
              f"{response.attrs['n_steps']} steps, {response.wall_time_s:.1f} s", file=sys.stderr)
        from tbsym.solve.io.results import read_results, summary

        table = summary(read_results(directory))["outputs"]
        shown = [name for name in table if name in case.outputs]  # the assessment's wheel forces: below
        width = max((len(name) for name in shown), default=6)
        if shown:
            print(f"{'output':<{width}}  {'max SD':>12}  {'unit':<7} {'t_max (s)':>9}")
        for name in shown:
            row = table[name]
            print(f"{name:<{width}}  {row['max_sd']:>12.5g}  {row['unit']:<7} {row['t_max']:>9.3f}")
        if len(shown) < len(table):
            print(f"(and {len(table) - len(shown)} wheel-force outputs of the assessment, in results.nc)")
        if report is not None:
            print("\n".join(assessment_lines(report)))
    print(f"wrote {directory}")
    return 0
