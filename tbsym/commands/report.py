"""``tbsym report STUDY [-o DIR] [--json]``: the toolkit's Sect. 6.2–6.3 numbers beside the paper's.

Like every ``-o/--out`` of the command line, ``DIR`` is a folder: the report is ``DIR/report.md``
(default ``STUDY/report.md``)."""

from tbsym.commands.conventions import add_json, add_out, add_quiet

HELP = "Markdown report: sweep results in STUDY beside every number and trend of the paper's Sects. 6.2-6.3"


def add_arguments(parser) -> None:
    parser.add_argument("directory", metavar="STUDY",
                        help="a `tbsym sweep` output directory, or a directory of them (STUDY/*/sweep.nc)")
    add_out(parser, "folder of the report, DIR/report.md (default: STUDY); created if absent", required=False)
    add_quiet(parser)
    add_json(parser)


def run(args) -> int:
    from pathlib import Path

    from tbsym.commands.conventions import report_written
    from tbsym.commands.sweep import figure_warnings_printed
    from tbsym.errors import InputError
    from tbsym.solve.paper.report import REPORT_FILE, report_json, write_report
    from tbsym.solve.io.progress import phase, phase_log

    target = None
    if args.out is not None:
        folder = Path(args.out)
        if folder.exists() and not folder.is_dir():
            raise InputError(f"--out {folder}: is a file; expected a folder (the report is written as "
                             f"{folder}/{REPORT_FILE})")
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise InputError(f"--out {folder}: cannot create the folder ({error.strerror or error})") from None
        target = folder / REPORT_FILE
    with phase_log("report", enabled=not args.quiet), figure_warnings_printed("report"):
        with phase("reading the studies and writing the report"):
            report, path = write_report(args.directory, target)
    if args.json:
        print(report_json(report))
    elif not args.quiet:
        counts = report.counts()
        placeholders = sorted(kind for kind, study in report.studies.items() if study.placeholder)
        print(", ".join(f"{n} {verdict}" for verdict, n in sorted(counts.items()))
              + (f"; placeholder studies: {', '.join(placeholders)}" if placeholders else ""))
    report_written(path, args)
    return 0
