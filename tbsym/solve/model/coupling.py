"""Vehicle–bridge coupling through the wheel–rail contact, as CasADi Functions.

The generated deck-point matrices of one vehicle (``{MODEL}_deck_coupling``,
``{MODEL}_irregularity_loads``, MODEL the layout of ``tbsym.vehicle_schema``; Eq. 11 already applied) are extended here by the modal contact
projection ``G`` (12 × n: the deck's (Yb, θb, Zb) under the four wheelsets per unit modal
coordinate, the Appendix's ``R'ᵀ``) and mapped over the vehicles of a train. No matrix entry is
typed by hand: this module only composes the generated functions with ``G``.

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
import numpy as np

from tbsym import generated
from tbsym.vehicle_schema import MATRIX_PARAMETERS, N_CONTACT, N_FREE, generated_name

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
    # dense outputs: they are read through a zero-copy buffer into numpy (see CouplingEvaluator)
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


class _MappedBuffer:
    """:func:`train_bridge_coupling` for ``k`` vehicles bound to numpy buffers (zero copies)."""

    def __init__(self, p_columns: np.ndarray, n_modes: int):
        k = p_columns.shape[1]
        self.function = train_bridge_coupling(n_modes, k)
        self.buffer, self.run = self.function.buffer()
        self.p = np.asfortranarray(p_columns, dtype=float).ravel(order="F").copy()
        self.G = np.zeros(N_CONTACT * n_modes * k)
        self.G_view = self.G.reshape((N_CONTACT, n_modes, k), order="F")
        self.buffer.set_arg(0, memoryview(self.p))
        self.buffer.set_arg(1, memoryview(self.G))
        self.out = []
        for i in range(self.function.n_out()):
            rows, cols = self.function.size_out(i)
            flat = np.zeros(rows * cols)
            self.buffer.set_res(i, memoryview(flat))
            self.out.append(flat.reshape((rows, cols), order="F"))


class CouplingEvaluator:
    """Evaluates :func:`train_bridge_coupling` for a train without copies through Python objects.

    Inputs and outputs live in numpy buffers bound once to a ``casadi.FunctionBuffer``; each
    :meth:`evaluate` writes ``G`` and runs the compiled graph, for the vehicles with a wheelset on
    the bridge only (the others' blocks are zero: every output is linear in their ``G``, which
    vanishes off the bridge). Returned arrays are views that the next call overwrites.
    """

    def __init__(self, p: np.ndarray, n_modes: int):
        self.n_vehicles = p.shape[1]
        self.n_modes = n_modes
        self._p_columns = np.asarray(p, dtype=float)
        self._buffers: dict[tuple, _MappedBuffer] = {}
        n, nv = n_modes, self.n_vehicles
        self._full = {"Kvb": np.zeros((N_FREE, n * nv)), "Cvb": np.zeros((N_FREE, n * nv)), "Pb": np.zeros((n, 3 * N_CONTACT * nv))}

    def _buffer_for(self, vehicles: tuple) -> _MappedBuffer:
        # one buffer per set of active vehicles: a run meets about 2·Nv such sets
        if vehicles not in self._buffers:
            self._buffers[vehicles] = _MappedBuffer(self._p_columns[:, list(vehicles)], self.n_modes)
        return self._buffers[vehicles]

    def evaluate(self, G: np.ndarray) -> dict:
        """Outputs of the mapped coupling for ``G`` (Nv, 12, n): dict name -> array (views).

        Shapes: Kvb, Cvb (15, n·Nv); Mbb, Cbb, Kbb (n, n); Pb (n, 36·Nv); fgb (n, 1).
        """
        active = tuple(int(i) for i in np.flatnonzero(np.any(G != 0.0, axis=(1, 2))))
        if not active:
            active = (0,)  # all zero: any one vehicle gives the zero blocks
        mapped = self._buffer_for(active)
        # column-major (12, n·k) with vehicle-major column blocks
        mapped.G_view[:] = G[list(active)].transpose(1, 2, 0)
        mapped.run()
        blocks = dict(zip(PROJECTED_OUTPUTS, mapped.out))
        if len(active) == self.n_vehicles:
            return blocks
        n, width = self.n_modes, 3 * N_CONTACT
        for name, per_vehicle in (("Kvb", n), ("Cvb", n), ("Pb", width)):
            full = self._full[name]
            full[:] = 0.0
            for j, vehicle in enumerate(active):
                full[:, vehicle * per_vehicle:(vehicle + 1) * per_vehicle] = blocks[name][:, j * per_vehicle:(j + 1) * per_vehicle]
            blocks[name] = full
        return blocks
