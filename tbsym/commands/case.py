"""``tbsym case [CASE] [--json]``: a case with every default filled in, in SI units.

The output is a case file itself (``Case.resolved``, :mod:`tbsym.solve.config.case`): read back it gives
the same case. TOML carries the unit of each key as a comment (:data:`tbsym.solve.model.defaults.UNITS`).
"""

from __future__ import annotations

from tbsym.commands.conventions import JSON_HELP, add_case

HELP = ("a case (default: the built-in Sect. 6.1 case) with every default filled in, in SI units, "
        "as a case file (TOML, or JSON with --json); --keys: the reference of every case, vehicle and sweep key")


def add_arguments(parser) -> None:
    add_case(parser)
    parser.add_argument("--json", action="store_true", help=JSON_HELP + " (the resolved case as JSON, not TOML)")
    parser.add_argument("--keys", nargs="?", const="-", default=None, metavar="FILE",
                        help="print the reference of every case, vehicle and sweep key (units, defaults, "
                             "allowed values) as Markdown, or write it to FILE (docs/case-keys.md is it)")


def _split_key(text: str) -> list[str]:
    """The parts of a dotted TOML key as written by tbsym.solve.io.toml_writer (bare or quoted)."""
    import json
    import re

    return [json.loads(part) if part.startswith('"') else part
            for part in re.findall(r'"(?:[^"\\]|\\.)*"|[A-Za-z0-9_-]+', text)]


def _unit(path: list[str], units: dict) -> str | None:
    for pattern, unit in units.items():
        parts = pattern.split(".")
        if len(parts) == len(path) and all(p in ("*", q) for p, q in zip(parts, path)):
            return unit
    return None


def design_lines(case) -> list[str]:
    """Comment lines with the numbers derived from a design spectrum (none for the paper's parameters)."""
    design = getattr(case.earthquake, "design", None)
    if design is None:
        return []
    s = design.summary()
    lines = ["# excitation.earthquake.spectrum, as derived (tbsym ground-motion shows the spectra):",
             f"#   lateral: spectrum-compatible PSD of {s['horizontal']}, strong-motion duration "
             f"{s['duration_s']:g} s: {s['lateral_iterations']} iterations, implied spectrum within "
             f"{100 * s['lateral_max_relative_error']:.2f} % of the target; RMS acceleration "
             f"{s['lateral_rms_acceleration_m_s2']:.4g} m/s²"]
    if "vertical_iterations" in s:
        lines.append(f"#   vertical: spectrum-compatible PSD of {s['vertical']}: {s['vertical_iterations']} "
                     f"iterations, within {100 * s['vertical_max_relative_error']:.2f} %")
    else:
        lines.append(f"#   vertical: {s['vertical']} (PSD = ratio² × lateral)")
    lines += [f"#   unverified: {note}" for note in s["unverified"]]
    return lines


def annotated_toml(case) -> str:
    """``case.resolved`` as TOML, with a header and the unit of each key as a trailing comment."""
    import re

    from tbsym.solve.model.defaults import NO_VALUE, UNITS
    from tbsym.solve.io.toml_writer import toml_text

    lines = [f"# {' '.join(case.source.split())}: the case with every default filled in (`tbsym case`).",
             "# SI units: m, s, kg, N, Pa, rad/s (speed in m/s); reading this file back gives the same case.",
             "# Keys without a default, absent unless set:"]
    lines += [f"#   {key}: {meaning}" for key, meaning in NO_VALUE.items()]
    lines += design_lines(case)
    table: list[str] = []
    for line in toml_text(case.resolved).splitlines():
        header = re.fullmatch(r"\[(.*)\]", line)
        if header:
            table = _split_key(header.group(1))
        else:
            key = re.match(r'("(?:[^"\\]|\\.)*"|[A-Za-z0-9_-]+) = ', line)
            unit = key and _unit(table + _split_key(key.group(1)), UNITS)
            if unit:
                line = f"{line}  # {unit}"
        lines.append(line)
    return "\n".join(lines) + "\n"


def run(args) -> int:
    import json

    from tbsym.solve.config.case import load_case

    if args.keys is not None:
        return _write_keys(args)
    case = load_case(args.case)
    if args.json:
        print(json.dumps(case.resolved, indent=1, ensure_ascii=False, allow_nan=False))
    else:
        print(annotated_toml(case), end="")
    return 0


def _write_keys(args) -> int:
    from pathlib import Path

    from tbsym.errors import InputError
    from tbsym.solve.study.key_reference import reference_markdown

    if args.case is not None or args.json:
        raise InputError("--keys: the reference covers every case; give it without CASE and --json")
    text = reference_markdown()
    if args.keys == "-":
        print(text, end="")
        return 0
    try:
        Path(args.keys).write_text(text, encoding="utf-8")
    except OSError as error:
        raise InputError(f"--keys {args.keys}: cannot write ({error.strerror or error})") from None
    print(f"wrote {args.keys}")
    return 0
