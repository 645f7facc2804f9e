"""``tbsym run [CASE] -o DIR``: non-stationary random response by the pseudo-excitation method."""

from tbsym.commands.conventions import add_case, add_json, add_out, add_overwrite, add_quiet

HELP = ("PEM analysis of a case (default: the paper's Sect. 6.1 case); writes results.nc, summary.json, "
        "figures and assessment.json (running safety, ride comfort)")


def add_arguments(parser) -> None:
    from tbsym.commands.figure_options import add_figure_arguments

    add_case(parser)
    add_out(parser, "result directory: a new or empty one (checked before computing; written in one step)")
    add_overwrite(parser)
    add_assessment_switch(parser)
    add_quiet(parser)
    add_json(parser)
    add_figure_arguments(parser)


def add_assessment_switch(parser) -> None:
    """``--assess/--no-assess``: override the case's ``assessment.enabled`` for this run."""
    parser.add_argument("--assess", dest="assess", action="store_const", const=True, default=None,
                        help="assess running safety and ride comfort (the default unless the case sets "
                             "assessment.enabled = false)")
    parser.add_argument("--no-assess", dest="assess", action="store_const", const=False,
                        help="skip the assessment: no wheel-force outputs, no assessment.json")


def with_assessment_switch(case, assess):
    """``case`` with ``assessment.enabled`` set to ``assess`` (None: as the case has it)."""
    if assess is None or assess == case.assessment.enabled:
        return case
    from tbsym.solve.config.case import case_from_dict

    table = {key: value for key, value in case.resolved.items()}
    table["assessment"] = dict(table["assessment"], enabled=assess)
    if assess and not table["assessment"]["vehicles"] and case.vehicles:
        table["assessment"]["vehicles"] = [1]
    return case_from_dict(table, case.source, case.text)


def run(args) -> int:
    from tbsym.solve.io.files import check_output_directory

    check_output_directory(args.out, args.overwrite, field="--out")  # fails now, not after computing

    import sys
    import warnings

    from tbsym.commands.conventions import print_json, report_written
    from tbsym.solve.config.case import load_case
    from tbsym.solve.io.progress import phase_log, step_progress
    from tbsym.solve.methods.runner import run_pem_case
    from tbsym.commands.figure_options import check_figure_outputs, figure_notice
    from tbsym.solve.post.assessment_files import write_assessed_results
    from tbsym.solve.post.assessment_text import assessment_lines

    with phase_log("run", enabled=not args.quiet) as log:
        case = with_assessment_switch(load_case(args.case), args.assess)
        figure_outputs = check_figure_outputs(args.figures, case)  # before computing
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            # restored on leaving catch_warnings
            warnings.showwarning = lambda message, *rest: print(f"tbsym run: warning: {message}", file=sys.stderr)
            with step_progress("PEM", enabled=not args.quiet, building="building the model") as progress:
                response = run_pem_case(case, progress=progress)
        directory, report = write_assessed_results(response, case, args.out, overwrite=args.overwrite,
                                                   figure_outputs=figure_outputs,
                                                   notify=figure_notice("run", args.quiet))
        if log is not None:
            log.line(f"{case.name}: {response.attrs['n_columns']} pseudo-excitation columns, "
                     f"{response.attrs['n_steps']} steps; {log.timings()}")
    if args.json:
        print_json(written_summary(directory, report))
    elif not args.quiet:
        print_output_table(directory, case)
        if report is not None:
            print("\n".join(assessment_lines(report)))
    report_written(directory, args)
    return 0


def written_summary(directory, report) -> dict:
    """The machine-readable summary of a result directory: summary.json's content, with the
    assessment report (assessment.json's) under ``assessment`` when there is one."""
    import json
    from pathlib import Path

    document = json.loads((Path(directory) / "summary.json").read_text(encoding="utf-8"))
    document["directory"] = str(directory)
    if report is not None:
        document["assessment"] = json.loads((Path(directory) / "assessment.json").read_text(encoding="utf-8"))
    return document


def print_output_table(directory, case) -> None:
    """Max SD and its time of the case's outputs (the assessment's wheel forces counted only)."""
    from tbsym.solve.io.results import read_results, summary

    table = summary(read_results(directory))["outputs"]
    shown = [name for name in table if name in case.outputs]
    width = max((len(name) for name in shown), default=6)
    if shown:
        print(f"{'output':<{width}}  {'max SD':>12}  {'unit':<7} {'t_max (s)':>9}")
    for name in shown:
        row = table[name]
        print(f"{name:<{width}}  {row['max_sd']:>12.5g}  {row['unit']:<7} {row['t_max']:>9.3f}")
    if len(shown) < len(table):
        print(f"(and {len(table) - len(shown)} wheel-force outputs of the assessment, in results.nc)")
