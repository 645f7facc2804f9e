"""Deck outputs relative to the ground at their point (issue 16 "what engineers ask for next",
issue 17 item 4): ``POINT.relative_DIRECTION_QUANTITY`` is the deck's motion minus the ground's,
interpolated between the two foundations that enclose the point."""

from __future__ import annotations

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.methods.runner import build_model, run_pem_case
from tbsym.solve.model.output_evaluator import OutputEvaluator, ground_at
from tbsym.solve.model.response import parse_output

OUTPUTS = ["bridge_midpoint.lateral_displacement", "bridge_midpoint.relative_lateral_displacement",
           "bridge_midpoint.vertical_displacement", "bridge_midpoint.relative_vertical_displacement",
           "deck_start.relative_lateral_displacement", "span2.relative_vertical_acceleration",
           "bridge_midpoint.relative_torsional_displacement", "bridge_midpoint.torsional_displacement"]
POINTS = {"bridge_midpoint": {"x": 224.0}, "deck_start": {"x": 0.0}, "span2": {"x": 65.0}}


@pytest.fixture(scope="module")
def evaluator(small_case):
    case = small_case("pem", outputs__names=OUTPUTS, outputs__points=POINTS, assessment={"enabled": False})
    model = build_model(case, assessment=False)
    return model.system, OutputEvaluator(model.system, model.outputs)


def foundation_rows(evaluator, name):
    system, ev = evaluator
    i = [o.name for o in ev.outputs].index(name)
    return ev.quasi_rows[i].reshape(system.n_foundations, 2)


def test_uniform_ground_motion_moves_the_deck_rigidly(evaluator):
    # the same displacement at every foundation moves the whole bridge as a rigid body: the
    # absolute quasi-static field is 1 in that direction, the relative one 0
    for direction, column in (("lateral", 0), ("vertical", 1)):
        absolute = foundation_rows(evaluator, f"bridge_midpoint.{direction}_displacement")
        relative = foundation_rows(evaluator, f"bridge_midpoint.relative_{direction}_displacement")
        assert absolute[:, column].sum() == pytest.approx(1.0, abs=1e-9)
        assert abs(absolute[:, 1 - column].sum()) < 1e-9
        assert np.abs(relative.sum(axis=0)).max() < 1e-9
        # and the difference is the ground interpolated between the enclosing foundations
        system, _ = evaluator
        np.testing.assert_allclose(absolute - relative, ground_at(system.bridge.foundation_x, 224.0, direction),
                                   atol=1e-15)


def test_the_deck_end_moves_with_its_abutment(evaluator):
    assert np.abs(foundation_rows(evaluator, "deck_start.relative_lateral_displacement")).max() < 1e-9


def test_the_ground_does_not_rotate(evaluator):
    np.testing.assert_array_equal(foundation_rows(evaluator, "bridge_midpoint.relative_torsional_displacement"),
                                  foundation_rows(evaluator, "bridge_midpoint.torsional_displacement"))


def test_ground_interpolation_closed_form():
    x = np.array([0.0, 40.0, 104.0, 168.0])
    w = ground_at(x, 60.0, "vertical")
    assert w[1, 1] == pytest.approx(0.6875) and w[2, 1] == pytest.approx(0.3125) and w.sum() == pytest.approx(1.0)
    assert ground_at(x, 168.0, "lateral")[3, 0] == 1.0 and ground_at(x, 0.0, "lateral")[0, 0] == 1.0


def test_pem_gives_the_relative_outputs_and_they_are_smaller_for_a_stiff_bridge(small_case):
    # under the earthquake alone the deck's lateral displacement is mostly the ground's: the
    # deck relative to the ground moves far less than the deck itself
    names = OUTPUTS[:4]
    case = small_case("pem", outputs__names=names, outputs__points=POINTS, excitation__sources=["earthquake"],
                      assessment={"enabled": False})
    response = run_pem_case(case)
    sd = {name: float(np.sqrt(response.total_variance()[i]).max()) for i, name in enumerate(response.outputs)}
    assert 0.0 < sd["bridge_midpoint.relative_lateral_displacement"] < 0.5 * sd["bridge_midpoint.lateral_displacement"]
    assert 0.0 < sd["bridge_midpoint.relative_vertical_displacement"]
    assert response.units[response.outputs.index("bridge_midpoint.relative_lateral_displacement")] == "m"


def test_relative_names_only_for_deck_points():
    with pytest.raises(InputError, match="relative outputs are deck outputs"):
        parse_output("vehicle1.relative_lateral_displacement", {}, 2, 448.0)
    with pytest.raises(InputError, match="quantity 'speed'"):
        parse_output("mid.relative_lateral_speed", {"mid": {"x": 10.0}}, 2, 448.0)
