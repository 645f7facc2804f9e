"""The options every command spells the same way (tests/test_command_conventions.py checks them).

- ``CASE``: the positional case file, optional where the built-in Sect. 6.1 case is the default;
- ``-o/--out DIR``: always a folder; a command that writes one file writes it inside DIR;
- ``-q/--quiet``: on every command that prints progress (every command with ``-o/--out``):
  no progress lines, no table, only the ``wrote DIR`` line (and errors and warnings);
- ``--json``: print the machine-readable summary on stdout instead of the table or text; stdout
  then holds that JSON alone (progress and ``wrote DIR`` go to stderr);
- ``--overwrite``: let ``--out`` be an earlier tbsym result, replaced as a whole.

Standard library only: ``tbsym --help`` imports every command module.
"""

from __future__ import annotations

import sys

JSON_HELP = "print the machine-readable summary on stdout instead of the table/text"
QUIET_HELP = "no progress lines and no table or text; only the 'wrote DIR' line, warnings and errors"
OVERWRITE_HELP = ("replace an --out holding an earlier tbsym result, as a whole (a directory with other "
                  "files is never written into)")
DEFAULT_CASE_HELP = "case TOML file (default: the built-in Sect. 6.1 case; `tbsym case --keys` lists every key)"


def add_case(parser, help: str = DEFAULT_CASE_HELP) -> None:
    """The optional positional ``CASE`` (None: the built-in Sect. 6.1 case)."""
    parser.add_argument("case", nargs="?", default=None, metavar="CASE", help=help)


def add_out(parser, help: str, required: bool = True) -> None:
    """``-o/--out DIR``: the folder the command writes."""
    parser.add_argument("-o", "--out", required=required, default=None, metavar="DIR", help=help)


def add_quiet(parser) -> None:
    parser.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)


def add_json(parser) -> None:
    parser.add_argument("--json", action="store_true", help=JSON_HELP)


def add_overwrite(parser) -> None:
    parser.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)


def print_json(document) -> None:
    """``document`` as strict JSON on stdout (non-finite numbers as null)."""
    import json

    print(json.dumps(_finite(document), indent=1, ensure_ascii=False, allow_nan=False))


def _finite(value):
    import math

    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def report_written(path, args) -> None:
    """The closing ``wrote PATH`` line: on stdout, or on stderr when stdout holds ``--json``."""
    print(f"wrote {path}", file=sys.stderr if getattr(args, "json", False) else sys.stdout)
