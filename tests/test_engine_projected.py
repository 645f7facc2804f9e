"""The engine's blocks formed from projections (tbsym.solve.engine.projected_blocks) against the
dense step they replace, and the train–bridge system's projected view against its dense matrices
and the generated CasADi composition."""

from __future__ import annotations

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import OutputMatrices
from tbsym.solve.engine.projected_system import ProjectedCoupling, ProjectedMatrices, checked_projection
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.model.coupling import train_bridge_coupling
from tbsym.vehicle_schema import N_CONTACT, N_FREE

from test_engine_decoupled import run

SPOKES, SIZE, ROWS, HUB = 4, 7, 3, 6  # "vehicles" of 7 DOFs seen by a "bridge" of 6 through 3 rows


def _spd(rng, n, scale, count=None):
    a = rng.standard_normal((n, n) if count is None else (count, n, n))
    return scale * (a @ np.swapaxes(a, -1, -2) / n + np.eye(n))


class CrossingSpokes:
    """Spokes that attach to the hub one after another while 'on' it, their projections varying
    in time (and vanishing off it), with complex harmonic loads on every DOF. The spokes' DOFs are
    interleaved with the hub's, so that the DOF order is the former's to find."""

    def __init__(self, rng, ncols: int):
        n = SPOKES * SIZE + HUB
        order = rng.permutation(n)
        self.n_dof = n
        self.coupling = ProjectedCoupling(
            n, order[: SPOKES * SIZE].reshape(SPOKES, SIZE), order[SPOKES * SIZE:],
            (_spd(rng, SIZE, 1.0, SPOKES), _spd(rng, SIZE, 0.05, SPOKES), _spd(rng, SIZE, 40.0, SPOKES)),
            (_spd(rng, HUB, 1.0), _spd(rng, HUB, 0.02), _spd(rng, HUB, 60.0)),
            (0.05 * rng.standard_normal((SPOKES, SIZE, ROWS)), 3.0 * rng.standard_normal((SPOKES, SIZE, ROWS))),
            (_spd(rng, ROWS, 0.3, SPOKES), _spd(rng, ROWS, 0.01, SPOKES), _spd(rng, ROWS, 10.0, SPOKES)))
        self.shapes = rng.standard_normal((SPOKES, ROWS, HUB))
        self.windows = [(0.12 * i, 0.12 * i + 0.4) for i in range(SPOKES)]  # spoke i on the hub then
        self.amplitude = rng.standard_normal((n, ncols)) + 1j * rng.standard_normal((n, ncols))
        self.omega = rng.uniform(1.0, 20.0, ncols)

    def projected_matrices(self, t):
        G = np.zeros((SPOKES, ROWS, HUB))
        for i, (on, off) in enumerate(self.windows):
            if on <= t < off:
                G[i] = (1.0 + np.sin(9.0 * t + i)) * self.shapes[i]
        return ProjectedMatrices(self.coupling, G)

    def matrices(self, t):
        return self.projected_matrices(t).dense()

    def loads(self, t):
        return self.amplitude * np.exp(1j * self.omega * t)


class DenseOnly:
    """The same system without its projected view: the engine's dense-matrix former."""

    def __init__(self, system):
        self.system, self.n_dof = system, system.n_dof

    def matrices(self, t):
        return self.system.matrices(t)

    def loads(self, t):
        return self.system.loads(t)


