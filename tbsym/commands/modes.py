"""``tbsym modes [CASE] [-n/--count N] [--json] [-o DIR]``: the bridge's natural frequencies and
mode labels, and with ``-o/--out`` its mode shapes as data and a figure."""

from __future__ import annotations

from tbsym.commands.conventions import JSON_HELP, add_case, add_out, add_quiet

HELP = "natural frequencies (rad/s, Hz) and dominant deck motion of the bridge's modes"


def add_arguments(parser) -> None:
    add_case(parser, "TOML case file; its [bridge] table describes the bridge: parametric keys, model = FOLDER or "
             "opensees = SCRIPT (default: the paper's bridge)")
    parser.add_argument(
        "-n", "--count", "--n",  # --n: the earlier spelling
        dest="n_modes",
        metavar="N",
        default=None,
        help="number of modes to extract and print (default: the case's n_modes, 60 for the paper)",
    )
    parser.add_argument("--json", action="store_true",
                        help=JSON_HELP + ': {"modes": [{"omega" (rad/s), "hz", "direction"}, ...]}')
    add_out(parser, "also write the mode shapes at every node (modes.nc), the table (modes.json) and a "
                    "figure of the first modes (modes.png) into DIR, a new or empty directory", required=False)
    add_quiet(parser)


def read_bridge_table(path: str) -> dict:
    """The ``[bridge]`` table of the TOML case file at ``path`` ({} if absent); InputError naming
    the file if it cannot be read or parsed."""
    from tbsym.solve.io.files import read_toml

    _, document = read_toml(path, "case")
    table = document.get("bridge", {})
    if not isinstance(table, dict):
        raise _input_error(f"{path}: bridge = {table!r}: expected a [bridge] table")
    return table


def _input_error(message: str):
    from tbsym.errors import InputError

    return InputError(message)


def _mode_count(text: str | None):
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        raise _input_error(f"--count = {text!r}: expected an integer ≥ 1") from None
    if value < 1:
        raise _input_error(f"--count = {text!r}: expected an integer ≥ 1")
    return value


def run(args) -> int:
    import json
    import math
    from dataclasses import replace

    from tbsym.errors import InputError
    from pathlib import Path

    from tbsym.solve.model.bridge import BridgeSpec, build_bridge
    from tbsym.solve.model.bridge_import import bridge_spec_from_dict

    n_modes = _mode_count(args.n_modes)
    if args.out is not None:
        from tbsym.solve.io.files import check_output_directory

        check_output_directory(args.out, False, field="--out")  # fails now, not after computing
    if args.case is None:
        spec = BridgeSpec.paper()
    else:
        table = read_bridge_table(args.case)
        try:
            spec = bridge_spec_from_dict(table, "bridge", Path(args.case).parent)
        except InputError as error:
            raise InputError(f"{args.case}: {error}") from None
    if n_modes is not None:
        if n_modes > spec.n_free:
            raise InputError(
                f"--count = {n_modes}: expected at most {spec.n_free}, the number of free DOFs of this bridge"
            )
        spec = replace(spec, n_modes=n_modes)

    model = build_bridge(spec)
    rows = [
        {"omega": float(omega), "hz": float(omega) / (2.0 * math.pi), "direction": label}
        for omega, label in zip(model.omega, model.mode_labels)
    ]
    if args.out is not None:
        _write_shapes(model, args.out, args.case or "the paper's bridge")
    if args.json:
        print(json.dumps({"modes": rows}, indent=1))
    elif not args.quiet:
        print(f"{'mode':>4}  {'omega (rad/s)':>13}  {'f (Hz)':>8}  direction")
        for number, row in enumerate(rows, start=1):
            print(f"{number:>4}  {row['omega']:>13.4f}  {row['hz']:>8.4f}  {row['direction']}")
    if args.out is not None:
        from tbsym.commands.conventions import report_written

        report_written(args.out, args)
    return 0


def _write_shapes(model, out: str, source: str) -> None:
    from tbsym.solve.io.mode_shapes import mode_shape_dataset, write_mode_shapes

    assembled = model.assembled
    dataset = mode_shape_dataset(
        model.omega, model.mode_labels, model.damping_ratio, assembled.tags, model.node_xyz,
        assembled.tags[model.deck_nodes], model.node_mode_shapes(), model.node_connections(), source)
    write_mode_shapes(dataset, out)
