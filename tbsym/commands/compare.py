"""``tbsym compare A B [-o DIR] [--outputs NAME ...] [--source NAME] [--json]``: the relative
differences of the SD curves of two result directories, B the reference.

``--outputs`` takes names (comma-separated or one per word) before or after A and B: argparse
gives a trailing option every word after it, so the two directories missing from the
positionals are taken from the end of ``--outputs`` (output names are not result directories).
"""

from __future__ import annotations

from tbsym.commands.conventions import add_json, add_out, add_quiet

HELP = "compare the SD curves of two result directories (B is the reference)"


def add_arguments(parser) -> None:
    parser.add_argument("directories", nargs="*", metavar="A B",
                        help="A, the result directory to assess (the -o of `tbsym run` or `tbsym mc`), and B, "
                             "the reference result directory")
    add_out(parser, "also write DIR/compare.json and DIR/compare.png (the SD curves overlaid)", required=False)
    parser.add_argument(
        "--outputs",
        nargs="+",
        action="extend",
        metavar="NAME",
        default=None,
        help="outputs to compare, comma-separated or one per word, before or after A B "
             "(default: every output both have)",
    )
    parser.add_argument(
        "--source",
        default="combined",
        help="source whose SD is compared (default: combined, all sources together)",
    )
    add_quiet(parser)
    add_json(parser)


def split_arguments(directories: list[str], outputs: list[str] | None) -> tuple[str, str, list[str] | None]:
    """(A, B, outputs) from the positionals and ``--outputs``, the directories the options took
    moved back from the end of ``outputs``; InputError unless there are exactly two directories."""
    from tbsym.errors import InputError

    directories, words = list(directories), list(outputs or [])
    missing = 2 - len(directories)
    if missing > 0 and len(words) > missing:
        directories += words[-missing:]
        words = words[:-missing]
    if len(directories) != 2:
        raise InputError(f"result directories {directories!r}: expected two, A and the reference B "
                         f"(tbsym compare A B [--outputs NAME ...])")
    names = [name for word in words for name in word.split(",") if name] if outputs is not None else None
    if names == []:
        raise InputError("--outputs: expected at least one output name")
    return directories[0], directories[1], names


def run(args) -> int:
    from tbsym.commands.conventions import print_json, report_written
    from tbsym.solve.io.compare import compare_directories, write_comparison
    from tbsym.solve.io.progress import phase, phase_log

    a_directory, b_directory, outputs = split_arguments(args.directories, args.outputs)
    with phase_log("compare", enabled=not args.quiet and args.out is not None):
        comparison, a, b = compare_directories(a_directory, b_directory, outputs, args.source)
        if args.out is not None:
            with phase("drawing compare.png"):
                write_comparison(comparison, a, b, args.out)
    if args.json:
        print_json(comparison.to_json())
    elif not args.quiet:
        print(comparison.table())
    if args.out is not None:
        report_written(args.out, args)
    return 0
