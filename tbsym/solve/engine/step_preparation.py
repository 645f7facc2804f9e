"""What a step of the decoupled Newmark loop needs that depends on its time alone, and the checks
of what the system returns there.

The loads, the matrices (dense, or the projections of a
:class:`~tbsym.solve.engine.projected_system.ProjectedCoupling` system), the output rows and, when
the matrices or the output rows changed, the blocks of the step
(:mod:`~tbsym.solve.engine.decoupled_step`, :mod:`~tbsym.solve.engine.projected_blocks`), in the
order the steps come, in line or one step ahead (:mod:`~tbsym.solve.engine.prefetch`).

Units: time in s, loads in N (or N·m); the system's own units otherwise.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.engine.decoupled_step import BlockFormer
from tbsym.solve.engine.linear_system import FactoredLoad, OutputMatrices, as_factored_load, checked_matrices
from tbsym.solve.engine.prefetch import PREPARED_AHEAD, CallerSlack
from tbsym.solve.engine.projected_blocks import ProjectedBlockFormer
from tbsym.solve.engine.projected_system import ProjectedMatrices, checked_projection

__all__ = ["StepPreparation", "Unformed", "load_coefficients", "output_blocks_at", "pattern_of", "real_columns",
           "step_loads"]


def real_columns(block: np.ndarray, is_complex: bool) -> np.ndarray:
    """(rows × ncols) real/complex -> (rows × ncr) real (re/im interleaved): float32 for a block
    in single precision (complex64, float32), else float64; the caller rounds to its precision."""
    single = np.asarray(block).dtype in (np.complex64, np.float32)
    if is_complex:
        block = np.ascontiguousarray(block, dtype=np.complex64 if single else np.complex128)
        return block.view(np.float32 if single else np.float64)
    return np.ascontiguousarray(block, dtype=np.float32 if single else np.float64)


def load_coefficients(load_t: FactoredLoad, t_now: float, m: int, ncols: int, is_complex: bool) -> np.ndarray:
    """The (m × ncols) coefficients of ``load_t`` as real columns, checked against the first step's."""
    coefficients = load_t.coefficients
    if coefficients.shape != (m, ncols):
        raise InputError(
            f"loads at t = {t_now:.6g} s: coefficient shape {coefficients.shape}: "
            f"expected ({m}, {ncols}) as at the first step"
        )
    if np.iscomplexobj(coefficients) and not is_complex:
        raise InputError(
            f"loads at t = {t_now:.6g} s are complex but the run started real; "
            "return complex loads from the first step"
        )
    return real_columns(coefficients, is_complex)


def pattern_of(load_t: FactoredLoad, t_now: float, n: int, m: int, pattern_is_identity: bool) -> np.ndarray | None:
    """The (n × m) load pattern of ``load_t`` (None: identity), checked against the first step's."""
    if pattern_is_identity:
        if load_t.pattern is not None:
            raise InputError(f"loads at t = {t_now:.6g} s: switched from a plain block to a FactoredLoad")
        return None
    if load_t.pattern is None or load_t.pattern.shape != (n, m):
        raise InputError(f"loads at t = {t_now:.6g} s: pattern must stay a ({n}, {m}) array")
    if not np.all(np.isfinite(load_t.pattern)):
        raise InputError(f"loads at t = {t_now:.6g} s: pattern contains NaN or inf")
    return load_t.pattern


def step_loads(system, t_now: float, n: int, m: int, ncols: int, is_complex: bool, identity: bool):
    """``(coefficients, pattern)`` of the system's loads at ``t_now`` (s), checked against the
    first step's: real columns (m × ncr) and the (n × m) pattern (None: identity)."""
    load = as_factored_load(system.loads(t_now), n, t_now, ncols)
    return load_coefficients(load, t_now, m, ncols, is_complex), pattern_of(load, t_now, n, m, identity)


def output_blocks_at(outputs, t_now: float, n: int, m: int) -> tuple | None:
    """The output blocks ``(Cu, Cv, Ca, D)`` at ``t_now`` (s), or None without outputs."""
    if outputs is None:
        return None
    rows = outputs if isinstance(outputs, OutputMatrices) else outputs(t_now)
    if not isinstance(rows, OutputMatrices):
        raise InputError("outputs must be OutputMatrices or a callable t -> OutputMatrices")
    return rows.blocks(n, m)


