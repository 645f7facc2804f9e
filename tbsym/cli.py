"""The ``tbsym`` command line: a thin dispatcher over ``tbsym.commands``.

Each command lives in its own light module under ``tbsym/commands`` exposing
``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``; heavy
imports happen inside ``run`` so that ``tbsym --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from tbsym import __version__
from tbsym.errors import InputError

# command name -> module under tbsym.commands; the order is the order of --help.
COMMANDS = {
    "derive": "derive",
    "vehicle-modes": "vehicle_modes",
    "modes": "modes",
    "case": "case",
    "ground-motion": "ground_motion",
    "run": "run",
    "history": "history",
    "mc": "mc",
    "compare": "compare",
    "export": "export",
    "sweep": "sweep",
    "report": "report",
}


def _load(module_name: str):
    return importlib.import_module(f"tbsym.commands.{module_name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tbsym",
        description="Random vibration of trains crossing bridges under multi-support earthquakes.",
    )
    parser.add_argument("--version", action="version", version=f"tbsym {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = _load(module_name)
        sub = subparsers.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0
    try:
        return int(args._run(args) or 0)
    except InputError as error:
        print(f"tbsym {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tbsym {args.command}: interrupted", file=sys.stderr)
        return 130


def console_main() -> None:
    """The ``tbsym`` command: :func:`main`, then leave without the interpreter's teardown.

    Why: once a command has written its results, tearing down the interpreter (every module's
    objects, the BLAS thread pools of numpy and scipy) took 0.3–0.6 s of a 10 s ``tbsym run`` or
    ``tbsym mc``. The exit handlers still run and the standard streams are flushed; every file
    the commands write is closed before :func:`main` returns."""
    import atexit
    import os

    code = main()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be told
            pass
    os._exit(code)


if __name__ == "__main__":
    console_main()
