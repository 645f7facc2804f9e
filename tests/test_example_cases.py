"""The cases of the documented example beyond the paper (docs/beyond.md, bench/beyond_table.py):
they are what the page says they are."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tbsym.solve.config.case import load_case
from tbsym.solve.excitation.coherency_models import HarichandranVanmarcke

CASES = Path(__file__).resolve().parents[1] / "tbsym" / "data" / "cases"
DESIGN_PGA = 0.15 * 9.81  # m/s², the paper's basic design acceleration


@pytest.mark.parametrize("name", ["beyond_uniform", "beyond_wave_passage", "beyond_incoherent"])
def test_each_case_is_the_sect61_case_at_the_design_pga_with_the_locomotive_assessed(name):
    case = load_case(CASES / f"{name}.toml")
    paper = load_case(CASES / "sect61.toml")
    assert case.vehicles == paper.vehicles and case.speed == paper.speed and case.sources == paper.sources
    assert case.assessment.vehicles == (0,) and case.assessment.derailment_limit == 0.8
    motion = case.earthquake
    sigma = math.sqrt(motion.lateral.variance(motion.band))
    assert motion.peak_factor() * sigma == pytest.approx(DESIGN_PGA, rel=1e-12)
    # one factor for both components: their ratio stays the paper's 0.218
    assert motion.vertical.S0 / motion.lateral.S0 == pytest.approx(paper.earthquake.vertical.S0 / paper.earthquake.lateral.S0)


def test_the_ground_motions_differ_only_as_the_page_says():
    uniform, wave, incoherent = (load_case(CASES / f"beyond_{n}.toml") for n in ("uniform", "wave_passage", "incoherent"))
    assert math.isinf(uniform.earthquake.apparent_velocity) and wave.earthquake.apparent_velocity == 600.0
    assert uniform.spatial_earthquake is None and wave.spatial_earthquake is None
    spatial = incoherent.spatial_earthquake
    assert isinstance(spatial.coherency, HarichandranVanmarcke)
    soft = [k for k, site in enumerate(spatial.sites) if site.lateral.omega_g == 5.0]
    assert soft == [3, 4]  # the two central piers (0 = left end)
    assert all(site.lateral == incoherent.earthquake.lateral for k, site in enumerate(spatial.sites) if k not in soft)
    # the soft site keeps the bedrock intensity of the others, scaled to the same PGA
    assert spatial.sites[3].lateral.S0 == pytest.approx(incoherent.earthquake.lateral.S0)
    assert np.isclose(spatial.sites[3].lateral.zeta_g, 0.2)
