"""The bridge exchange folder: an assembled FE bridge as files any FE program can write.

A folder holds ``bridge.json`` and the matrices it names (docs/bridges.md)::

    {
      "format": "tbsym-bridge", "version": 1,
      "nodes": [{"tag": 1, "xyz": [0.0, 0.0, 0.0], "dofs": [0, 1, 2, 3, 4, 5]}, ...],
      "deck_line": [1, 2, ...],
      "foundations": [{"node": 1, "restrained": ["ux", "uy", "uz", "rx"]}, ...],
      "fixed": [{"node": 7, "dofs": ["ry"]}],                       (optional)
      "mass": "M.mtx", "stiffness": "K.mtx",
      "damping": "C.mtx"  or  {"rayleigh_alpha": 0.0108, "rayleigh_beta": 0.001583},
      "deck_rigidity": [[EI_lateral, EI_vertical], ...]              (optional, N·m²)
    }

SI units and the project's frame (x forward along the track, y lateral, z down): coordinates in
m; a node's ``dofs`` are the global row numbers (0-based) of its ux, uy, uz, θx, θy, θz, −1 for a
DOF the node lacks; M (kg …), K (N/m …) and C (N·s/m …) are square over every DOF, supports
included, as Matrix Market (``.mtx``) or SciPy sparse NPZ (``.npz``) files. ``deck_line``: the
node tags along the track, ascending x. ``foundations``: the nodes the ground drives (uy and uz
restrained, with any other restraints of that node). ``fixed``: other DOFs held at zero.
``deck_rigidity``: E·I of each deck element (consecutive deck-line nodes), for the deck bending
moment and shear outputs.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse as sp

from tbsym.solve.model.assembled_bridge import DOF_NAMES, DOFS_PER_NODE, AssembledBridge, check_assembled
from tbsym.validation import InputError

DESCRIPTION = "bridge.json"
FORMAT = "tbsym-bridge"
VERSION = 1
MATRIX_SUFFIXES = (".mtx", ".npz")
_KEYS = ("format", "version", "nodes", "deck_line", "foundations", "fixed", "mass", "stiffness", "damping",
         "deck_rigidity")


def _fail(where, message: str):
    raise InputError(f"{where}: {message}")


def _write_matrix(matrix, path: Path) -> None:
    if path.suffix == ".npz":
        sp.save_npz(path, sp.csr_matrix(matrix))
    else:
        # 17 significant digits: the doubles come back bit for bit
        scipy.io.mmwrite(str(path), sp.coo_matrix(matrix), precision=17)


def _json_text(description: dict) -> str:
    """JSON with one line per node, foundation and fixity (readable and diff-able)."""
    lines = []
    for key, value in description.items():
        if isinstance(value, list) and value and isinstance(value[0], dict):
            items = ",\n".join(f"  {json.dumps(item)}" for item in value)
            lines.append(f" {json.dumps(key)}: [\n{items}\n ]")
        else:
            lines.append(f" {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def write_bridge_folder(bridge: AssembledBridge, folder, matrix_format: str = "mtx") -> Path:
    """Write ``bridge`` as an exchange folder (module notes) at ``folder``, created if absent;
    ``matrix_format`` "mtx" (Matrix Market) or "npz". Returns the path of ``bridge.json``."""
    if matrix_format not in ("mtx", "npz"):
        raise ValueError(f"matrix_format = {matrix_format!r}: expected 'mtx' or 'npz'")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tags = [int(t) for t in bridge.tags]
    description = {
        "format": FORMAT, "version": VERSION,
        "nodes": [{"tag": tag, "xyz": [float(c) for c in xyz], "dofs": [int(d) for d in dofs]}
                  for tag, xyz, dofs in zip(tags, bridge.node_xyz, bridge.dof_map)],
        "deck_line": [tags[n] for n in bridge.deck_nodes],
        "foundations": [{"node": tags[node], "restrained": [DOF_NAMES[d] for d in sorted(dofs)]}
                        for node, dofs in bridge.foundations],
    }
    fixed = np.asarray(bridge.fixed_dofs, int)
    if len(fixed):
        node_of = {int(d): (n, j) for n, row in enumerate(bridge.dof_map) for j, d in enumerate(row) if d >= 0}
        by_node: dict[int, list[str]] = {}
        for dof in fixed:
            n, j = node_of[int(dof)]
            by_node.setdefault(tags[n], []).append(DOF_NAMES[j])
        description["fixed"] = [{"node": tag, "dofs": names} for tag, names in by_node.items()]
    for key, matrix in (("mass", bridge.M), ("stiffness", bridge.K)):
        name = f"{'M' if key == 'mass' else 'K'}.{matrix_format}"
        _write_matrix(matrix, folder / name)
        description[key] = name
    if bridge.damping is not None:
        _write_matrix(bridge.damping, folder / f"C.{matrix_format}")
        description["damping"] = f"C.{matrix_format}"
    else:
        alpha, beta = bridge.rayleigh
        description["damping"] = {"rayleigh_alpha": float(alpha), "rayleigh_beta": float(beta)}
    if bridge.deck_rigidity is not None:
        description["deck_rigidity"] = [[float(a), float(b)] for a, b in np.asarray(bridge.deck_rigidity)]
    path = folder / DESCRIPTION
    path.write_text(_json_text(description), encoding="utf-8")
    return path


def _read_matrix(folder: Path, description_path: Path, key: str, name) -> sp.csr_matrix:
    if not isinstance(name, str) or Path(name).suffix not in MATRIX_SUFFIXES:
        _fail(description_path, f"{key} = {name!r}: expected a file name ending in .mtx or .npz")
    path = folder / name
    if not path.is_file():
        _fail(path, f"{key}: file not found (named by {description_path.name})")
    try:
        matrix = sp.load_npz(path) if path.suffix == ".npz" else scipy.io.mmread(str(path))
    except Exception as error:  # noqa: BLE001 - any unreadable file is the user's to fix
        _fail(path, f"{key}: not a readable {'NPZ' if path.suffix == '.npz' else 'Matrix Market'} matrix "
                    f"({type(error).__name__}: {error})".replace("\n", " "))
    matrix = sp.csr_matrix(matrix, dtype=float)
    if matrix.shape[0] != matrix.shape[1]:
        _fail(path, f"{key} is {matrix.shape[0]} × {matrix.shape[1]}: expected a square matrix")
    return matrix


def _dof_names(value, where, item: str) -> tuple[int, ...]:
    if not isinstance(value, list) or not value or any(v not in DOF_NAMES for v in value):
        _fail(where, f"{item} = {value!r}: expected a non-empty list of {', '.join(DOF_NAMES)}")
    return tuple(sorted({DOF_NAMES.index(v) for v in value}))


def read_bridge_folder(folder, rayleigh_override: tuple[float, float] | None = None) -> AssembledBridge:
    """The :class:`AssembledBridge` of an exchange folder (module notes); one InputError line
    naming the file and the item for anything missing or inconsistent. ``rayleigh_override`` (α 1/s,
    β s), when given, replaces the folder's damping by C = α·M + β·K."""
    folder = Path(folder)
    path = folder / DESCRIPTION if folder.is_dir() else folder
    folder = path.parent
    if not path.is_file():
        _fail(folder, f"bridge model: no {DESCRIPTION} here: expected an exchange folder (docs/bridges.md)")
    try:
        description = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        _fail(path, f"not readable JSON ({error})")
    if not isinstance(description, dict):
        _fail(path, "expected a JSON object")
    unknown = sorted(set(description) - set(_KEYS))
    if unknown:
        _fail(path, f"{unknown[0]}: unknown key: expected one of {', '.join(_KEYS)}")
    if description.get("format") != FORMAT or description.get("version") != VERSION:
        _fail(path, f"format = {description.get('format')!r}, version = {description.get('version')!r}: "
                    f"expected {FORMAT!r}, {VERSION}")
    nodes = description.get("nodes")
    if not isinstance(nodes, list) or not nodes:
        _fail(path, f"nodes = {nodes!r}: expected a non-empty list of {{tag, xyz, dofs}}")
    tags, xyz, dof_map = [], [], []
    for i, node in enumerate(nodes):
        if (not isinstance(node, dict) or set(node) != {"tag", "xyz", "dofs"} or not isinstance(node["tag"], int)
                or not isinstance(node["xyz"], list) or len(node["xyz"]) != 3
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in node["xyz"])
                or not isinstance(node["dofs"], list) or len(node["dofs"]) != DOFS_PER_NODE
                or not all(isinstance(d, int) and not isinstance(d, bool) for d in node["dofs"])):
            _fail(path, f"nodes[{i}] = {node!r}: expected {{\"tag\": int, \"xyz\": [x, y, z] (m), "
                        "\"dofs\": six global DOF numbers (−1 for none)}")
        tags.append(node["tag"])
        xyz.append(node["xyz"])
        dof_map.append(node["dofs"])
    index = {tag: i for i, tag in enumerate(tags)}
    if len(index) != len(tags):
        _fail(path, "nodes: a node tag appears twice: expected unique tags")

    def node_index(tag, item: str) -> int:
        if tag not in index:
            _fail(path, f"{item} = {tag!r}: no such node tag")
        return index[tag]

    deck_line = description.get("deck_line")
    if not isinstance(deck_line, list):
        _fail(path, f"deck_line = {deck_line!r}: expected the list of node tags along the track")
    deck_nodes = np.array([node_index(tag, f"deck_line[{i}]") for i, tag in enumerate(deck_line)], int)
    foundations = []
    for i, entry in enumerate(description.get("foundations") or []):
        if not isinstance(entry, dict) or set(entry) != {"node", "restrained"}:
            _fail(path, f"foundations[{i}] = {entry!r}: expected {{\"node\": tag, \"restrained\": [\"uy\", \"uz\", …]}}")
        foundations.append((node_index(entry["node"], f"foundations[{i}].node"),
                            _dof_names(entry["restrained"], path, f"foundations[{i}].restrained")))
    dof_map = np.array(dof_map, int)
    fixed = []
    for i, entry in enumerate(description.get("fixed", [])):
        if not isinstance(entry, dict) or set(entry) != {"node", "dofs"}:
            _fail(path, f"fixed[{i}] = {entry!r}: expected {{\"node\": tag, \"dofs\": [\"ry\", …]}}")
        n = node_index(entry["node"], f"fixed[{i}].node")
        fixed += [int(dof_map[n, j]) for j in _dof_names(entry["dofs"], path, f"fixed[{i}].dofs")]
    M = _read_matrix(folder, path, "mass", description.get("mass"))
    K = _read_matrix(folder, path, "stiffness", description.get("stiffness"))
    damping, rayleigh = description.get("damping"), None
    if isinstance(damping, dict):
        if set(damping) != {"rayleigh_alpha", "rayleigh_beta"} or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0 for v in damping.values()):
            _fail(path, f"damping = {damping!r}: expected {{\"rayleigh_alpha\": α ≥ 0 (1/s), "
                        "\"rayleigh_beta\": β ≥ 0 (s)}} or a matrix file name")
        rayleigh, damping = (float(damping["rayleigh_alpha"]), float(damping["rayleigh_beta"])), None
    elif damping is not None:
        damping = _read_matrix(folder, path, "damping", damping)
    if rayleigh_override is not None:
        rayleigh, damping = rayleigh_override, None
    rigidity = description.get("deck_rigidity")
    if rigidity is not None:
        try:
            rigidity = np.array(rigidity, float)
        except (TypeError, ValueError):
            _fail(path, f"deck_rigidity = {str(rigidity)[:60]}…: expected [[EI lateral, EI vertical] (N·m²), …] per "
                        "deck element")
    return check_assembled(AssembledBridge(
        node_xyz=np.array(xyz, float), dof_map=dof_map, M=M, K=K, deck_nodes=deck_nodes,
        foundations=tuple(foundations), rayleigh=rayleigh, damping=damping, fixed_dofs=tuple(fixed),
        node_tags=np.array(tags, int), deck_rigidity=rigidity, source=str(path),
    ))
