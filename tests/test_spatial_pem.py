"""Spatially varying ground motion through the train–bridge PEM (issue 9, first part)."""

from __future__ import annotations

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.methods.runner import run_pem_case

EARTHQUAKE_ONLY = {"excitation__sources": ["earthquake"]}


@pytest.fixture(scope="module")
def earthquake_case(small_case):
    """``earthquake_case(**table)``: the small PEM case (tests/conftest.py), earthquake only, wave
    passage at 500 m/s plus ``table`` in [excitation.earthquake]."""
    def build(**table):
        return small_case(**EARTHQUAKE_ONLY, excitation__earthquake={"apparent_velocity": 500.0, **table})
    return build


@pytest.mark.slow
def test_full_coherence_reproduces_wave_passage(earthquake_case):
    """The 2N × 2N decomposition of a fully coherent input equals the 2 × 2 wave-passage path."""
    plain = run_pem_case(earthquake_case())
    full = run_pem_case(earthquake_case(coherency="wave_passage"))
    assert full.attrs["earthquake_input"].startswith("spatially varying")
    assert full.attrs["n_columns"] == plain.attrs["n_columns"]  # rank 2 at every ω: two columns
    np.testing.assert_allclose(full.variance, plain.variance, rtol=1e-8, atol=1e-12 * plain.variance.max())


def test_incoherence_needs_more_pseudo_excitations_and_changes_the_response(earthquake_case):
    plain = run_pem_case(earthquake_case())
    incoherent = run_pem_case(earthquake_case(coherency={"model": "luco_wong", "alpha": 5e-4}))
    assert incoherent.attrs["n_columns"] > 2 * plain.attrs["n_columns"]
    bridge = [i for i, name in enumerate(plain.outputs) if name.startswith("bridge_midpoint")]
    change = np.abs(np.sqrt(incoherent.variance[0, bridge]).max(axis=1) / np.sqrt(plain.variance[0, bridge]).max(axis=1) - 1)
    assert change.max() > 0.02


@pytest.mark.slow
def test_truncation_error_shrinks_with_the_tolerance(earthquake_case):
    """Fewer pseudo excitations at a looser truncation; the SD error against a near-complete
    decomposition shrinks with the tolerance and is below 0.5 % of each output's peak at 1e-4."""
    table = {"coherency": {"model": "luco_wong", "alpha": 5e-4}}
    tight = run_pem_case(earthquake_case(**table, truncation=1e-8))
    scale = np.sqrt(tight.variance).max(axis=2)
    errors, columns = [], []
    for tolerance in (1e-2, 1e-4):
        loose = run_pem_case(earthquake_case(**table, truncation=tolerance))
        columns.append(loose.attrs["n_columns"])
        errors.append((np.abs(np.sqrt(loose.variance) - np.sqrt(tight.variance)).max(axis=2) / scale).max())
    assert columns[0] < columns[1] < tight.attrs["n_columns"]
    assert errors[1] < errors[0] and errors[1] < 0.005


def test_bad_spatial_input_is_named(earthquake_case):
    with pytest.raises(InputError, match="excitation.earthquake.coherency"):
        earthquake_case(coherency="telepathy")
    with pytest.raises(InputError, match="truncation"):
        earthquake_case(coherency="wave_passage", truncation=1.5)
