"""``tbsym modes --out DIR``: the mode shapes at every node (modes.nc), the table (modes.json) and
the figure (modes.png) — the data checked against the bridge's own M and K."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from tbsym.cli import main
from tbsym.solve.model.bridge import BridgeSpec, build_bridge
from tbsym.solve.model.bridge_folder import write_bridge_folder

TWO_SPANS = '[bridge]\nspans = [32, 32]\ndeck_elements = 16\npier_elements = 3\nn_modes = 8\n'


def _full_vectors(dataset, dof_map):
    """(n_dof, n_modes) global vectors rebuilt from the file's node shapes."""
    shapes = dataset["shape"].values  # (mode, node, dof)
    n_dof = dof_map.max() + 1
    full = np.zeros((n_dof, shapes.shape[0]))
    has = dof_map >= 0
    full[dof_map[has]] = shapes[:, has].T
    return full


def test_modes_out_writes_mass_normalised_shapes_and_a_figure(tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(TWO_SPANS)
    out = tmp_path / "modes"
    assert main(["modes", str(case), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["modes.json", "modes.nc", "modes.png"]
    bridge = build_bridge(BridgeSpec(spans=(32.0, 32.0), deck_elements=16, pier_elements=3, n_modes=8))
    with xr.open_dataset(out / "modes.nc") as dataset:
        dataset.load()
    full = _full_vectors(dataset, np.asarray(bridge.assembled.dof_map))
    # Φᵀ·M·Φ = I and Φᵀ·K·Φ = diag(ω²) with the bridge's own matrices: the file holds true modes
    np.testing.assert_allclose(full.T @ (bridge.M @ full), np.eye(8), atol=1e-9)
    np.testing.assert_allclose(np.diag(full.T @ (bridge.K @ full)), dataset["omega"].values ** 2, rtol=1e-9)
    np.testing.assert_allclose(dataset["frequency"].values * 2 * np.pi, bridge.omega, rtol=1e-12)
    # supports do not move in a mode
    assert np.all(full[bridge.support_dofs] == 0.0)
    # members: 16 deck elements and one pier of 3
    assert dataset.sizes["member"] == 16 + 3
    assert list(dataset["deck_line"].values) == list(range(17))
    table = json.loads((out / "modes.json").read_text())
    assert [m["direction"] for m in table["modes"]] == bridge.mode_labels
    assert (out / "modes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in capsys.readouterr().out


def test_modes_out_of_an_exchange_folder_keeps_its_node_tags(tmp_path, capsys):
    bridge = build_bridge(BridgeSpec(spans=(20.0,), deck_elements=10, n_modes=4))
    tags = np.arange(11) * 10 + 100  # the producer's numbering
    from dataclasses import replace

    write_bridge_folder(replace(bridge.assembled, node_tags=tags, label_mass=None), tmp_path / "span")
    case = tmp_path / "case.toml"
    case.write_text('[bridge]\nmodel = "span"\nn_modes = 4\n')
    assert main(["modes", str(case), "--out", str(tmp_path / "out"), "--json"]) == 0
    with xr.open_dataset(tmp_path / "out" / "modes.nc") as dataset:
        assert list(dataset["node"].values) == list(tags)
        assert list(dataset["deck_line"].values) == list(tags)
        np.testing.assert_allclose(dataset["omega"].values, bridge.omega, rtol=1e-12)


@pytest.mark.parametrize("prepare", ["foreign", "file"])
def test_modes_out_refuses_a_directory_it_may_not_write_before_computing(tmp_path, capsys, prepare):
    out = tmp_path / "out"
    if prepare == "foreign":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    else:
        out.write_text("a file")
    assert main(["modes", "--n", "4", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1
    assert (out / "notes.txt").read_text() == "mine" if prepare == "foreign" else out.read_text() == "a file"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
