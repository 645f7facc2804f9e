"""``tbsym export RESULT [--csv] -o DIR [--psd-time T ...] [-q] [--json]``: a result directory's
numbers as CSV files."""

from tbsym.commands.conventions import JSON_HELP

HELP = ("export a result directory (of run, mc or history) to CSV: SD(t), max SD, mean and PSD of "
        "results.nc, the histories of history.nc, one long-format file per quantity")


def add_arguments(parser) -> None:
    parser.add_argument("directory", metavar="RESULT", help="result directory: the --out of `tbsym run`, `tbsym mc` "
                                                         "or `tbsym history`")
    parser.add_argument("--csv", action="store_true",
                        help="write CSV files (the one format, also the default): a header row naming the "
                             "columns and units, numbers exact (the shortest decimal that reads back the same)")
    parser.add_argument("-o", "--out", required=True, metavar="DIR",
                        help="a new or empty directory for the CSV files (written in one step)")
    parser.add_argument("--psd-time", action="append", default=None, metavar="T", dest="psd_times",
                        help="export the PSD only at the kept PSD time nearest to T (s); repeat for several "
                             "(default: every kept time, which for the paper's case is some 450 MB)")
    parser.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    parser.add_argument("--json", action="store_true", help=JSON_HELP + ": {file: data rows}")


def run(args) -> int:
    import json

    from tbsym.solve.io.csv_export import export_csv

    rows = export_csv(args.directory, args.out, args.psd_times)
    if args.json:
        print(json.dumps({"out": str(args.out), "files": rows}, indent=1))
    elif not args.quiet:
        for name, count in rows.items():
            print(f"wrote {args.out}/{name} ({count} rows)")
    return 0
