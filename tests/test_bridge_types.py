"""The wider parametric bridge: a section per span, a height and a section per pier, simply
supported joints on bearings — against closed forms, mass bookkeeping and an independent OpenSeesPy
model of a simply supported chain on piers of 8, 12, 20, 12 and 8 m."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from tbsym.errors import InputError
from tbsym.solve.model.bridge import BridgeSpec, PierSection, Section, build_bridge

SS = "simply_supported"
DECK = Section.paper()
# piers so stiff and bearings so rigid that each span behaves as simply supported on rigid supports
RIGID_PIER = PierSection(area=1e4, I_lateral=1e6, I_longitudinal=1e6, torsion_constant=1e6,
                         youngs_modulus=2.5e13, density=1.0, poisson_ratio=0.2)


def _first_vertical(bridge) -> float:
    return next(w for w, label in zip(bridge.omega, bridge.mode_labels) if label == "vertical")


def test_simply_supported_chain_spans_converge_to_the_closed_form_at_fourth_order():
    span = 32.0
    exact = (math.pi / span) ** 2 * math.sqrt(DECK.youngs_modulus * DECK.I_vertical / (DECK.density * DECK.area))
    errors = []
    for per_span in (2, 4, 8):
        spec = BridgeSpec(spans=(span,) * 3, deck_elements=3 * per_span, pier=RIGID_PIER, pier_height=4.0,
                          pier_elements=1, joints=(SS, SS), bearing_stiffness=(1e17, 1e17, 1e17, 1e18), n_modes=12)
        errors.append(_first_vertical(build_bridge(spec)) / exact - 1.0)
    # consistent mass, conforming elements: the discrete frequency bounds the exact one from above
    assert all(e > 0 for e in errors) and errors[-1] < 2e-5
    rates = [math.log2(a / b) for a, b in zip(errors[:-1], errors[1:])]
    assert all(3.7 < rate < 4.3 for rate in rates), rates


def test_simply_supported_joint_has_two_deck_nodes_on_bearings():
    spec = BridgeSpec(spans=(32.0, 32.0), deck_elements=16, joints=(SS,), n_modes=6)
    bridge = build_bridge(spec)
    assert bridge.n_free == spec.n_free and bridge.n_nodes == 17 + 4 + 2
    x = bridge.deck_x
    assert list(x).count(32.0) == 2 and len(bridge.deck_nodes) == 18
    # a vertical unit displacement of the pier base lifts both span ends over it, the deck ends stay
    column = bridge.foundation_support_index[1, 1]
    lift = bridge.deck_support_values([0.0, 32.0 - 1e-9, 32.0, 64.0])[:, 2, column]
    np.testing.assert_allclose(lift, [0.0, 1.0, 1.0, 0.0], atol=1e-6)
    # the spans turn independently at the joint: a rotation jump there in the first vertical mode
    mode = next(i for i, label in enumerate(bridge.mode_labels) if label == "vertical")
    shapes = bridge.full_vector(bridge.mode_shapes[:, mode])
    left_end, right_start = bridge.deck_nodes[8], bridge.deck_nodes[9]
    assert abs(shapes[6 * left_end + 4] - shapes[6 * right_start + 4]) > 0.5 * abs(shapes[6 * left_end + 4])


def test_rigid_translation_carries_the_mass_of_every_span_and_pier():
    decks = (DECK, replace(DECK, area=9.0, density=2400.0), replace(DECK, area=11.0))
    heights = (8.0, 20.0)
    piers = (PierSection.paper(), replace(PierSection.paper(), area=9.0))
    spec = BridgeSpec(spans=(24.0, 40.0, 24.0), deck_elements=22, deck_sections=decks, pier_heights=heights,
                      pier_sections=piers, joints=(SS, "continuous"), n_modes=6)
    bridge = build_bridge(spec)
    expected = sum(d.density * d.area * s for d, s in zip(decks, spec.spans)) + sum(
        p.density * p.area * h for p, h in zip(piers, heights))
    for axis in range(3):
        rigid = np.zeros(bridge.n_dof)
        rigid[axis::6] = 1.0
        assert rigid @ (bridge.M @ rigid) == pytest.approx(expected, rel=1e-12)
    # the pier bases are at their own heights, z down
    np.testing.assert_allclose(bridge.node_xyz[bridge.pier_base_nodes, 2], heights)
    # rigid motion of the unrestrained structure (bearings included) strains nothing
    assert np.abs(bridge.K @ rigid).max() < 1e-6 * spla.norm(bridge.K, 1)


def test_wider_bridge_from_a_case_table():
    table = {"spans": [32, 32, 32], "deck_elements": 24, "pier_heights": [8, 12], "joints": [SS, SS],
             "deck_sections": [{}, {"I_vertical": 12.0}, {}], "pier_sections": [{"area": 5.0}, {}],
             "bearing_stiffness": {"vertical": 5e10}, "n_modes": 8}
    spec = BridgeSpec.from_dict(table)
    assert spec.span_section(1).I_vertical == 12.0 and spec.span_section(1).area == DECK.area
    assert spec.pier_section(0).area == 5.0 and spec.pier_heights_m == (8.0, 12.0)
    assert spec.bearing_stiffness == (1e12, 1e12, 5e10, 1e13)
    # what `tbsym case` writes (asdict) reads back as the same spec
    from dataclasses import asdict

    written = json.loads(json.dumps(asdict(spec)))
    assert BridgeSpec.from_dict(written) == spec


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"joints": [SS]}, "bridge.joints = ['simply_supported']: expected 2 entries, one per interior joint"),
        ({"joints": [SS, "hinged"]}, "bridge.joints[1] = 'hinged'"),
        ({"pier_heights": [8, -1]}, "bridge.pier_heights[1] = -1"),
        ({"deck_sections": [{}, {"area": 0}, {}]}, "bridge.deck_sections[1].area = 0"),
        ({"deck_sections": [{}]}, "expected 3 entries, one per span"),
        ({"pier_sections": [{"I_lateral": -2}, {}]}, "bridge.pier_sections[0].I_lateral = -2"),
        ({"bearing_stiffness": {"vertical": 0}}, "bridge.bearing_stiffness.vertical = 0"),
        ({"bearing_stiffness": {"rocking": 1.0}}, "bridge.bearing_stiffness.rocking: unknown key"),
    ],
)
def test_bad_per_span_fields_name_the_field_and_value(changes, fragment):
    table = {"spans": [32, 32, 32], "deck_elements": 24} | changes
    with pytest.raises(InputError) as raised:
        BridgeSpec.from_dict(table)
    assert fragment in str(raised.value)


# --- against an independent OpenSeesPy model ----------------------------------------------------

CHAIN_SPANS = (32.0,) * 6
CHAIN_PIERS = (8.0, 12.0, 20.0, 12.0, 8.0)
CHAIN_DECKS = tuple(replace(DECK, I_vertical=DECK.I_vertical * f, area=DECK.area * f)
                    for f in (1.0, 1.1, 1.2, 1.2, 1.1, 1.0))
CHAIN_BEARINGS = (2e10, 4e10, 8e10, 1e11)


def _chain_spec() -> BridgeSpec:
    return BridgeSpec(spans=CHAIN_SPANS, deck_elements=48, deck_sections=CHAIN_DECKS, pier_heights=CHAIN_PIERS,
                      pier_elements=4, joints=(SS,) * 5, bearing_stiffness=CHAIN_BEARINGS, n_modes=24)


# The same bridge written from scratch in openseespy (its own node numbering, elements, bearings as
# zeroLength springs), eigenvalues by OpenSees' full generalized solver. Prints the 24 lowest ω².
_CHAIN_SCRIPT = '''
import json, sys
from tbsym.solve.model.opensees_export import load_openseespy
ops = load_openseespy()
spans, heights, decks, bearings = json.loads(sys.argv[1])
E, NU, RHO = 2.5e10, 0.2, 2500.0
G = E / (2 * (1 + NU))
PIER = (6.2, 2.4, 28.7, 10.17)  # A, I longitudinal, I lateral, J
ops.wipe(); ops.model("basic", "-ndm", 3, "-ndf", 6)
ops.geomTransf("Linear", 1, 0.0, 0.0, 1.0)
ops.geomTransf("Linear", 2, -1.0, 0.0, 0.0)
for i, k in enumerate(bearings):
    ops.uniaxialMaterial("Elastic", i + 1, k)
x0, element = 0.0, 0
for s, (span, (area, iv)) in enumerate(zip(spans, decks)):
    nodes = []
    for j in range(9):  # 8 elements of 4 m per span, nodes 100 s + j
        ops.node(100 * (s + 1) + j, x0 + span * j / 8, 0.0, 0.0)
        nodes.append(100 * (s + 1) + j)
    for a, b in zip(nodes[:-1], nodes[1:]):
        element += 1
        ops.element("elasticBeamColumn", element, a, b, area, E, G, 51.9, iv, 134.0, 1, "-mass", RHO * area, "-cMass")
    x0 += span
ops.fix(100, 1, 1, 1, 1, 0, 0)
ops.fix(100 * len(spans) + 8, 0, 1, 1, 1, 0, 0)
x = 0.0
for p, h in enumerate(heights):
    x += spans[p]
    top = 10000 + 100 * p
    ops.node(top, x, 0.0, 0.0)
    chain = [top]
    for k in range(1, 5):
        ops.node(top + k, x, 0.0, h * k / 4)
        chain.append(top + k)
    for a, b in zip(chain[:-1], chain[1:]):
        element += 1
        ops.element("elasticBeamColumn", element, a, b, PIER[0], E, G, PIER[3], PIER[1], PIER[2], 2,
                    "-mass", RHO * PIER[0], "-cMass")
    ops.fix(chain[-1], 1, 1, 1, 1, 1, 1)
    left_end, right_start = 100 * (p + 1) + 8, 100 * (p + 2)
    element += 1
    ops.element("zeroLength", element, left_end, top, "-mat", 2, 3, 4, "-dir", 2, 3, 4)
    element += 1
    ops.element("zeroLength", element, right_start, top, "-mat", 1, 2, 3, 4, "-dir", 1, 2, 3, 4)
print(json.dumps(ops.eigen("-fullGenLapack", 24)))
'''


def _openseespy_problem() -> str:
    done = subprocess.run([sys.executable, "-c", "from tbsym.solve.model.opensees_export import load_openseespy\n"
                           "load_openseespy()"], capture_output=True, text=True, timeout=120)
    return "" if done.returncode == 0 else (done.stderr.strip().splitlines() or ["unknown error"])[-1]


OPENSEESPY_PROBLEM = _openseespy_problem()


@pytest.mark.skipif(bool(OPENSEESPY_PROBLEM), reason=f"openseespy cannot run here: {OPENSEESPY_PROBLEM}")
def test_simply_supported_chain_on_unequal_piers_matches_an_opensees_model():
    decks = [(d.area, d.I_vertical) for d in CHAIN_DECKS]
    done = subprocess.run([sys.executable, "-c", _CHAIN_SCRIPT,
                           json.dumps([CHAIN_SPANS, CHAIN_PIERS, decks, CHAIN_BEARINGS])],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    eigenvalues = json.loads(done.stdout.strip().splitlines()[-1])
    opensees = np.sqrt(np.sort(eigenvalues))
    bridge = build_bridge(_chain_spec())
    np.testing.assert_allclose(bridge.omega, opensees, rtol=1e-3)


def moving_force_midspan_deflection(t, span, speed, force, n_terms=60):
    """Frýba's series: midspan deflection (m, down) of an undamped simply supported beam under a
    constant force (N, down) entering at t = 0 with ``speed`` (m/s), while it is on the span."""
    m = DECK.density * DECK.area  # kg/m
    stiffness = DECK.youngs_modulus * DECK.I_vertical
    w = np.zeros_like(t)
    for n in range(1, n_terms + 1):
        omega = (n * math.pi / span) ** 2 * math.sqrt(stiffness / m)
        drive = n * math.pi * speed / span
        w += (2.0 * force / (m * span) / (omega**2 - drive**2) * math.sin(n * math.pi / 2)
              * (np.sin(drive * t) - drive / omega * np.sin(omega * t)))
    return w


def test_a_single_span_under_a_moving_force_follows_the_closed_form():
    # the bridge's modes and deck interpolation, integrated independently (scipy's RK45 on the modal
    # equations q̈ + ω²q = φ(vt)·P), against the series: within 1 % of the peak deflection
    from scipy.integrate import solve_ivp

    span, speed, force = 32.0, 40.0, 1.0e5
    spec = BridgeSpec(spans=(span,), deck_elements=32, n_modes=12, rayleigh_alpha=0.0, rayleigh_beta=0.0)
    bridge = build_bridge(spec)
    omega = bridge.omega

    # the modal load under the force, tabulated finely along its path (cubic deck interpolation)
    path = np.linspace(0.0, span, 3201)
    load = bridge.deck_modal_values(path)[:, 2, :] * force  # (n_x, n_modes) N per unit modal coordinate

    def rates(t, state):
        q, dq = state[:omega.size], state[omega.size:]
        x = min(speed * t, span)
        k = min(int(x / path[1]), path.size - 2)
        share = (x - path[k]) / path[1]
        return np.concatenate([dq, (1.0 - share) * load[k] + share * load[k + 1] - omega**2 * q])

    t = np.linspace(0.0, span / speed, 401)
    solution = solve_ivp(rates, (0.0, t[-1]), np.zeros(2 * omega.size), t_eval=t, rtol=1e-9, atol=1e-14,
                         max_step=0.002)
    fe = bridge.deck_modal_values(np.array([span / 2]))[0, 2] @ solution.y[:omega.size]
    exact = moving_force_midspan_deflection(t, span, speed, force)
    assert exact.max() > 0.0  # a downward force bends the span down (z down)
    assert np.max(np.abs(fe - exact)) < 0.01 * np.max(np.abs(exact))
