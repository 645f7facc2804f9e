"""Bridges from outside tbsym: an exchange folder or an OpenSeesPy script, named by a case.

``[bridge]`` of a case file takes one of three forms (docs/bridges.md):

- the parametric keys of :class:`~tbsym.solve.model.bridge.BridgeSpec` (the built-in bridge);
- ``model = "folder"``: an exchange folder (:mod:`tbsym.solve.model.bridge_folder`) written by
  any FE program;
- ``opensees = "script.py"``: an openseespy script, run in a child process
  (:mod:`tbsym.solve.model.opensees_export`), with ``deck_line`` and ``foundations`` (node tags)
  in the case or as globals of the script.

Both imported forms take ``n_modes`` (default 60) and ``rayleigh_alpha`` (1/s) with
``rayleigh_beta`` (s): given, C = α·M + β·K replaces the model's damping; absent, a folder keeps
its own damping and a script its C (from OpenSees ``rayleigh``), else the paper's α and β.
Paths are relative to the case file's folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass, fields, replace
from pathlib import Path

from tbsym.solve.model.assembled_bridge import AssembledBridge
from tbsym.solve.model.bridge import BridgeSpec
from tbsym.solve.model.bridge_folder import DESCRIPTION, read_bridge_folder
from tbsym.solve.model.fe_bridge import FEBridge
from tbsym.validation import Errors, InputError, check_table

IMPORT_KEYS = ("model", "opensees", "deck_line", "foundations", "n_modes", "rayleigh_alpha", "rayleigh_beta")
OPENSEES_TIMEOUT = 600.0  # s, for one script run
# (spec, file modification time) -> AssembledBridge: a case is validated, then built, often twice
_CACHE: dict = {}


@dataclass(frozen=True)
class ImportedBridgeSpec:
    """A ``[bridge]`` table naming an exchange folder (``model``) or an openseespy script
    (``opensees``), as absolute paths (module notes)."""

    model: str = ""
    opensees: str = ""
    deck_line: tuple[int, ...] | None = None  # node tags, opensees only (None: the script's)
    foundations: tuple[int, ...] | None = None
    n_modes: int = 60
    rayleigh_alpha: float | None = None  # 1/s
    rayleigh_beta: float | None = None  # s

    @property
    def path(self) -> Path:
        return Path(self.model or self.opensees)

    @property
    def rayleigh(self) -> tuple[float, float] | None:
        return None if self.rayleigh_alpha is None else (self.rayleigh_alpha, self.rayleigh_beta)

    def assembled(self) -> AssembledBridge:
        """The imported :class:`AssembledBridge` (cached per file version)."""
        watched = self.path / DESCRIPTION if self.model else self.path
        try:
            key = (self, watched.stat().st_mtime_ns)
        except OSError:
            key = None
        if key is not None and key in _CACHE:
            return _CACHE[key]
        if self.model:
            bridge = read_bridge_folder(self.path, self.rayleigh)
        else:
            bridge = assemble_opensees(self.path, self.deck_line, self.foundations, self.rayleigh)
        if key is not None:
            _CACHE[key] = bridge
        return bridge

    # the sizes the case file needs before any modes are computed
    @property
    def length(self) -> float:
        """Deck length L (m)."""
        return self.assembled().length

    @property
    def foundation_x(self):
        """Foundation positions along the track (m), ascending."""
        return self.assembled().foundation_x

    @property
    def n_free(self) -> int:
        return self.assembled().n_free

    @property
    def n_piers(self) -> int:
        """Foundations off the deck line (the piers of ``pierN.…`` outputs)."""
        bridge = self.assembled()
        deck = set(int(n) for n in bridge.deck_nodes)
        return sum(node not in deck for node, _ in bridge.foundations)

    n_bearings = 0  # an imported bridge's bearings are elements like any other

    def build(self) -> FEBridge:
        """Partition, modes and support response of the imported bridge."""
        bridge = FEBridge(self.assembled(), self.n_modes)
        bridge.spec = self
        return bridge

    def to_table(self) -> dict:
        """The ``[bridge]`` table of this spec (absolute paths, unset keys left out)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) not in ("", None)}


