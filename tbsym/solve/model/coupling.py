"""Vehicle–bridge coupling through the wheel–rail contact, as CasADi Functions: the reference
composition of the generated functions with the contact projection.

The generated deck-point matrices of one vehicle (``{MODEL}_deck_coupling``,
``{MODEL}_irregularity_loads``, MODEL the layout of ``tbsym.vehicle_schema``; Eq. 11 already applied) are extended here by the modal contact
projection ``G`` (12 × n: the deck's (Yb, θb, Zb) under the four wheelsets per unit modal
coordinate, the Appendix's ``R'ᵀ``) and mapped over the vehicles of a train. No matrix entry is
typed by hand: this module only composes the generated functions with ``G``.

The solver does not evaluate these Functions at every step: its generated blocks are constant
per vehicle, so :meth:`~tbsym.solve.model.coupled.TrainBridgeSystem.matrices` projects them
with batched BLAS products, and only what a step's loads need unless the dense matrices are
asked for (0.05 ms a step for the default train against 0.8–1.5 ms for the mapped Function over
the whole train, measured side by side on a 2-core AMD EPYC: the Function's dense products run
element by element in CasADi's virtual machine), and the
engine eliminates the vehicles from the projections alone
(:mod:`~tbsym.solve.engine.projected_blocks`). tests/test_engine_projected.py checks the
projection against these Functions.

Per vehicle (rows of ``G``: wheelset-major, then Yb, θb, Zb)::

    Kvb = Kvd·G            (15 × n)   vehicle–bridge stiffness coupling; Cvb likewise
    Mbb = Gᵀ·Mdd·G         (n × n)    summed over vehicles; Cbb, Kbb likewise
    Pb  = Gᵀ·[Pr1_d Pr2_d Pr3_d]  (n × 36)  bridge loads per unit wheelset input w, ẇ, ẅ
    fgb = Gᵀ·fg_d          (n)        summed over vehicles (gravity on the deck)

The convective terms of the moving contact (∂G/∂x·V) are neglected, as in the paper.
"""

from __future__ import annotations

from functools import cache

import casadi

from tbsym import generated
from tbsym.vehicle_schema import MATRIX_PARAMETERS, N_CONTACT, generated_name

PROJECTED_OUTPUTS = ("Kvb", "Cvb", "Mbb", "Cbb", "Kbb", "Pb", "fgb")
SUMMED_OUTPUTS = ("Mbb", "Cbb", "Kbb", "fgb")


@cache
def vehicle_bridge_coupling(n_modes: int) -> casadi.Function:
    """``vehicle_bridge_coupling(p, G) -> (Kvb, Cvb, Mbb, Cbb, Kbb, Pb, fgb)`` for one vehicle."""
    p = casadi.MX.sym("p", len(MATRIX_PARAMETERS))
    G = casadi.MX.sym("G", N_CONTACT, n_modes)
    deck = generated.load(generated_name("deck_coupling"))(p=p)
    loads = generated.load(generated_name("irregularity_loads"))(p=p)
    Gt = G.T
    outputs = [casadi.densify(block) for block in (
        casadi.mtimes(deck["Kvd"], G),
        casadi.mtimes(deck["Cvd"], G),
        casadi.mtimes([Gt, deck["Mdd"], G]),
        casadi.mtimes([Gt, deck["Cdd"], G]),
        casadi.mtimes([Gt, deck["Kdd"], G]),
        casadi.mtimes(Gt, casadi.horzcat(loads["Pr1_d"], loads["Pr2_d"], loads["Pr3_d"])),
        casadi.mtimes(Gt, deck["fg_d"]),
    )]
    return casadi.Function("vehicle_bridge_coupling", [p, G], outputs, ["p", "G"], list(PROJECTED_OUTPUTS))


@cache
def train_bridge_coupling(n_modes: int, n_vehicles: int) -> casadi.Function:
    """:func:`vehicle_bridge_coupling` mapped over ``n_vehicles``; bridge blocks summed.

    Inputs ``p`` (28 × n_vehicles) and ``G`` (12 × n_modes·n_vehicles), horizontally stacked.
    """
    single = vehicle_bridge_coupling(n_modes)
    return single.map(
        "train_bridge_coupling", "serial", n_vehicles, [], list(SUMMED_OUTPUTS), {}
    )
