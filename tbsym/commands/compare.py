"""``tbsym compare A B [--out DIR] [--outputs NAME ...] [--source NAME] [--json]``: the relative
differences of the SD curves of two result directories, B the reference."""

from __future__ import annotations

HELP = "compare the SD curves of two result directories (B is the reference)"


def add_arguments(parser) -> None:
    parser.add_argument("a", metavar="A", help="result directory to assess (the --out of `tbsym run` or `tbsym mc`)")
    parser.add_argument("b", metavar="B", help="reference result directory")
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="also write DIR/compare.json and DIR/compare.png (the SD curves overlaid)",
    )
    parser.add_argument(
        "--outputs",
        nargs="+",
        metavar="NAME",
        default=None,
        help="outputs to compare (default: every output both have); put it after A and B",
    )
    parser.add_argument(
        "--source",
        default="combined",
        help="source whose SD is compared (default: combined, all sources together)",
    )
    parser.add_argument("--json", action="store_true", help="print compare.json's content instead of the table")


def run(args) -> int:
    import json

    from tbsym.solve.io.compare import compare_directories, write_comparison

    comparison, a, b = compare_directories(args.a, args.b, args.outputs, args.source)
    if args.out is not None:
        write_comparison(comparison, a, b, args.out, figure_outputs=args.outputs)
    if args.json:
        print(json.dumps(comparison.to_json(), indent=1, ensure_ascii=False))
    else:
        print(comparison.table())
        if args.out is not None:
            print(f"wrote {args.out}/compare.json and {args.out}/compare.png")
    return 0
