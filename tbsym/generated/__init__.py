"""Checked-in generated artefacts (CasADi Functions) and their manifest.

Do not edit the ``*.casadi`` files or ``manifest.json``: ``tbsym derive`` writes them from
``tbsym/derive`` and ``tbsym derive --check`` proves they are current. This module only loads
them (CasADi, no SymPy), once per process.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import casadi

DIRECTORY = Path(__file__).resolve().parent


@cache
def manifest() -> dict:
    """The manifest written by ``tbsym derive`` (versions, source hash, function signatures)."""
    return json.loads((DIRECTORY / "manifest.json").read_text())


@cache
def load(name: str) -> casadi.Function:
    """The generated CasADi Function ``name`` (e.g. ``"vehicle27_free_mck"``, see
    :func:`tbsym.vehicle_schema.generated_name`)."""
    entry = manifest()["functions"].get(name)
    if entry is None:
        raise KeyError(f"no generated function {name!r}; have {sorted(manifest()['functions'])}")
    return casadi.Function.load(str(DIRECTORY / entry["file"]))
