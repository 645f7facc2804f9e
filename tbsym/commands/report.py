"""``tbsym report DIR [--out FILE] [--json]``: the toolkit's Sect. 6.2–6.3 numbers beside the paper's."""

HELP = "Markdown report: sweep results in DIR beside every number and trend of the paper's Sects. 6.2-6.3"


def add_arguments(parser) -> None:
    parser.add_argument("directory", metavar="DIR",
                        help="a `tbsym sweep` output directory, or a directory of them (DIR/*/sweep.nc)")
    parser.add_argument("--out", metavar="FILE", default=None, help="the Markdown file (default DIR/report.md)")
    parser.add_argument("--json", action="store_true", help="also print the checks as JSON")


def run(args) -> int:
    from tbsym.commands.sweep import figure_warnings_printed
    from tbsym.solve.paper.report import report_json, write_report

    with figure_warnings_printed("report"):
        report, path = write_report(args.directory, args.out)
    if args.json:
        print(report_json(report))
    counts = report.counts()
    placeholders = sorted(kind for kind, study in report.studies.items() if study.placeholder)
    print(", ".join(f"{n} {verdict}" for verdict, n in sorted(counts.items()))
          + (f"; placeholder studies: {', '.join(placeholders)}" if placeholders else ""))
    print(f"wrote {path}")
    return 0
