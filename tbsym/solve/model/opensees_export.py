"""An OpenSeesPy script's bridge as an exchange folder, in a child process of its own.

``python -m tbsym.solve.model.opensees_export SCRIPT FOLDER REQUEST`` runs SCRIPT (a Python file
that builds a 3D model with openseespy: nodes, elements, masses, fixities) in a fresh OpenSees
domain, lifts its fixities, forms M and K over every DOF (``GimmeMCK`` integrator, full general
system, ``printA``), reads the DOF map (``nodeDOFs``) and coordinates, and writes the exchange
folder of :mod:`tbsym.solve.model.bridge_folder` at FOLDER. REQUEST is JSON:
``{"deck_line": [tags] | null, "foundations": [tags] | null}``; null takes the script's globals
``deck_line`` and ``foundations``. The fixities of the foundation nodes are their restraints; the
other fixities are ``fixed``. Damping: C if the script defines any (e.g. ``rayleigh``), else none
(the case supplies Rayleigh α, β). Failures are written to FOLDER/error.txt as one line, exit 2.

A child process keeps OpenSees' global domain, its console output and a crashing script away
from tbsym. :func:`load_openseespy` is the import the parent and the tests use to decide whether
openseespy can run here.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import os
import runpy
import sys
import traceback
from pathlib import Path

ERROR_FILE = "error.txt"
# Shared libraries that the openseespylinux wheel ships in its lib/ folder but does not put on
# its search path; preloaded globally they satisfy opensees.so's dependencies.
_BUNDLED_LIBRARIES = ("libquadmath.so.0", "libgfortran.so.4", "libblas.so.3", "liblapack.so.3", "libgomp.so.1")


def load_openseespy():
    """The ``openseespy.opensees`` module; ImportError with the reason if it cannot load here."""
    if importlib.util.find_spec("openseespy") is None:
        raise ImportError("openseespy is not installed (pip install -e '.[opensees]')")
    linux = importlib.util.find_spec("openseespylinux")
    if linux is not None and linux.submodule_search_locations:
        folder = Path(list(linux.submodule_search_locations)[0]) / "lib"
        for name in _BUNDLED_LIBRARIES:
            if (folder / name).is_file():
                ctypes.CDLL(str(folder / name), mode=ctypes.RTLD_GLOBAL)
    try:
        import openseespy.opensees as ops
    except (ImportError, RuntimeError, OSError) as error:
        raise ImportError(f"openseespy is installed but does not load ({error})") from None
    return ops


class _ScriptError(Exception):
    """One line for the user: what is wrong with the script's model."""


def _script_line(script: Path, error: BaseException) -> str:
    frames = [f for f in traceback.extract_tb(error.__traceback__) if Path(f.filename).resolve() == script]
    where = f" (line {frames[-1].lineno})" if frames else ""
    return f"the script failed{where}: {type(error).__name__}: {error}".replace("\n", " ")


def _matrix(ops, m: float, c: float, k: float):
    import numpy as np

    ops.wipeAnalysis()
    ops.system("FullGeneral")
    ops.numberer("Plain")
    ops.constraints("Plain")
    ops.integrator("GimmeMCK", m, c, k)
    ops.algorithm("Linear")
    ops.analysis("Transient")
    # the solve fails on the unrestrained (singular) K; the assembled matrix is what we need
    ops.analyze(1, 0.0)
    n = ops.systemSize()
    return np.array(ops.printA("-ret"), float).reshape(n, n)