class StepPreparation:
    """What a step of the decoupled loop of :func:`~tbsym.solve.engine.engine.newmark` needs that
    depends on its time alone: the load rows, and the blocks when the matrices or the output rows
    changed, in the order the steps come (:mod:`~tbsym.solve.engine.prefetch`).

    ``projected``: take the matrices from ``system.projected_matrices(t)``
    (:class:`~tbsym.solve.engine.projected_system.ProjectedMatrices`, compared by their projections)
    instead of ``system.matrices(t)``; ``first_matrices`` those of the first step (dense, or
    projected). ``rotate``: copy the loads into one of
    :data:`~tbsym.solve.engine.prefetch.PREPARED_AHEAD` buffers (the system's own array is
    reused by its next call), needed when prepared ahead. Prepared ahead, a step hands its
    matrices on unformed (:class:`Unformed`) while the product has time to spare (it waits for
    this step, or lately waited half a formation per step): the product's thread forms them, so
    that the two threads share the work whichever side is the slower."""

    def __init__(self, system, t, dt, outputs, output_blocks, output_terms, gamma, beta, first_matrices,
                 time_invariant, ncols, is_complex, work, ncr, rotate: bool, projected: bool = False):
        self.system, self.t, self.ncols, self.is_complex = system, t, ncols, is_complex
        self.n = int(system.n_dof)
        self.outputs, self.output_blocks, self.output_terms = outputs, output_blocks, output_terms
        self.n_out = 0 if output_blocks is None else output_blocks[0].shape[0]
        self.projected = projected
        self.former = (ProjectedBlockFormer if projected else BlockFormer)(self.n, self.n_out, dt, gamma, beta, work)
        self.time_invariant = time_invariant
        self.matrices_prev = (first_matrices,) if projected else first_matrices  # the former's inputs
        self.blocks_prev = None
        self.formed = False
        self.n_factorisations = 0
        self.buffers = [np.empty((self.n, ncr), dtype=work) for _ in range(PREPARED_AHEAD)] if rotate else None
        self.slack = CallerSlack()  # the product's waits for its steps (prepared ahead)
        self.forming_time = 0.0  # s per formation lately (exponential average)
        self._forming = threading.Lock()

    def form(self, inputs: tuple, output_blocks, t_now: float):
        """The blocks at time t_now (s) of the former's ``inputs`` ((M, C, K), or the projected
        matrices alone), from this thread or the product's: the former's caches compare inputs, so
        its blocks do not depend on which thread formed the step before."""
        with self._forming:
            started = time.perf_counter()
            blocks = self.former.form(*inputs, output_blocks, t_now)
            self.forming_time += 0.2 * (time.perf_counter() - started - self.forming_time)
            return blocks

    def _product_has_time(self) -> bool:
        return self.slack.waiting.is_set() or self.slack.per_step > 0.5 * self.forming_time  # in line: never

    def _matrices(self, t_now: float) -> tuple[tuple, bool]:
        """The former's inputs at t_now (s) and whether they differ from the last step's (copies
        are kept: the system may reuse its arrays)."""
        where = f"matrices at t = {t_now:.6g} s"
        if self.time_invariant and self.formed:
            return self.matrices_prev, False
        if self.projected:
            previous = self.matrices_prev[0]
            matrices = checked_projection(self.system.projected_matrices(t_now), previous.coupling, where)
            changed = not (self.formed and np.array_equal(matrices.G, previous.G))
            if changed:
                self.matrices_prev = (ProjectedMatrices(matrices.coupling, matrices.G.copy()),)
            return (matrices,), changed
        M, C, K = checked_matrices(self.system.matrices(t_now), self.n, where)
        changed = not (self.formed and all(np.array_equal(x, y) for x, y in zip((M, C, K), self.matrices_prev)))
        if changed:
            self.matrices_prev = (M.copy(), C.copy(), K.copy())
        return (M, C, K), changed

    def __call__(self, step: int):
        """``(step, t, loads, blocks or None, output terms or None)`` of a step."""
        system, n, t_now = self.system, self.n, self.t[step]
        loads = step_loads(system, t_now, n, n, self.ncols, self.is_complex, True)[0]
        if self.buffers is not None:
            buffer = self.buffers[step % PREPARED_AHEAD]
            np.copyto(buffer, loads)
            loads = buffer
        inputs, matrices_changed = self._matrices(t_now)
        blocks = self.output_blocks
        outputs_changed = False
        if self.n_out and not isinstance(self.outputs, OutputMatrices):
            blocks = output_blocks_at(self.outputs, t_now, n, n)
            outputs_changed = self.blocks_prev is None or not all(
                np.array_equal(x, y) for x, y in zip(blocks, self.blocks_prev))
        formed = None
        if matrices_changed or outputs_changed:
            if matrices_changed:
                self.n_factorisations += 1
            if self.n_out and not isinstance(self.outputs, OutputMatrices):
                self.blocks_prev = blocks = tuple(x.copy() for x in blocks)
            self.formed = True
            if self._product_has_time():  # it forms the blocks itself,
                formed = Unformed(self.matrices_prev, blocks)  # from copies that no later call changes
            else:
                formed = self.form(inputs, blocks, t_now)
        terms = None if self.output_terms is None else self.output_terms(step, t_now)
        return step, t_now, loads, formed, terms


class Unformed:
    """A step's matrices and output rows whose blocks the product's thread forms
    (:class:`StepPreparation`): ``inputs`` the former's, ``blocks`` the output rows."""

    __slots__ = ("inputs", "blocks")

    def __init__(self, inputs: tuple, blocks):
        self.inputs, self.blocks = inputs, blocks
