"""``tbsym history [CASE] --ground-motion FILE [--irregularity FILE] -o DIR``: deterministic
time histories of a case under a recorded ground motion and/or a track irregularity profile."""

from tbsym.commands.conventions import add_case, add_json, add_out, add_overwrite, add_quiet

HELP = ("deterministic time histories under a recorded ground acceleration and/or an irregularity "
        "profile; writes history.csv, history.nc, history.png")


def add_arguments(parser) -> None:
    from tbsym.commands.figure_options import add_figure_arguments

    add_case(parser)
    parser.add_argument("--ground-motion", metavar="FILE", default=None,
                        help="the left abutment's ground acceleration, applied to every foundation with the "
                             "case's wave-passage lag: a CSV with columns time (s), lateral, vertical (in "
                             "--units), or a PEER NGA .AT2 record (in g, NPTS and DT from its header) of the "
                             "lateral component; the format is told by the extension, else by the content")
    parser.add_argument("--vertical", metavar="FILE", default=None,
                        help="PEER .AT2 record of the vertical component, beside an AT2 --ground-motion or "
                             "alone (no lateral motion); same DT as the lateral record, the shorter one is "
                             "zero after its end")
    parser.add_argument("--units", metavar="UNIT", default=None,
                        help="units of a CSV record's accelerations: m/s2 (default), g (standard gravity "
                             "9.80665 m/s²) or gal (cm/s²); AT2 records are in g")
    parser.add_argument("--scale", metavar="FACTOR", default=None,
                        help="factor > 0 applied to the record after --units (default 1). A record whose "
                             "peak then exceeds 5 g (49.03 m/s²) is refused, naming the line: the largest "
                             "ground accelerations ever recorded are about 4 g, so a larger peak is a unit "
                             "mix-up (gal read as m/s² is 100× too large) or a corrupt value")
    parser.add_argument("--irregularity", metavar="FILE", default=None,
                        help="CSV with columns x (m), ry (m), rtheta (rad), rz (m) covering the wheelsets' route")
    parser.add_argument("--baseline", choices=("constant", "none"), default="constant",
                        help="record baseline: subtract the constant acceleration that zeroes the final "
                             "velocity (default), or none")
    parser.add_argument("--record-set", metavar="FILE", nargs="+", default=None,
                        help="two or more records (CSV or PEER .AT2 lateral components, in --units, × --scale) "
                             "as the earthquake, one history each: writes record_set.json with every "
                             "output's peak per record and their mean and SD over the set, and the "
                             "Clough-Penzien PSD fitted to the records' mean response spectrum")
    parser.add_argument("--pem", action="store_true",
                        help="with --record-set: also run PEM under the fitted PSD and set its largest SD "
                             "beside the records' peaks")
    add_out(parser, "result directory: a new or empty one (checked before computing; written in one step)")
    add_overwrite(parser)
    add_quiet(parser)
    add_json(parser)
    add_figure_arguments(parser)


def run(args) -> int:
    from tbsym.solve.io.files import check_output_directory

    check_output_directory(args.out, args.overwrite, what="history", field="--out")  # fails now, not after computing

    import warnings

    from tbsym.commands.conventions import print_json, report_written
    from tbsym.commands.figure_options import check_figure_outputs, figure_notice
    from tbsym.errors import InputError
    from tbsym.solve.config.case import load_case
    from tbsym.solve.engine.newmark_stability import NonFiniteStateError
    from tbsym.solve.io.progress import phase_log, step_progress
    from tbsym.solve.methods.history import run_history, write_history

    if args.record_set is not None:
        return _record_set(args)
    if args.pem:
        raise InputError("--pem applies to --record-set FILE FILE …")
    if args.ground_motion is None and args.vertical is None and args.irregularity is None:
        raise InputError("give --ground-motion FILE, --irregularity FILE or both")
    record = _ground_record(args)
    formatwarning = warnings.formatwarning
    with phase_log("history", enabled=not args.quiet) as log:
        case = load_case(args.case)
        figure_outputs = check_figure_outputs(args.figures, case, assessment=False)  # before computing
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("always")
                warnings.formatwarning = lambda message, *rest: f"tbsym history: warning: {message}\n"
                with step_progress("history", enabled=not args.quiet, building="building the model") as progress:
                    result = run_history(case, record, args.irregularity, baseline=args.baseline,
                                         progress=progress)
        except NonFiniteStateError as error:
            raise InputError(f"{error}; nothing written") from None
        finally:
            warnings.formatwarning = formatwarning
        notify = figure_notice("history", args.quiet)
        if notify is not None:
            notify("drawing figures…")
        directory = write_history(result, args.out, overwrite=args.overwrite, figure_outputs=figure_outputs)
        if log is not None:
            log.line(f"{case.name}: {result.time.size - 1} steps of {result.attrs['dt_s']:g} s; {log.timings()}")
    peaks = history_peaks(result)
    if args.json:
        print_json({"case": case.name, "directory": str(directory), "dt_s": float(result.attrs["dt_s"]),
                    "n_steps": int(result.time.size - 1), "outputs": peaks})
    elif not args.quiet:
        width = max(len(name) for name in result.outputs)
        print(f"{'output':<{width}}  {'max |total|':>12}  {'unit':<7} {'t (s)':>8}")
        for name, row in peaks.items():
            print(f"{name:<{width}}  {row['max_abs_total']:>12.5g}  {row['unit']:<7} {row['t']:>8.3f}")
    report_written(directory, args)
    return 0


