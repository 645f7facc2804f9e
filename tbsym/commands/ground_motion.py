"""``tbsym ground-motion [CASE] [--samples N --seed S] -o DIR``: a case's earthquake input, looked
at before a train runs over it: its PSDs, the target spectrum, the spectrum the PSD implies and the
mean spectrum of seeded samples (``ground_motion.json``, ``ground_motion.png``), and the
Clough–Penzien parameters that fit the target."""

HELP = ("the earthquake input of a case (PSD, target, implied and sample-mean response spectra, a "
        "Clough-Penzien fit); writes ground_motion.json and ground_motion.png")

from tbsym.commands.conventions import add_case, add_json, add_out, add_overwrite, add_quiet

JSON_NAME = "ground_motion.json"
PNG_NAME = "ground_motion.png"


def add_arguments(parser) -> None:
    add_case(parser)
    parser.add_argument("--samples", metavar="N", default="50",
                        help="seeded samples whose mean response spectrum is shown (default 50)")
    parser.add_argument("--seed", metavar="S", default="1", help="seed of the samples (default 1)")
    add_out(parser, "output directory: a new or empty one (checked before computing; written in one step)")
    add_overwrite(parser)
    add_quiet(parser)
    add_json(parser)


def _integer(name: str, text: str, minimum: int) -> int:
    from tbsym.errors import InputError

    try:
        value = int(text)
    except ValueError:
        raise InputError(f"{name} = {text!r}: expected an integer >= {minimum}") from None
    if value < minimum:
        raise InputError(f"{name} = {value}: expected an integer >= {minimum}")
    return value


def run(args) -> int:
    from tbsym.solve.io.files import check_output_directory

    samples = _integer("--samples", args.samples, 1)
    seed = _integer("--seed", args.seed, 0)
    check_output_directory(args.out, args.overwrite, what="ground motion", field="--out")  # fails now

    import json

    from tbsym import __version__
    from tbsym.commands.conventions import print_json, report_written
    from tbsym.solve.config.case import load_case
    from tbsym.solve.excitation.ground_motion_summary import ground_motion_summary
    from tbsym.solve.io.files import staged_directory
    from tbsym.solve.io.ground_motion_figure import plot_ground_motion
    from tbsym.solve.io.progress import phase, phase_log

    case = load_case(args.case)  # before any progress line: a bad case is one line of error
    with phase_log("ground-motion", enabled=not args.quiet):
        summary = {"tbsym_result_format": "ground_motion/1", "tbsym_version": __version__, "case": case.name}
        with phase(f"response spectra of {samples} samples and a Clough-Penzien fit"):
            summary |= ground_motion_summary(case.earthquake, samples, seed)
        text = json.dumps(summary, indent=1, ensure_ascii=False, allow_nan=True).replace("NaN", "null")
        with staged_directory(args.out, "ground motion", overwrite=bool(args.overwrite), field="--out") as staging:
            (staging / JSON_NAME).write_text(text + "\n", encoding="utf-8")
            with phase("drawing figures"):
                plot_ground_motion(summary, staging / PNG_NAME)
    if args.json:
        print_json(json.loads(text))
    elif not args.quiet:
        _print_summary(case, summary, samples)
    report_written(args.out, args)
    return 0


def _print_summary(case, summary: dict, samples: int) -> None:
    lateral = summary["lateral"]
    print(f"{case.name}: target {summary['target']}; implied spectrum within "
          f"{100 * lateral['implied_vs_target_max_relative_error_0.1_4s']:.1f} %, mean of {samples} samples within "
          f"{100 * lateral['samples_vs_target_max_relative_error_0.1_4s']:.1f} % of it over 0.1-4 s")
    fit = summary["clough_penzien_fit"]
    print("Clough-Penzien fit: " + ", ".join(f"{k} = {fit[k]['value']:.4g} {fit[k]['unit']}"
                                             for k in ("S0", "omega_g", "zeta_g", "omega_f", "zeta_f"))
          + f" (implied spectrum within {100 * fit['max_relative_error']:.1f} % of the target)")
    for note in summary["unverified"]:
        print(f"unverified: {note}")
