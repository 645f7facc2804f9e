"""A bridge's mode shapes as files: ``modes.nc`` (data), ``modes.json`` (frequencies), ``modes.png``.

Written by ``tbsym modes --out DIR``, so that a user can see that a bridge (an imported one above
all) is the bridge they meant. The inputs are plain arrays (this layer knows no bridge model):

- ``omega`` (n_modes,) rad/s, ``labels`` (n_modes,) dominant deck motion, ``damping_ratio`` (–);
- ``node_tags`` (n_nodes,), ``node_xyz`` (n_nodes, 3) m, ``deck_tags`` the deck line's node tags;
- ``shapes`` (n_modes, n_nodes, 6): ux, uy, uz (m) and θx, θy, θz (rad) per unit modal
  coordinate (mass-normalised, Φᵀ·M·Φ = I, so per √kg·m), NaN for a DOF a node lacks;
- ``members`` (n, 2) node indices joined by the structure, drawn as straight lines.

The figure shows, per mode, the plan (x–y) and the elevation (x–z, z down) of the undeformed
(grey) and deformed (colour) structure, one scale per mode (the largest translation drawn at
6 % of the deck length); a torsional mode adds the deck's θx along x on the plan.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from tbsym.solve.io.files import staged_directory

DATA_FILE, TABLE_FILE, FIGURE_FILE = "modes.nc", "modes.json", "modes.png"
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
FIGURE_MODES = 6  # modes drawn in modes.png
DRAWN_FRACTION = 0.06  # of the deck length: the largest translation of a mode as drawn


def mode_shape_dataset(omega, labels, damping_ratio, node_tags, node_xyz, deck_tags, shapes, members, source: str):
    """The xarray Dataset written to ``modes.nc`` (module notes for the arrays and units)."""
    import xarray as xr

    omega = np.asarray(omega, float)
    return xr.Dataset(
        {
            "omega": ("mode", omega, {"units": "rad/s", "long_name": "natural circular frequency"}),
            "frequency": ("mode", omega / (2.0 * math.pi), {"units": "Hz"}),
            "damping_ratio": ("mode", np.asarray(damping_ratio, float), {"units": "1"}),
            "direction": ("mode", np.asarray(labels, str)),
            "node_xyz": (("node", "axis"), np.asarray(node_xyz, float), {"units": "m"}),
            "shape": (("mode", "node", "dof"), np.asarray(shapes, float),
                      {"units": "m or rad per unit modal coordinate (kg^0.5 m)",
                       "long_name": "mass-normalised mode shape at the nodes"}),
            "deck_line": ("deck_node", np.asarray(deck_tags, int)),
            "members": (("member", "end"), np.asarray(members, int).reshape(-1, 2),
                        {"long_name": "node indices (along node) joined by the structure"}),
        },
        coords={"mode": np.arange(1, len(omega) + 1), "node": np.asarray(node_tags, int),
                "dof": list(DOF_NAMES), "axis": ["x", "y", "z"]},
        attrs={"tbsym_result_format": "modes/1", "bridge": source,
               "frame": "x forward along the track, y lateral, z down"},
    )


def plot_mode_shapes(dataset, path, count: int = FIGURE_MODES) -> Path:
    """The first ``count`` modes of ``dataset`` (plan and elevation per mode) into the PNG ``path``."""
    from matplotlib.figure import Figure

    count = min(count, dataset.sizes["mode"])
    xyz = dataset["node_xyz"].values
    members = dataset["members"].values
    deck = np.searchsorted(dataset["node"].values, dataset["deck_line"].values, sorter=np.argsort(dataset["node"].values))
    deck = np.argsort(dataset["node"].values)[deck]
    length = float(np.ptp(xyz[deck, 0])) or 1.0
    figure = Figure(figsize=(11.0, 1.9 * count + 0.5), layout="constrained")
    axes = figure.subplots(count, 2, squeeze=False)
    for row in range(count):
        shape = np.nan_to_num(dataset["shape"].values[row])
        largest = np.abs(shape[:, :3]).max()
        scale = DRAWN_FRACTION * length / largest if largest > 0 else 0.0
        moved = xyz + scale * shape[:, :3]
        label = str(dataset["direction"].values[row])
        title = f"mode {int(dataset['mode'].values[row])}: {float(dataset['frequency'].values[row]):.3f} Hz, {label}"
        for axis, (across, name) in zip(axes[row], ((1, "y (m)"), (2, "z (m, down)"))):
            for a, b in members:
                axis.plot(xyz[[a, b], 0], xyz[[a, b], across], color="0.75", linewidth=0.8)
                axis.plot(moved[[a, b], 0], moved[[a, b], across], color="C0", linewidth=1.2)
            axis.plot(moved[deck, 0], moved[deck, across], ".", color="C0", markersize=2)
            axis.set_ylabel(name)
            axis.grid(True, alpha=0.3)
            axis.set_title(f"{title} — {'plan' if across == 1 else 'elevation'}", fontsize=8)
            # the full drawing scale around the structure, so that a component a mode hardly has
            # stays flat instead of being blown up by autoscaling
            margin = 1.15 * DRAWN_FRACTION * length
            low, high = xyz[:, across].min() - margin, xyz[:, across].max() + margin
            axis.set_ylim((high, low) if across == 2 else (low, high))  # z down: down is down
        if label == "torsional":
            twin = axes[row][0].twinx()
            twin.plot(xyz[deck, 0], shape[deck, 3], color="C3", linewidth=1.0, label="deck θx")
            twin.set_ylabel("θx (rad per unit)", color="C3", fontsize=7)
            twin.legend(fontsize=7, loc="upper right")
    for axis in axes[-1]:
        axis.set_xlabel("x (m)")
    figure.suptitle(f"{dataset.attrs.get('bridge', 'bridge')}: first {count} modes "
                    f"(largest translation drawn at {DRAWN_FRACTION:.0%} of the deck length)", fontsize=9)
    path = Path(path)
    figure.savefig(path, format="png", dpi=110)
    return path


def write_mode_shapes(dataset, directory, count: int = FIGURE_MODES) -> Path:
    """``modes.nc``, ``modes.json`` and ``modes.png`` of ``dataset`` into the new or empty
    ``directory``, all or nothing (:func:`tbsym.solve.io.files.staged_directory`)."""
    table = {
        "bridge": dataset.attrs.get("bridge", ""),
        "modes": [{"mode": int(m), "omega": float(w), "hz": float(f), "damping_ratio": float(z), "direction": str(d)}
                  for m, w, f, z, d in zip(dataset["mode"].values, dataset["omega"].values,
                                           dataset["frequency"].values, dataset["damping_ratio"].values,
                                           dataset["direction"].values)],
        "files": {DATA_FILE: "mode shapes at every node (netCDF)", FIGURE_FILE: f"the first {count} modes"},
    }
    with staged_directory(directory, "mode shapes", overwrite=False, field="--out") as folder:
        dataset.to_netcdf(Path(folder) / DATA_FILE, engine="scipy")
        (Path(folder) / TABLE_FILE).write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
        plot_mode_shapes(dataset, Path(folder) / FIGURE_FILE, count)
    return Path(directory)
