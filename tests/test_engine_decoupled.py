"""The engine's product over uncoupled parts (tbsym.solve.engine.decoupled_step) against the dense
product it replaces: the same numbers up to rounding, on systems whose parts couple and uncouple
in time as vehicles crossing a bridge do, and on the train–bridge PEM with every source and
output kind."""

from __future__ import annotations

import numpy as np
import pytest

from tbsym.solve.engine.decoupled_step import MAX_SPOKE_SIZE, BlockFormer, DecoupledStep, hub_of
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import CallbackSystem, OutputMatrices
from tbsym.solve.methods.analysis import pem
from tbsym.solve.methods.runner import build_model, frequency_grids, psd_times, time_axis

N_PARTS, PART, BRIDGE = 4, 9, 6  # "vehicles" of 9 DOFs on a "bridge" of 6


def _spd(rng, n, scale):
    a = rng.standard_normal((n, n))
    return scale * (a @ a.T / n + np.eye(n))


def crossing_system(rng, ncols: int, complex_loads: bool = True):
    """Parts that couple to the bridge one after another while 'on' it (through M, C and K), with
    loads on every DOF; up to three at a time, so that the bridge becomes their hub."""
    n = N_PARTS * PART + BRIDGE
    M0, C0, K0 = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for i in range(N_PARTS):
        s = slice(i * PART, (i + 1) * PART)
        M0[s, s], C0[s, s], K0[s, s] = _spd(rng, PART, 1.0), _spd(rng, PART, 0.05), _spd(rng, PART, 40.0)
    b = slice(N_PARTS * PART, n)
    M0[b, b], C0[b, b], K0[b, b] = _spd(rng, BRIDGE, 1.0), _spd(rng, BRIDGE, 0.02), _spd(rng, BRIDGE, 60.0)
    coupling = [rng.standard_normal((PART, BRIDGE)) for _ in range(N_PARTS)]
    windows = [(0.15 * i, 0.15 * i + 0.35) for i in range(N_PARTS)]  # part i on the bridge then
    amplitude = rng.standard_normal((n, ncols)) + (1j * rng.standard_normal((n, ncols)) if complex_loads else 0.0)
    omega = rng.uniform(1.0, 20.0, ncols)

    def matrices(t):
        M, C, K = M0.copy(), C0.copy(), K0.copy()
        for i, (on, off) in enumerate(windows):
            if on <= t < off:
                s = slice(i * PART, (i + 1) * PART)
                k = 5.0 * (1.0 + np.sin(7.0 * t)) * coupling[i]
                K[s, b] -= k
                K[b, s] -= k.T
                K[b, b] += 0.1 * k.T @ k
                C[s, b] -= 0.01 * k
                C[b, s] -= 0.01 * k.T
                M[s, b] += 0.02 * coupling[i]  # the mass couples too (a hub's accelerations read by its parts)
                M[b, s] += 0.02 * coupling[i].T
        return M, C, K

    def loads(t):
        return amplitude * np.exp(1j * omega * t) if complex_loads else amplitude * np.cos(omega * t)

    return CallbackSystem(matrices, loads, n_dof=n), n


def output_rows(rng, n):
    """Rows reading part 0 (off the bridge at the end), the bridge, part 3, and two loads."""
    rows = np.zeros((3, 4, n))
    rows[2, 0, 0] = 1.0                                   # acceleration of part 0
    rows[0, 1, N_PARTS * PART:] = rng.standard_normal(BRIDGE)  # a bridge displacement
    rows[1, 2, 3 * PART:4 * PART] = rng.standard_normal(PART)  # a velocity of part 3
    load_rows = np.zeros((4, n))
    load_rows[3, PART + 2] = 1.0                          # a load of part 1 fed through
    load_rows[3, N_PARTS * PART + 1] = 0.5                # and one of the bridge
    return OutputMatrices(u_rows=rows[0], v_rows=rows[1], a_rows=rows[2], load_rows=load_rows)