def export(script: Path, folder: Path, request: dict) -> None:
    """Run ``script`` and write its bridge as an exchange folder at ``folder`` (module notes)."""
    import numpy as np
    import scipy.sparse as sp

    from tbsym.solve.model.assembled_bridge import DOFS_PER_NODE, AssembledBridge
    from tbsym.solve.model.bridge_folder import write_bridge_folder

    ops = load_openseespy()
    ops.wipe()
    sys.argv = [str(script)]
    try:
        names = runpy.run_path(str(script), init_globals={"__tbsym__": True}, run_name="__main__")
    except SystemExit as error:
        if error.code not in (None, 0):
            raise _ScriptError(f"the script exited with status {error.code!r}") from None
        names = {}
    except Exception as error:  # noqa: BLE001 - the user's script, reported in one line
        raise _ScriptError(_script_line(script, error)) from None
    tags = [int(t) for t in ops.getNodeTags()]
    if not tags:
        raise _ScriptError("the script builds no model: expected openseespy nodes and elements")
    xyz = []
    for tag in tags:
        coordinates = list(ops.nodeCoord(tag))
        if len(coordinates) != 3:
            raise _ScriptError(f"node {tag} has {len(coordinates)} coordinates: expected a 3D model "
                               "(model('basic', '-ndm', 3, '-ndf', 6))")
        xyz.append(coordinates)
    fixities = {}
    for tag in ops.getFixedNodes():
        dofs = [int(d) - 1 for d in ops.getFixedDOFs(tag)]
        fixities[int(tag)] = tuple(sorted(dofs))
        for dof in dofs:  # every DOF free, so that M and K cover the supports too
            ops.remove("sp", tag, dof + 1)
    M, C, K = _matrix(ops, 1.0, 0.0, 0.0), _matrix(ops, 0.0, 1.0, 0.0), _matrix(ops, 0.0, 0.0, 1.0)
    dof_map = np.full((len(tags), DOFS_PER_NODE), -1, int)
    for i, tag in enumerate(tags):
        numbers = list(ops.nodeDOFs(tag))
        if len(numbers) > DOFS_PER_NODE:
            raise _ScriptError(f"node {tag} has {len(numbers)} DOFs: expected at most 6 (ux … rz)")
        dof_map[i, : len(numbers)] = numbers
    ops.wipe()

    index = {tag: i for i, tag in enumerate(tags)}

    def listed(key: str) -> list[int]:
        value = request.get(key)
        if value is None:
            value = names.get(key)
        if value is None:
            raise _ScriptError(f"{key}: not given: expected [bridge] {key} = [node tags] in the case or a "
                               f"global {key} = [...] in the script")
        if not isinstance(value, (list, tuple)) or not all(isinstance(t, int) for t in value):
            raise _ScriptError(f"{key} = {value!r}: expected a list of node tags")
        missing = [t for t in value if t not in index]
        if missing:
            raise _ScriptError(f"{key}: node {missing[0]} does not exist in the model")
        return list(value)

    deck_line, foundation_tags = listed("deck_line"), listed("foundations")
    unfixed = [t for t in foundation_tags if t not in fixities]
    if unfixed:
        raise _ScriptError(f"foundations: node {unfixed[0]} is not fixed: expected fix(...) on every foundation node "
                           "(the ground drives its uy and uz)")
    foundations = tuple((index[t], fixities[t]) for t in foundation_tags)
    fixed = tuple(int(dof_map[index[t], d]) for t, dofs in fixities.items() if t not in foundation_tags for d in dofs)
    bridge = AssembledBridge(
        node_xyz=np.array(xyz, float), dof_map=dof_map, M=sp.csr_matrix(M), K=sp.csr_matrix(K),
        deck_nodes=np.array([index[t] for t in deck_line], int), foundations=foundations,
        damping=sp.csr_matrix(C) if np.any(C) else None, rayleigh=None if np.any(C) else (0.0, 0.0),
        fixed_dofs=fixed, node_tags=np.array(tags, int), source=str(script),
    )
    write_bridge_folder(bridge, folder, "npz")


def main(argv: list[str]) -> int:
    script, folder, request = Path(argv[0]).resolve(), Path(argv[1]), json.loads(argv[2])
    folder.mkdir(parents=True, exist_ok=True)
    try:
        export(script, folder, request)
    except (_ScriptError, ImportError) as error:
        (folder / ERROR_FILE).write_text(str(error), encoding="utf-8")
        return 2
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.exit(main(sys.argv[1:]))
