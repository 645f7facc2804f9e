"""The linear systems the Newmark engine integrates: system protocol, load and output forms, validation.

:func:`~tbsym.solve.engine.engine.newmark` integrates a :class:`LinearSystem`
``M(t)·ü + C(t)·u̇ + K(t)·u = F(t)`` (dense real matrices, n_dof × n_dof) whose loads are a plain
``(n_dof, ncols)`` block or a :class:`FactoredLoad` ``F = B·P``, and forms the linear outputs of
:class:`OutputMatrices` from its state.

Units: time in s, loads in N (or N·m), displacements in m (or rad), and their rates; any
consistent set works.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np

from tbsym.errors import InputError

__all__ = [
    "LinearSystem",
    "FactoredLoad",
    "ConstantSystem",
    "CallbackSystem",
    "OutputMatrices",
    "checked_matrices",
    "as_factored_load",
]


class FactoredLoad(NamedTuple):
    """Load columns ``F = pattern @ coefficients`` (N).

    pattern: real (n_dof × m), force per unit of each load component.
    coefficients: real or complex (m × ncols), the load components of every column.
    """

    pattern: np.ndarray
    coefficients: np.ndarray


@runtime_checkable
class LinearSystem(Protocol):
    """A linear system ``M(t)ü + C(t)u̇ + K(t)u = F(t)`` with ``ncols`` load columns.

    ``matrices(t)`` returns dense real ``(M, C, K)`` (n_dof × n_dof; kg, N·s/m,
    N/m) at time t (s). ``loads(t)`` returns an ``(n_dof, ncols)`` array (N) or
    a :class:`FactoredLoad`, or None for no load (free vibration: the
    columns are then those of u0/v0); the number of columns (and m) must not
    change over the run. An optional attribute ``time_invariant = True`` lets the
    engine factor once. An optional method ``projected_matrices(t)`` returning
    :class:`~tbsym.solve.engine.projected_system.ProjectedMatrices` (the same matrices as parts
    coupled to a hub through projections) lets the engine eliminate the parts without the dense
    matrices (:mod:`~tbsym.solve.engine.projected_blocks`).
    """

    n_dof: int

    def matrices(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def loads(self, t: float) -> np.ndarray | FactoredLoad: ...


class ConstantSystem:
    """Time-invariant ``(M, C, K)`` (n_dof × n_dof; kg, N·s/m, N/m) with given loads.

    ``loads`` is an ``(n_dof, ncols)`` array (N, constant in time), a
    :class:`FactoredLoad`, a callable ``t -> array | FactoredLoad``, or None
    (free vibration; the columns are those of u0/v0).
    """

    time_invariant = True

    def __init__(self, M, C, K, loads=None):
        self._matrices = checked_matrices((M, C, K), None, "ConstantSystem")
        self.n_dof = self._matrices[0].shape[0]
        self._loads = loads

    def matrices(self, t: float):
        return self._matrices

    def loads(self, t: float):
        if self._loads is None:
            return None
        if callable(self._loads):
            return self._loads(t)
        return self._loads


class CallbackSystem:
    """A system given by callables ``matrices_fn(t) -> (M, C, K)`` and ``loads_fn(t)``.

    ``loads_fn`` may be None (free vibration; the columns are those of u0/v0). ``n_dof`` is read from
    ``matrices_fn(0.0)`` when not given. Set ``time_invariant=True`` only if
    the matrices really never change.
    """

    def __init__(
        self,
        matrices_fn: Callable[[float], tuple],
        loads_fn: Callable[[float], np.ndarray | FactoredLoad] | None = None,
        n_dof: int | None = None,
        time_invariant: bool = False,
    ):
        self._matrices_fn = matrices_fn
        self._loads_fn = loads_fn
        self.n_dof = int(n_dof) if n_dof is not None else np.shape(matrices_fn(0.0)[0])[0]
        self.time_invariant = bool(time_invariant)

    def matrices(self, t: float):
        return self._matrices_fn(t)

    def loads(self, t: float):
        if self._loads_fn is None:
            return None
        return self._loads_fn(t)


@dataclass(frozen=True)
class OutputMatrices:
    """Linear outputs ``y = u_rows·u + v_rows·v + a_rows·a + load_rows·P``.

    Each of ``u_rows``, ``v_rows``, ``a_rows`` is (n_out × n_dof) or None (zero);
    ``load_rows`` (n_out × m) is a direct feed-through of the load coefficients
    ``P`` of a :class:`FactoredLoad` (e.g. a contact force that depends on the
    prescribed irregularity), or None. The unit of y is whatever the rows make
    of m, m/s, m/s² and the load components.
    """

    u_rows: np.ndarray | None = None
    v_rows: np.ndarray | None = None
    a_rows: np.ndarray | None = None
    load_rows: np.ndarray | None = None

    @staticmethod
    def from_stacked(rows: np.ndarray, n_dof: int) -> "OutputMatrices":
        """Split ``Cy`` (n_out × 3·n_dof), acting on ``[u; v; a]``, into its blocks."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 3 * n_dof:
            raise InputError(
                f"output matrix shape {rows.shape}: expected (n_out, 3*n_dof) = (n_out, {3 * n_dof})"
            )
        return OutputMatrices(rows[:, :n_dof], rows[:, n_dof : 2 * n_dof], rows[:, 2 * n_dof :])

    def n_outputs(self) -> int:
        for block in (self.u_rows, self.v_rows, self.a_rows, self.load_rows):
            if block is not None:
                return np.shape(block)[0]
        raise InputError("OutputMatrices: all blocks are None; give at least one of u_rows, v_rows, a_rows")

    def blocks(self, n_dof: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Dense float blocks ``(Cu, Cv, Ca, D)`` with validated shapes."""
        n_out = self.n_outputs()
        result = []
        for name, block, width in (
            ("u_rows", self.u_rows, n_dof),
            ("v_rows", self.v_rows, n_dof),
            ("a_rows", self.a_rows, n_dof),
            ("load_rows", self.load_rows, m),
        ):
            if block is None:
                result.append(np.zeros((n_out, width)))
                continue
            block = np.asarray(block, dtype=float)
            if block.shape != (n_out, width):
                raise InputError(f"OutputMatrices.{name} shape {block.shape}: expected ({n_out}, {width})")
            if not np.all(np.isfinite(block)):
                raise InputError(f"OutputMatrices.{name}: contains NaN or inf; expected finite numbers")
            result.append(block)
        return tuple(result)


def checked_matrices(matrices, n_dof: int | None, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(M, C, K)`` as real float (n_dof × n_dof) arrays (n_dof from M when None), else InputError
    naming ``where``."""
    try:
        M, C, K = matrices
    except (TypeError, ValueError):
        raise InputError(f"{where}: matrices must be a tuple (M, C, K)") from None
    checked = []
    for name, matrix in (("M", M), ("C", C), ("K", K)):
        matrix = np.asarray(matrix)
        if np.iscomplexobj(matrix):
            raise InputError(f"{where}: {name} is complex; expected a real matrix")
        matrix = np.asarray(matrix, dtype=float)
        n = n_dof if n_dof is not None else (matrix.shape[0] if matrix.ndim == 2 else -1)
        if matrix.shape != (n, n):
            raise InputError(f"{where}: {name} shape {matrix.shape}: expected a square ({n}, {n}) matrix")
        if not np.all(np.isfinite(matrix)):
            raise InputError(f"{where}: {name} contains NaN or inf; expected finite numbers")
        checked.append(matrix)
    return tuple(checked)


def as_factored_load(loads, n_dof: int, t: float, ncols: int | None = None) -> FactoredLoad:
    """``loads(t)`` of a :class:`LinearSystem` as a validated :class:`FactoredLoad`; a plain block
    gets the pattern None (identity), free vibration (None) an empty one of ``ncols`` columns."""
    if loads is None:
        if ncols is None:
            raise InputError("free vibration (loads None): give u0 or v0 to fix the number of columns")
        return FactoredLoad(np.zeros((n_dof, 0)), np.zeros((0, ncols)))
    if isinstance(loads, FactoredLoad):
        pattern = np.asarray(loads.pattern)
        if np.iscomplexobj(pattern):
            raise InputError(f"loads at t = {t:.6g} s: pattern is complex; expected a real (n_dof, m) array")
        pattern = np.asarray(pattern, dtype=float)
        coefficients = np.asarray(loads.coefficients)
        if pattern.ndim != 2 or pattern.shape[0] != n_dof:
            raise InputError(f"loads at t = {t:.6g} s: pattern shape {pattern.shape}: expected ({n_dof}, m)")
        if coefficients.ndim != 2 or coefficients.shape[0] != pattern.shape[1]:
            raise InputError(
                f"loads at t = {t:.6g} s: coefficients shape {coefficients.shape}: "
                f"expected ({pattern.shape[1]}, ncols)"
            )
        return FactoredLoad(pattern, coefficients)
    block = np.asarray(loads)
    if block.ndim == 1:
        block = block[:, None]
    if block.ndim != 2 or block.shape[0] != n_dof:
        raise InputError(f"loads at t = {t:.6g} s: shape {block.shape}: expected ({n_dof}, ncols)")
    return FactoredLoad(None, block)  # pattern None = identity
