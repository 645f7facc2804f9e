"""The per-step inputs of :func:`~tbsym.solve.engine.engine.newmark` as the step loop takes them:
the loads' coefficients and pattern, and the output blocks, checked against the first step's.

Units: time in s; loads and outputs in the system's own units.
"""

from __future__ import annotations

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.engine.linear_system import FactoredLoad, OutputMatrices, as_factored_load

__all__ = ["load_coefficients", "output_blocks_at", "pattern_of", "real_columns", "step_loads"]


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
