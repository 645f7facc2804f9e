"""The one engine problem of every method: the coupled train–bridge system under input sets.

:class:`TrainBridgeProblem` implements the engine's ``LinearSystem`` protocol: the coupled
matrices once per time step (:class:`~tbsym.solve.model.coupled.StepState`), the columns of its
input sets (:mod:`tbsym.solve.excitation.inputs`) side by side and, with ``gravity``, one last
real column under gravity alone, whose response is the deterministic mean.

The gravity column is integrated about the static state u_s at the start (:meth:`start`, the
one gravity-reference solve): its load is ``F_g(t) − K(t)·u_s``, small numbers that stay accurate
in single precision, and the mean is u_s plus its response. Riding along costs one column instead
of a separate run.

Outputs come from the one :class:`~tbsym.solve.model.output_evaluator.OutputEvaluator`:
:meth:`output_rows` for the engine's product, :meth:`input_outputs` for the inputs' own terms,
:meth:`mean_offset` for what the mean adds to the gravity column's outputs.
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.engine.linear_system import OutputMatrices
from tbsym.solve.engine.projected_system import ProjectedCoupling, ProjectedMatrices
from tbsym.solve.model.coupled import StepState, TrainBridgeSystem
from tbsym.solve.model.output_evaluator import OutputEvaluator
from tbsym.vehicle_schema import N_FREE


def projected_coupling(system: TrainBridgeSystem) -> ProjectedCoupling:
    """The engine's view of ``system``: every vehicle a spoke of 15 coordinates, coupled to the
    bridge modes (the hub) only through the deck under its wheelsets, whose contact projection
    ``G`` (12 × n) changes with time."""
    vehicles = np.arange(system.n_vehicle_dof).reshape(system.n_vehicles, N_FREE)
    hub = np.arange(system.n_vehicle_dof, system.n_dof)
    return ProjectedCoupling(system.n_dof, vehicles, hub, system.vehicle_blocks, system.bridge_blocks,
                             system.deck_cross, system.deck_blocks)


def static_state(system: TrainBridgeSystem, step: StepState) -> np.ndarray:
    """u_s (n_dof,): the static equilibrium under gravity at a step (m, rad; modal on the bridge)."""
    return np.linalg.solve(step.matrices.K, system.gravity_load(step.matrices))


class TrainBridgeProblem:
    """Engine problem: ``system`` driven by the concatenated columns of ``input_sets``, then
    (``gravity``) the gravity column (module notes). Loads are complex when an input set is, and
    formed in single precision for an engine run in ``precision`` "single"."""

    def __init__(self, system: TrainBridgeSystem, input_sets, gravity: bool = False, precision: str = "double"):
        self.system = system
        self.n_dof = system.n_dof
        self.input_sets = list(input_sets)
        sizes = [s.n_columns for s in self.input_sets]
        starts = np.cumsum([0] + sizes)
        self.column_slices = [slice(int(a), int(a + n)) for a, n in zip(starts[:-1], sizes)]
        self.n_input_columns = int(starts[-1])
        self.gravity_column = self.n_input_columns if gravity else None
        self.n_columns = self.n_input_columns + int(gravity)
        self.dtype = np.result_type(float, *(getattr(s, "dtype", float) for s in self.input_sets))
        # the engine rounds the loads to its precision: form them there (half the memory traffic)
        self.load_dtype = self.dtype if precision == "double" else \
            np.dtype(np.complex64 if self.dtype.kind == "c" else np.float32)
        self.reference = np.zeros(self.n_dof)  # u_s, set by start()
        self._step: StepState | None = None
        self._projected = projected_coupling(system)
        self._F = None
        self._wheelset_rows = None  # wheelset_input's array for a subset of the vehicles

    # -- the engine's protocol --------------------------------------------------------------
    def at(self, t: float) -> StepState:
        """The :class:`StepState` at t (s), formed once per time."""
        if self._step is None or self._step.t != t:
            self._step = StepState(self.system, t)
        return self._step

    def matrices(self, t: float):
        m = self.at(t).matrices
        return m.M, m.C, m.K

    def projected_matrices(self, t: float) -> ProjectedMatrices:
        """The matrices at t (s) as the vehicles' projections onto the bridge (:func:`projected_coupling`),
        which the engine eliminates without forming the dense ones."""
        return ProjectedMatrices(self._projected, self.at(t).contact.G)

    def start(self, t0: float) -> np.ndarray:
        """Set and return the gravity column's reference u_s: static equilibrium at t0 (s)."""
        self.reference = static_state(self.system, self.at(t0))
        return self.reference

    def loads(self, t: float) -> np.ndarray:
        """Load columns (n_dof, n_columns) at t (s); the array is reused by the next call."""
        step = self.at(t)
        if self._F is None:
            self._F = np.zeros((self.n_dof, self.n_columns), dtype=self.load_dtype)
        F = self._F
        for columns, inputs in zip(self.column_slices, self.input_sets):
            inputs.loads_into(step, F[:, columns])
        if self.gravity_column is not None:
            m = step.matrices
            F[:, self.gravity_column] = self.system.gravity_load(m) - m.stiffness_times(self.reference)
        return F

    # -- inputs as the outputs see them -----------------------------------------------------
    def wheelset_input(self, t: float, vehicles=None):
        """``[w; ẇ; ẅ]`` (Nv, 36, n_columns) of every column at t (s), or None when no input set
        moves the wheelsets by itself. ``vehicles`` (0-based): only their rows are filled (the
        others are not meaningful), and the array is reused by the next such call (the wheel forces of the
        assessed vehicles need theirs alone; forming every vehicle's was most of the assessment's
        cost in a long train)."""
        step = self.at(t)
        parts = [(columns, inputs.wheelset_input(step, vehicles=vehicles))
                 for columns, inputs in zip(self.column_slices, self.input_sets)]
        parts = [(c, p) for c, p in parts if p is not None]
        if not parts:
            return None
        shape = (self.system.n_vehicles, parts[0][1].shape[1], self.n_columns)
        if vehicles is None:
            rows, out = slice(None), np.zeros(shape, dtype=self.dtype)
        else:  # one array for every step
            rows = np.asarray(vehicles, dtype=int)
            if self._wheelset_rows is None or self._wheelset_rows.shape != shape:
                self._wheelset_rows = np.zeros(shape, dtype=self.dtype)
            out = self._wheelset_rows
        for columns, part in parts:
            out[rows, :, columns] = part
        return out

    # -- outputs ----------------------------------------------------------------------------
    def output_rows(self, evaluator: OutputEvaluator):
        """The engine's output rows: constant, or a function of t (s) when they follow the contact."""
        def rows_at(t: float) -> OutputMatrices:
            rows = evaluator.state_rows(self.at(t).contact)
            return OutputMatrices(u_rows=rows[0], v_rows=rows[1], a_rows=rows[2])

        if evaluator.time_varying:
            return rows_at
        rows = evaluator.constant_rows
        return OutputMatrices(u_rows=rows[0], v_rows=rows[1], a_rows=rows[2])

    def input_outputs(self, evaluator: OutputEvaluator, t: float):
        """(n_out, n_columns) what the inputs add to the outputs at t (s), or None (zero)."""
        needs_support = evaluator.has_deck
        needs_wheels = evaluator.has_wheels
        if not (needs_support or needs_wheels):
            return None
        step = self.at(t)
        wheelset = self.wheelset_input(t, vehicles=evaluator.wheel_vehicles) if needs_wheels else None
        y = evaluator.input_part(step.contact, None, wheelset)
        if needs_support:  # over the columns of the input sets that move the foundations only
            for columns, inputs in zip(self.column_slices, self.input_sets):
                motion = inputs.support_motion(step)
                if motion is None:
                    continue
                if y is None:
                    y = np.zeros((evaluator.n_outputs, self.n_columns), dtype=self.dtype)
                y[:, columns] += evaluator.input_part(step.contact, motion, None)
        return y

    def mean_offset(self, evaluator: OutputEvaluator, t: float) -> np.ndarray:
        """(n_out,) what the mean adds to the gravity column's outputs at t (s): the outputs of
        the reference state u_s and the static wheel forces."""
        contact = self.at(t).contact
        return evaluator.state_rows(contact)[0] @ self.reference + evaluator.static(contact)

    def evaluate(self, outputs, t: float, u, v, a) -> np.ndarray:
        """:meth:`values` of a list of :class:`~tbsym.solve.model.response.Output` (its evaluator
        kept for the next call with the same list)."""
        if getattr(self, "_evaluated", (None,))[0] is not outputs:
            self._evaluated = (outputs, OutputEvaluator(self.system, outputs))
        return self.values(self._evaluated[1], t, u, v, a)

    def values(self, evaluator: OutputEvaluator, t: float, u, v, a) -> np.ndarray:
        """(n_out, n_columns) outputs from the full state at t (s); the gravity column's are the
        mean (static part included)."""
        contact = self.at(t).contact
        y = evaluator.values(contact, u, v, a)
        extra = self.input_outputs(evaluator, t)
        if extra is not None:
            y = y + extra
        if self.gravity_column is not None:
            y[:, self.gravity_column] += self.mean_offset(evaluator, t)
        return y