def run(system, t, outputs, structure, precision):
    history = []
    result = newmark(system, t, outputs=outputs, structure=structure, precision=precision,
                     observe_outputs=lambda step, _t, y: history.append(np.array(y, dtype=np.complex128)))
    return result, np.array(history)


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-10), ("single", 1e-6)])
def test_decoupled_product_equals_the_dense_one_while_parts_couple_and_uncouple(precision, tolerance):
    rng = np.random.default_rng(3)
    system, n = crossing_system(rng, ncols=7)
    t = np.linspace(0.0, 1.0, 401)
    outputs = output_rows(rng, n)
    dense, y_dense = run(system, t, outputs, "dense", precision)
    fast, y_fast = run(system, t, outputs, "auto", precision)
    assert fast.n_factorisations == dense.n_factorisations
    for name in ("u", "v", "a"):
        reference = getattr(dense, name)
        assert np.max(np.abs(getattr(fast, name) - reference)) <= tolerance * np.max(np.abs(reference))
    # every output at every step, each against its own scale
    scale = np.max(np.abs(y_dense), axis=(0, 2), keepdims=True)
    assert np.max(np.abs(y_fast - y_dense) / scale) <= tolerance


def test_the_layout_batches_the_parts_off_the_bridge_and_makes_the_bridge_their_hub():
    rng = np.random.default_rng(4)
    system, n = crossing_system(rng, ncols=3, complex_loads=False)
    bridge = set(range(N_PARTS * PART, n))
    former = BlockFormer(n, 0, 0.01, 0.5, 0.25, np.float64)

    def layout(t):  # (spokes, their size, attached spokes, hub DOFs) and the hub's DOFs
        blocks = former.form(*system.matrices(t), None, t)
        return blocks.shape, set(blocks.order[blocks.count * blocks.size:])

    # part 0 on the bridge, parts 1–3 off: the small coupled group is all hub
    assert layout(0.05) == ((3, PART, 0, PART + BRIDGE), set(range(PART)) | bridge)
    assert layout(0.2)[0] == (2, PART, 0, 2 * PART + BRIDGE)  # parts 0 and 1 on
    # parts 0–2 on: more than MAX_SPOKE_SIZE coupled, cut by the bridge into parts
    shape, hub = layout(0.32)
    assert (shape, hub) == ((N_PARTS, PART, 3, BRIDGE), bridge)
    assert MAX_SPOKE_SIZE < 3 * PART + BRIDGE
    assert layout(2.0) == ((N_PARTS, PART, 0, BRIDGE), bridge)  # all off


def test_the_hub_is_the_fewest_most_connected_dofs_that_cut_the_rest_small():
    # a star of 6 chains of 9 DOFs around 2 hub DOFs joined to each other: the 2 DOFs
    chains, length = 6, 9
    n = 2 + chains * length
    pattern = np.eye(n, dtype=bool)
    pattern[0, 1] = pattern[1, 0] = True
    for c in range(chains):
        first = 2 + length * c
        links = [(first + j, first + j + 1) for j in range(length - 1)] + [(0, first), (1, first + length - 1)]
        for a, b in links:
            pattern[a, b] = pattern[b, a] = True
    assert hub_of(pattern, np.arange(n)).tolist() == [0, 1]
    # a band (a beam's pattern) leaves pieces of a DOF or two: too small to batch, all hub
    band = np.where(np.abs(np.subtract.outer(np.arange(80), np.arange(80))) <= 2, -1.0, 0.0) + 6.0 * np.eye(80)
    blocks = BlockFormer(80, 0, 0.01, 0.5, 0.25, np.float64).form(np.eye(80), 0.01 * band, band, None, 0.0)
    assert blocks.shape == (0, 0, 0, 80)


def test_a_step_moves_its_state_to_the_order_of_new_blocks():
    rng = np.random.default_rng(5)
    system, n = crossing_system(rng, ncols=3, complex_loads=False)
    former = BlockFormer(n, 0, 0.01, 0.5, 0.25, np.float64)
    X0 = rng.standard_normal((3 * n, 3))
    state = DecoupledStep(X0, n, 0, 0.01, 0.5, 0.25)
    state.use(former.form(*system.matrices(0.05), None, 0.05))
    before = state.displacement_predictor()
    state.use(former.form(*system.matrices(0.2), None, 0.2))
    assert not np.array_equal(state.order, np.arange(n))
    np.testing.assert_array_equal(state.displacement_predictor(), before)
    np.testing.assert_array_equal(state.displacement_predictor(), X0[2 * n:])