def output_rows(rng, system: CrossingSpokes) -> OutputMatrices:
    """Rows reading spoke 0 (off the hub at the end), the hub, spoke 3 and two loads."""
    n, spokes, hub = system.n_dof, system.coupling.spoke_dofs, system.coupling.hub_dofs
    rows = np.zeros((3, 4, n))
    rows[2, 0, spokes[0, 0]] = 1.0
    rows[0, 1, hub] = rng.standard_normal(HUB)
    rows[1, 2, spokes[3]] = rng.standard_normal(SIZE)
    load_rows = np.zeros((4, n))
    load_rows[3, spokes[1, 2]] = 1.0
    load_rows[3, hub[1]] = 0.5
    return OutputMatrices(u_rows=rows[0], v_rows=rows[1], a_rows=rows[2], load_rows=load_rows)


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-10), ("single", 1e-6)])
@pytest.mark.parametrize("reference", ["dense", "auto"])
def test_projected_blocks_give_the_numbers_of_the_dense_matrices(precision, tolerance, reference):
    """Against the dense product ("dense") and the dense matrices' own block former ("auto"
    without the projected view), while spokes attach, vary and detach."""
    rng = np.random.default_rng(21)
    system = CrossingSpokes(rng, ncols=5)
    t = np.linspace(0.0, 1.0, 401)
    outputs = output_rows(rng, system)
    expected, y_expected = run(system if reference == "dense" else DenseOnly(system), t, outputs, reference, precision)
    fast, y_fast = run(system, t, outputs, "auto", precision)
    assert fast.n_factorisations == expected.n_factorisations
    for name in ("u", "v", "a"):
        scale = np.max(np.abs(getattr(expected, name)))
        assert np.max(np.abs(getattr(fast, name) - getattr(expected, name))) <= tolerance * scale
    scale = np.max(np.abs(y_expected), axis=(0, 2), keepdims=True)
    assert np.max(np.abs(y_fast - y_expected) / scale) <= tolerance


def test_projected_matrices_are_checked_where_the_engine_takes_them():
    rng = np.random.default_rng(22)
    system = CrossingSpokes(rng, ncols=1)
    good = system.projected_matrices(0.2)
    assert checked_projection(good, system.coupling, "here").G.shape == (SPOKES, ROWS, HUB)
    other = CrossingSpokes(np.random.default_rng(23), ncols=1).coupling
    for bad, message in ((good.dense(), "must return ProjectedMatrices"),
                         (ProjectedMatrices(other, good.G), "changed its constant blocks"),
                         (ProjectedMatrices(system.coupling, good.G[:, :2]), r"projections shape \(4, 2, 6\)"),
                         (ProjectedMatrices(system.coupling, np.full_like(good.G, np.nan)), "NaN or inf")):
        with pytest.raises(InputError, match=message):
            checked_projection(bad, system.coupling, "matrices at t = 0.2 s")


def test_a_singular_spoke_block_is_an_input_error_naming_the_time():
    # M invertible, M + γΔt·C + βΔt²·K of spoke 1 zero: K = −M/(βΔt²), C = 0
    rng = np.random.default_rng(27)
    system = CrossingSpokes(rng, ncols=1)
    c, dt = system.coupling, 0.01
    M_s, C_s, K_s = (block.copy() for block in c.spoke)
    C_s[1], K_s[1] = 0.0, -M_s[1] / (0.25 * dt * dt)
    system.coupling = ProjectedCoupling(c.n_dof, c.spoke_dofs, c.hub_dofs, (M_s, C_s, K_s), c.hub, c.cross, c.projected)
    with pytest.raises(InputError, match="singular at t = 0.01 s"):
        newmark(system, np.arange(5) * dt)


def test_a_coupling_must_hold_every_dof_once_in_blocks_of_its_shape():
    rng = np.random.default_rng(24)
    c = CrossingSpokes(rng, ncols=1).coupling
    with pytest.raises(ValueError, match="every DOF once"):
        ProjectedCoupling(c.n_dof, c.spoke_dofs, c.hub_dofs[:-1], c.spoke, c.hub, c.cross, c.projected)
    with pytest.raises(ValueError, match="ProjectedCoupling.cross"):
        ProjectedCoupling(c.n_dof, c.spoke_dofs, c.hub_dofs, c.spoke, c.hub, (c.cross[0][:, :, :2], c.cross[1]),
                          c.projected)


# -- the train–bridge system ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def default_problem():
    from tbsym.solve.config.case import case_from_dict
    from tbsym.solve.methods.runner import build_model

    model = build_model(case_from_dict({}), assessment=False)
    return model, TrainBridgeProblem(model.system, [], gravity=True)


TIMES = (0.0, 0.9, 2.5, 4.0, 7.7, 12.3)  # before the bridge, entering, on it, leaving