def history_peaks(result) -> dict:
    """Per output: the largest |total response| (its unit), when (s), and its unit."""
    import numpy as np

    peaks = {}
    for name, unit, values in zip(result.outputs, result.units, result.response):
        k = int(np.argmax(np.abs(values)))
        peaks[name] = {"max_abs_total": float(abs(values[k])), "t": float(result.time[k]), "unit": unit}
    return peaks


def _ground_record(args):
    """The GroundRecord of --ground-motion/--vertical with --units and --scale, or None."""
    from tbsym.errors import InputError
    from tbsym.solve.excitation.records import read_ground_motion

    if args.ground_motion is None and args.vertical is None:
        if args.units is not None or args.scale is not None:
            raise InputError("--units and --scale apply to a ground-motion record; give --ground-motion FILE")
        return None
    units, scale = _units_and_scale(args)
    return read_ground_motion(args.ground_motion, vertical=args.vertical, units=units, scale=scale)


def _units_and_scale(args) -> tuple[str | None, float]:
    """``--units`` (canonical name or None: the file's own) and ``--scale`` (> 0, default 1)."""
    from tbsym.errors import InputError, positive_finite
    from tbsym.solve.excitation.records import canonical_units

    scale = 1.0 if args.scale is None else positive_finite("--scale", args.scale)
    units = args.units
    if units is not None:
        try:
            units = canonical_units(units)
        except InputError:
            raise InputError(f"--units {units!r}: allowed m/s2, g (9.80665 m/s²), gal (cm/s²)") from None
    return units, scale


def _record_set(args) -> int:
    """``--record-set``: one history per record, statistics over the set (record_set.json)."""
    import sys

    from tbsym.commands.conventions import print_json, report_written
    from tbsym.errors import InputError
    from tbsym.solve.config.case import load_case
    from tbsym.solve.excitation.records import read_ground_motion
    from tbsym.solve.methods.record_set import run_record_set, write_record_set

    given = [name for name, value in (("--ground-motion", args.ground_motion), ("--vertical", args.vertical),
                                      ("--irregularity", args.irregularity), ("--figures", args.figures))
             if value is not None]
    if given:
        raise InputError(f"--record-set and {', '.join(given)}: give a record set alone")
    if len(args.record_set) < 2:
        raise InputError(f"--record-set {args.record_set[0]}: expected at least 2 records for statistics over the set")
    units, scale = _units_and_scale(args)
    records = [read_ground_motion(path, units=units, scale=scale) for path in args.record_set]
    case = load_case(args.case)
    progress = None if args.quiet else (lambda i, n: print(f"tbsym history: record {i + 1}/{n} …", file=sys.stderr))
    summary = run_record_set(case, records, baseline=args.baseline, pem=args.pem, progress=progress)
    directory = write_record_set(summary, args.out, overwrite=args.overwrite)
    if args.json:
        print_json(summary)
    elif not args.quiet:
        width = max(len(name) for name in summary["outputs"])
        print(f"{'output':<{width}}  {'mean peak':>12}  {'SD':>12}  unit")
        for name, row in summary["outputs"].items():
            print(f"{name:<{width}}  {row['mean_peak']:>12.5g}  {row['sd_peak']:>12.5g}  {row['unit']}")
    report_written(directory, args)
    return 0