def test_parts_are_the_runs_of_dofs_that_no_coupling_joins():
    # a "vehicle" of two interleaved uncoupled motions (DOFs 0, 2, 4 and 1, 3) is one part; the
    # largest component (5, 6, 8, 9), which spans DOF 7, comes first; the lone DOF 7 is a part of one
    from tbsym.solve.engine.decoupled_step import uncoupled_parts

    n = 10
    K = np.eye(n)
    for a, b in ((0, 2), (2, 4), (1, 3), (5, 6), (6, 9), (9, 8)):
        K[a, b] = K[b, a] = 1.0
    parts = uncoupled_parts(np.eye(n), np.zeros((n, n)), K)
    assert [p.tolist() for p in parts] == [[5, 6, 8, 9], [0, 1, 2, 3, 4], [7]]


def test_a_real_column_run_and_a_permuted_state_give_back_the_original_order():
    rng = np.random.default_rng(5)
    system, n = crossing_system(rng, ncols=5, complex_loads=False)
    t = np.linspace(0.0, 0.8, 201)
    dense = newmark(system, t, structure="dense")
    fast = newmark(system, t, structure="auto")
    assert np.max(np.abs(fast.u - dense.u)) <= 1e-10 * np.max(np.abs(dense.u))


# -- the train–bridge PEM: every source, every kind of output ---------------------------------

OUTPUT_KINDS = [
    "locomotive.lateral_acceleration",           # a vehicle coordinate
    "vehicle2.vertical_displacement",            # a vehicle off the bridge at first
    "bridge_midpoint.vertical_displacement",     # modal deck + quasi-static field
    "bridge_midpoint.lateral_acceleration",
    "bridge_midpoint.relative_lateral_displacement",  # deck minus the ground
    "bridge_midpoint.vertical_moment",           # deck section force
    "pier1.base_shear_lateral",                  # member force
    "vehicle1.w11L.vertical_force",              # a wheel–rail force (rows follow the contact)
]


# In single precision each run carries its own float32 rounding, about 1e-6 of the peaks against a
# double-precision run on this case (the dense product: 0.8e-6 in the variances, 1.6e-6 in the
# gravity mean); the two products round differently, so they agree to twice that.
@pytest.mark.parametrize("precision, tolerance", [("double", 1e-10), ("single", 2e-6)])
@pytest.mark.parametrize("sources", [["earthquake"], ["irregularity"]])
def test_pem_fast_path_equals_the_dense_reference_for_every_output_kind(small_case, sources, precision, tolerance):
    runs = train_bridge_pem_runs(small_case, sources, precision, {"dense": {"structure": "dense"},
                                                                 "auto": {"structure": "auto"}})
    assert_same_pem(runs["auto"], runs["dense"], tolerance)


def train_bridge_pem_runs(small_case, sources, precision: str, variants: dict) -> dict:
    """The small train–bridge PEM case of these tests (every output kind) run once per variant
    (name -> keywords of :func:`pem`)."""
    case = small_case("pem", analysis__precision=precision, analysis__duration=1.2,
                      train__vehicles=["locomotive", "coach", "coach"], train__lead_in=25.0,
                      excitation__sources=sources, outputs__names=OUTPUT_KINDS, assessment__enabled=False)
    model = build_model(case)
    grids = list(frequency_grids(model).values())
    t = time_axis(model, max(g.omega[-1] for g in grids))
    return {name: pem(model.system, model.sources, grids, model.outputs, t, psd_times(case, t),
                      precision=precision, **options) for name, options in variants.items()}


def assert_same_pem(run, reference, tolerance: float) -> None:
    """Variances within ``tolerance`` of each output's peak, the mean within it of the largest."""
    scale = np.max(reference.variance, axis=-1, keepdims=True)
    assert np.all(scale > 0.0)
    assert np.max(np.abs(run.variance - reference.variance) / scale) <= tolerance
    assert np.max(np.abs(run.mean - reference.mean)) <= tolerance * np.max(np.abs(reference.mean))