def test_the_coupled_matrices_are_the_generated_casadi_composition(default_problem):
    """The numpy projection of the vehicles' deck blocks equals the CasADi Function that composes
    the generated functions with G, for every vehicle on the bridge and off it."""
    model, _ = default_problem
    system = model.system
    nv, n = system.n_vehicles, system.n_modes
    casadi_coupling = train_bridge_coupling(n, nv)
    p = np.array([v.p for v in system.train.vehicles]).T
    for t in TIMES:
        contact = system.contact(t)
        m = system.matrices(contact)
        reference = casadi_coupling(p, contact.G.transpose(1, 2, 0).reshape(N_CONTACT, n * nv, order="F"))
        Kvb, Cvb, Mbb, Cbb, Kbb, Pb, fgb = (np.array(block) for block in reference)
        per_vehicle = lambda block: block.reshape(N_FREE, nv, n).transpose(1, 0, 2)
        b, vehicles = system.bridge_slice, slice(0, system.n_vehicle_dof)
        pairs = [(m.K[vehicles, b], per_vehicle(Kvb).reshape(-1, n)), (m.C[vehicles, b], per_vehicle(Cvb).reshape(-1, n)),
                 (m.M[b, b] - system.bridge_blocks[0], Mbb), (m.C[b, b] - system.bridge_blocks[1], Cbb),
                 (m.K[b, b] - system.bridge_blocks[2], Kbb), (m.fgb, fgb.ravel()),
                 (m.Pb, Pb.reshape(n, nv, 3 * N_CONTACT).transpose(1, 0, 2))]
        for ours, theirs in pairs:
            assert np.max(np.abs(ours - theirs)) <= 1e-12 * max(np.max(np.abs(theirs)), 1e-300)


def test_the_problem_projected_view_describes_its_dense_matrices(default_problem):
    model, problem = default_problem
    rng = np.random.default_rng(25)
    u = rng.standard_normal(problem.n_dof)
    for t in TIMES:
        dense = problem.matrices(t)
        projected = problem.projected_matrices(t)
        for ours, theirs in zip(projected.dense(), dense):
            assert np.max(np.abs(ours - theirs)) <= 1e-12 * np.max(np.abs(theirs))
        K = dense[2]
        assert np.max(np.abs(problem.at(t).matrices.stiffness_times(u) - K @ u)) <= 1e-12 * np.max(np.abs(K @ u))
    # a vehicle off the bridge is a spoke that nothing couples
    G = problem.projected_matrices(0.0).G
    assert not np.any(G[-1])


def test_the_train_crossing_the_bridge_gives_the_dense_numbers(default_problem):
    """The gravity column and random initial states of the default case, integrated while the
    train enters the bridge, by the projected blocks and by the dense product: to 1e-10 in double
    precision; in single precision no further from the double-precision dense run than the
    single-precision dense product is (its own rounding, up to 4e-5 of the gravity column's
    peaks here), to a factor 2."""
    model, problem = default_problem
    rng = np.random.default_rng(26)
    t = np.linspace(0.5, 3.0, 121)
    problem.start(float(t[0]))
    n = problem.n_dof
    u0 = np.hstack([1e-3 * rng.standard_normal((n, 2)), np.zeros((n, 1))])

    class Columns:  # the problem's gravity column beside two free vibrations
        n_dof = n
        matrices, projected_matrices = problem.matrices, problem.projected_matrices

        def loads(self, time):
            F = np.zeros((n, 3))
            F[:, 2:] = problem.loads(time)
            return F

    rows = np.zeros((2, n))
    rows[0, 0] = 1.0  # the locomotive's first coordinate
    rows[1, model.system.n_vehicle_dof:] = rng.standard_normal(model.system.n_modes)
    outputs = OutputMatrices(u_rows=rows, a_rows=rows)
    runs = {}
    for structure, precision in (("dense", "double"), ("auto", "double"), ("dense", "single"), ("auto", "single")):
        y = []
        newmark(Columns(), t, u0, outputs=outputs, structure=structure, precision=precision,
                observe_outputs=lambda step, _t, values: y.append(np.array(values, dtype=float)))
        runs[structure, precision] = np.array(y)
    reference = runs["dense", "double"]
    scale = np.max(np.abs(reference), axis=0, keepdims=True)
    error = {key: np.max(np.abs(y - reference) / scale, axis=0) for key, y in runs.items()}  # (outputs, columns)
    assert np.max(error["auto", "double"]) <= 1e-10
    assert np.all(error["auto", "single"] <= np.maximum(2.0 * error["dense", "single"], 1e-6))
