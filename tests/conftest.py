"""Fixtures shared by the test modules (no test module imports another).

``small_case`` (session): the one builder of the small validated cases the modules run, a copy
of a base table with ``table__key`` changes, validated by ``tbsym.solve.config.case.case_from_dict``:
``small_case(base="pem", /, **changes) -> Case``.
``derivation`` (session): the SymPy derivation of one vehicle (tests/test_derive.py, tests/test_vehicle.py).
"""

from __future__ import annotations

import copy

import pytest

from tbsym.solve.config.case import Case, case_from_dict

#: The shared base tables: (table, ``where``, ``text`` of case_from_dict).
SMALL_CASES = {
    # The train–bridge PEM case (tests/test_pem_train.py; the spatial, wheel-force and extremes
    # tests build on it): locomotive + coach on the seven-span bridge with 10 modes, 2 s of
    # record at Δt = 3.5 ms, double precision, a coarse frequency grid.
    "pem": (
        {
            "bridge": {"n_modes": 10},
            "train": {"vehicles": ["locomotive", "coach"]},
            "analysis": {"duration": 2.0, "dt": 0.0035, "precision": "double"},
            "grid": {"n_base": 8, "points_per_halfwidth": 0.3},
        },
        "small",
        "",
    ),
    # The Monte Carlo case (tests/test_montecarlo.py; tests/test_mc_extremes.py adds a wheel load):
    # locomotive + coach at 180 km/h entering the bridge 0.2 s after the start, both sources, wave
    # passage at 1000 m/s without coherence, 2 s at Δt = 0.01 s (coarse: PEM and Monte Carlo
    # integrate the same discrete system), five named outputs, no assessment.
    "monte_carlo": (
        {
            "case": {"name": "small"},
            "bridge": {"n_modes": 10},
            "train": {"vehicles": ["locomotive", "coach"], "speed_kmh": 180.0, "lead_in": 10.0},
            "excitation": {"sources": ["earthquake", "irregularity"],
                           "earthquake": {"coherence": 0.0, "apparent_velocity": 1000.0, "S0h": 3.64e-4}},
            "analysis": {"duration": 2.0, "dt": 0.01},
            "grid": {"n_base": 40, "points_per_halfwidth": 1.5},
            "outputs": {"names": [
                "locomotive.lateral_acceleration",
                "locomotive.vertical_acceleration",
                "bridge_midpoint.lateral_displacement",
                "bridge_midpoint.vertical_displacement",
                "bridge_midpoint.vertical_acceleration",
            ]},
            "assessment": {"enabled": False},  # the ensemble machinery on the named outputs only
        },
        "small.toml",
        '[case]\nname = "small"\n',
    ),
}


def small_case_table(base: str | dict = "pem", /, **changes) -> dict:
    """The case table of :func:`build_small_case` before validation (a fresh copy)."""
    data = copy.deepcopy(SMALL_CASES[base][0] if isinstance(base, str) else base)
    for path, value in changes.items():
        table = data
        *parents, key = path.split("__")
        for parent in parents:
            table = table.setdefault(parent, {})
        table[key] = value
    return data


def build_small_case(base: str | dict = "pem", /, **changes) -> Case:
    """A small validated case: a copy of ``base`` with ``changes``, through ``case_from_dict``.

    ``base``: the name of a shared table in ``SMALL_CASES`` ("pem", "monte_carlo") or a module's
    own table (a dict, left unchanged).
    ``changes``: ``table__key=value`` sets one key at any depth (``excitation__earthquake__S0h``),
    creating the tables on the way; a bare ``table=value`` replaces the whole table, so
    ``analysis={"duration": 2.0}`` drops the base's other analysis keys. The values are not copied.
    The ``where`` and ``text`` of ``case_from_dict`` are the shared table's, or ``"small.toml"`` and
    ``""`` for a module's own table.
    """
    where, text = SMALL_CASES[base][1:] if isinstance(base, str) else ("small.toml", "")
    return case_from_dict(small_case_table(base, **changes), where, text)


build_small_case.table = small_case_table  # e.g. to extend a shared output list


@pytest.fixture(scope="session")
def small_case():
    """The small-case builder, :func:`build_small_case`:
    ``small_case(base="pem", /, **changes) -> Case``;
    ``small_case.table(base, **changes)`` is the table it would validate."""
    return build_small_case


@pytest.fixture(scope="session")
def derivation():
    """The SymPy derivation of one vehicle, ``tbsym.derive.vehicle.derive_vehicle()``, shared by
    tests/test_derive.py and tests/test_vehicle.py: the most expensive set-up of the default run
    (about 50 s), kept there as the only check of the derivation; derive_vehicle caches it, so
    ``tbsym derive --check`` in test_derive.py reuses it."""
    from tbsym.derive.vehicle import derive_vehicle  # SymPy: loaded only by the tests that need it

    return derive_vehicle()
