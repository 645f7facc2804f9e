"""The in-place dense kernels of the Newmark step loop (numpy's BLAS pool only).

Every kernel uses numpy (``np.matmul``, ``np.linalg.inv``, element-wise updates), never
``scipy.linalg``: the two bundle separate OpenBLAS thread pools, and alternating between them
every step makes them wait for each other (see :mod:`tbsym.solve.engine.engine`).
"""

from __future__ import annotations

import numpy as np

from tbsym.errors import InputError

__all__ = [
    "explicit_inverse",
    "gemm",
    "chunk_scratch",
    "axpy",
    "advance_predictors",
    "advance_held_predictors",
    "COMPLEX_OF",
    "state_view",
]


def explicit_inverse(A: np.ndarray, t: float, name: str = "effective matrix M + γΔt·C + βΔt²·K") -> np.ndarray:
    """Explicit inverse (numpy's LAPACK: the same thread pool as the products)."""
    try:
        return np.linalg.inv(A)
    except np.linalg.LinAlgError:
        raise InputError(f"{name} is singular at t = {t:.6g} s; check M(t) (and Δt)") from None


def gemm(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a @ b`` in place (numpy's BLAS)."""
    np.matmul(a, b, out=out)


_CHUNK_ELEMENTS = 131072  # per chunk of the element-wise updates: the temporary (512 KB in float32) stays in
# a core's L2 cache, in few enough chunks that the calls cost little (measured best at n = 225)


def chunk_scratch(n_rows: int, n_columns: int, dtype) -> np.ndarray:
    """Temporary for row-chunked element-wise updates of (n_rows × n_columns) blocks."""
    return np.empty((max(1, min(n_rows, _CHUNK_ELEMENTS // max(n_columns, 1))), n_columns), dtype=dtype)


def axpy(alpha: float, x: np.ndarray, y: np.ndarray, scratch: np.ndarray) -> None:
    """``y += alpha·x`` in place, by row chunks so that the temporary stays in cache.

    Element-wise numpy, not BLAS axpy: scipy's BLAS is a second OpenBLAS
    thread pool (see the module docstring of :mod:`tbsym.solve.engine.engine`).
    """
    for first in range(0, y.shape[0], scratch.shape[0]):
        rows = slice(first, first + scratch.shape[0])
        part = scratch[: y[rows].shape[0]]
        np.multiply(x[rows], alpha, out=part)
        np.add(y[rows], part, out=y[rows])


def advance_predictors(a: np.ndarray, V: np.ndarray, U: np.ndarray, dt: float, extra_u: float,
                       scratch: np.ndarray) -> None:
    """``ṽ += Δt·a; ũ += Δt·ṽ + extra_u·a`` in place, row chunk by row chunk (one pass)."""
    for first in range(0, V.shape[0], scratch.shape[0]):
        rows = slice(first, first + scratch.shape[0])
        part = scratch[: V[rows].shape[0]]
        np.multiply(a[rows], dt, out=part)
        np.add(V[rows], part, out=V[rows])
        np.multiply(V[rows], dt, out=part)
        np.add(U[rows], part, out=U[rows])
        if extra_u != 0.0:
            np.multiply(a[rows], extra_u, out=part)
            np.add(U[rows], part, out=U[rows])


def advance_held_predictors(a_held: np.ndarray, V_held: np.ndarray, U: np.ndarray, extra_u: float) -> None:
    """``V_held += a_held; U += V_held + extra_u·a_held`` in place, row chunk by row chunk (each
    chunk of ``V_held`` still in cache when ``U`` reads it): the predictors of the next step when
    the velocity predictor is held as ``Δt·ṽ`` and the product gives ``Δt²·a``
    (:mod:`~tbsym.solve.engine.decoupled_step`); ``extra_u`` = γ − ½."""
    rows_per_chunk = max(1, _HELD_CHUNK_ELEMENTS // max(V_held.shape[-1], 1))
    for first in range(0, V_held.shape[0], rows_per_chunk):
        rows = slice(first, first + rows_per_chunk)
        np.add(V_held[rows], a_held[rows], out=V_held[rows])
        np.add(U[rows], V_held[rows], out=U[rows])
        if extra_u != 0.0:
            U[rows] += extra_u * a_held[rows]


_HELD_CHUNK_ELEMENTS = 32768  # the three chunks of an addition pass stay in a core's L2 cache


COMPLEX_OF = {np.float32: np.complex64, np.float64: np.complex128}


def state_view(block: np.ndarray, is_complex: bool) -> np.ndarray:
    """Read-only view of a real (rows × ncr) block, as complex (rows × ncols) when ``is_complex``."""
    view = block.view(COMPLEX_OF[block.dtype.type]) if is_complex else block.view()
    view.flags.writeable = False
    return view
