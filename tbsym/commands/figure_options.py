"""``--figures OUTPUT …`` of ``tbsym run``, ``mc`` and ``history``: which outputs are drawn, checked
against the case before anything is computed, and the progress line while drawing."""

from __future__ import annotations

import sys

_LISTED = 8


def add_figure_arguments(parser) -> None:
    """Add ``--figures OUTPUT [OUTPUT …]`` to a command's parser."""
    parser.add_argument(
        "--figures", nargs="+", metavar="OUTPUT", default=None,
        help="outputs to draw, grouped into one figure per group (vehicles, bridge deck, wheel-rail "
             "forces), each with its PSD figures (default: the case's outputs, and the assessment's "
             "wheel forces in their own SD figure); every output is in results.nc either way; put it "
             "after CASE")


def check_figure_outputs(names, case, assessment: bool = True) -> tuple[str, ...] | None:
    """``names`` (None: the default) as a tuple, each one an output of ``case`` (with
    ``assessment``: or a wheel force its assessment adds); InputError naming ``--figures``, the
    value and the allowed names otherwise."""
    from tbsym.errors import InputError

    if names is None:
        return None
    allowed = list(dict.fromkeys((*case.outputs, *(case.assessment.contact_outputs()
                                                   if assessment and case.assessment.enabled else ()))))
    unknown = [name for name in names if name not in allowed]
    if unknown:
        more = len(allowed) - _LISTED
        shown = ", ".join(allowed[:_LISTED]) + (f", … (+{more} more)" if more > 0 else "")
        raise InputError(f"--figures {' '.join(unknown)}: not an output of the case {case.name!r}; "
                         f"allowed {shown} (add an output to the case's [outputs] names to draw it)")
    return tuple(dict.fromkeys(names))


def figure_notice(command: str, quiet: bool):
    """``notify(text)`` printing ``tbsym COMMAND: text`` on stderr, or None when ``quiet``."""
    if quiet:
        return None
    return lambda text: print(f"tbsym {command}: {text}", file=sys.stderr, flush=True)