def assemble_opensees(script: Path, deck_line, foundations, rayleigh) -> AssembledBridge:
    """Run the openseespy ``script`` in a child process and read back its exchange folder; the
    paper's Rayleigh α, β unless ``rayleigh`` or the script's own damping. InputError naming the
    script for every failure."""
    from tbsym.solve.model.opensees_export import ERROR_FILE

    request = json.dumps({"deck_line": None if deck_line is None else list(deck_line),
                          "foundations": None if foundations is None else list(foundations)})
    with tempfile.TemporaryDirectory(prefix="tbsym-opensees-") as folder:
        environment = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
        try:
            done = subprocess.run(
                [sys.executable, "-m", "tbsym.solve.model.opensees_export", str(script), folder, request],
                cwd=script.parent, capture_output=True, text=True, timeout=OPENSEES_TIMEOUT, env=environment)
        except subprocess.TimeoutExpired:
            raise InputError(f"{script}: the script ran longer than {OPENSEES_TIMEOUT:g} s") from None
        error_file = Path(folder) / ERROR_FILE
        if error_file.is_file():
            raise InputError(f"{script}: {error_file.read_text(encoding='utf-8').strip()}")
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise InputError(f"{script}: the OpenSees run failed (exit {done.returncode}): {last}")
        try:
            bridge = read_bridge_folder(folder, rayleigh)
        except InputError as error:  # the script's model, not the temporary folder, is the user's
            raise InputError(str(error).replace(str(Path(folder) / DESCRIPTION), str(script))) from None
    if rayleigh is None and bridge.damping is None:
        paper = BridgeSpec.paper()
        bridge = replace(bridge, rayleigh=(paper.rayleigh_alpha, paper.rayleigh_beta))
    return replace(bridge, source=str(script))


def _tags(value, path: str, errors: Errors):
    if not isinstance(value, list) or not value or not all(isinstance(t, int) and not isinstance(t, bool)
                                                          for t in value):
        errors.add(f"{path} = {value!r}: expected a non-empty list of node tags (integers)")
        return None
    return tuple(value)


def imported_spec_from_dict(d: dict, where: str = "bridge", base_dir=None) -> ImportedBridgeSpec:
    """The :class:`ImportedBridgeSpec` of a ``[bridge]`` table with ``model`` or ``opensees``;
    one InputError naming every bad field, then the imported model's own first problem."""
    errors = Errors()
    errors.keys(d, IMPORT_KEYS, where)
    kinds = [k for k in ("model", "opensees") if k in d]
    values: dict = {}
    if len(kinds) == 2:
        errors.add(f"{where}: give model (an exchange folder) or opensees (a script), not both")
    kind = kinds[0]
    raw = d[kind]
    if not isinstance(raw, str) or not raw:
        errors.add(f"{where}.{kind} = {raw!r}: expected a path")
    else:
        path = Path(raw) if base_dir is None else Path(base_dir) / raw
        path = path.resolve()
        exists = path.is_dir() if kind == "model" else path.is_file()
        if not exists:
            what = "an exchange folder" if kind == "model" else "an openseespy script file"
            errors.add(f"{where}.{kind} = {raw!r}: {path} does not exist: expected {what}")
        values[kind] = str(path)
    for key in ("deck_line", "foundations"):
        if key in d:
            if kind != "opensees":
                errors.add(f"{where}.{key}: only with opensees (an exchange folder names its own)")
            else:
                values[key] = _tags(d[key], f"{where}.{key}", errors)
    values["n_modes"] = errors.integer(d, "n_modes", where, 60, 1)
    given = [k for k in ("rayleigh_alpha", "rayleigh_beta") if k in d]
    if len(given) == 1:
        errors.add(f"{where}.{given[0]}: give rayleigh_alpha (1/s) and rayleigh_beta (s) together")
    elif given:
        alpha = errors.number(d, "rayleigh_alpha", where, 0.0, minimum=0.0)
        beta = errors.number(d, "rayleigh_beta", where, 0.0, minimum=0.0)
        if alpha == 0.0 and beta == 0.0:
            errors.add(f"{where}.rayleigh_alpha = 0, {where}.rayleigh_beta = 0: expected a damped bridge, "
                       "α ≥ 0 (1/s) and β ≥ 0 (s) not both 0")
        values.update(rayleigh_alpha=alpha, rayleigh_beta=beta)
    errors.raise_if_any()
    spec = ImportedBridgeSpec(**values)
    n_free = spec.n_free  # reads (and checks) the imported model
    if spec.n_modes > n_free:
        raise InputError(f"{where}.n_modes = {spec.n_modes}: expected at most {n_free}, the number of free DOFs "
                         f"of {spec.path.name}")
    return spec


def bridge_spec_from_dict(d: dict, where: str = "bridge", base_dir=None):
    """The spec of a case's ``[bridge]`` table: :class:`ImportedBridgeSpec` when it names
    ``model`` or ``opensees``, else :meth:`BridgeSpec.from_dict` (the built-in bridge)."""
    check_table(d, where)
    if "model" in d or "opensees" in d:
        return imported_spec_from_dict(d, where, base_dir)
    return BridgeSpec.from_dict(d, where)
