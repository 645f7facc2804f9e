"""A ground-acceleration PSD given as a table, with the interface ``GroundMotion`` asks of a spectrum.

:class:`GroundMotion <tbsym.solve.excitation.ground_motion.GroundMotion>`, the spatial
earthquake (:mod:`tbsym.solve.excitation.coherency`) and their samplers use of a component's
spectrum exactly: ``psd(ω)`` (two-sided, even in ω), ``variance(band)`` (the peak factor and
``target_pga``) and ``scaled(factor)`` (``target_pga``, site scaling). :class:`TabulatedPSD`
offers these for a PSD known at nodes, e.g. the spectrum-compatible PSD of
:func:`tbsym.solve.excitation.spectrum_compatible.spectrum_compatible_psd`: log-log linear
between the nodes and zero outside them, the rule of ``SpectrumCompatiblePSD.psd`` (so the
earthquake sees exactly that PSD).

Units: ω in rad/s, the density two-sided in (m/s²)²·s/rad = m²/s³.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError
from tbsym.validation import check_number

_QUANTITY_POWER = {"acceleration": 0, "velocity": -2, "displacement": -4}


def log_log_psd(nodes: np.ndarray, density: np.ndarray, omega) -> np.ndarray:
    """A PSD tabulated at increasing ``nodes`` (rad/s, > 0) read at ``omega`` (rad/s, any shape,
    even in ω): straight lines in log ω – log S between nodes, zero outside them; the unit of
    ``density``."""
    w = np.abs(np.asarray(omega, dtype=float))
    inside = (w >= nodes[0]) & (w <= nodes[-1])
    clipped = np.clip(w, nodes[0], nodes[-1])
    values = np.exp(np.interp(np.log(clipped), np.log(nodes), np.log(density)))
    return np.where(inside, values, 0.0)


@dataclass(frozen=True, eq=False)
class TabulatedPSD:
    """A two-sided PSD table: ``omega`` (rad/s, increasing, > 0) and ``density`` (m²/s³, > 0).

    ``label`` says where it comes from (printed in outputs).
    """

    omega: np.ndarray
    density: np.ndarray
    label: str = "tabulated PSD"

    def __post_init__(self):
        w = np.asarray(self.omega, dtype=float)
        g = np.asarray(self.density, dtype=float)
        if w.ndim != 1 or w.size < 2 or g.shape != w.shape or not np.all(np.isfinite(w)) \
                or not np.all(np.isfinite(g)) or np.any(w <= 0.0) or np.any(np.diff(w) <= 0.0) or np.any(g <= 0.0):
            raise InputError(f"{self.label}: expected increasing frequencies > 0 (rad/s) and densities > 0 "
                             "(m²/s³), one each")
        object.__setattr__(self, "omega", w.copy())
        object.__setattr__(self, "density", g.copy())

    def psd(self, omega) -> np.ndarray:
        """Two-sided PSD (m²/s³) at ``omega`` (rad/s, any shape, even in ω); zero outside the nodes."""
        return log_log_psd(self.omega, self.density, omega)

    def scaled(self, factor: float) -> "TabulatedPSD":
        """Same shape, density × ``factor`` (> 0, dimensionless)."""
        factor = check_number("factor", factor, minimum=0.0, include_minimum=False)
        return TabulatedPSD(self.omega, self.density * factor, self.label)

    def variance(self, band=None, quantity: str = "acceleration") -> float:
        """``2∫ S(ω)·ω^p dω`` over ``band`` (rad/s; None: the nodes' range), p = 0, −2, −4 for
        "acceleration" (m²/s⁴), "velocity" (m²/s²), "displacement" (m²)."""
        from scipy.integrate import quad

        if quantity not in _QUANTITY_POWER:
            raise InputError(f"quantity = {quantity!r}: expected one of {', '.join(_QUANTITY_POWER)}")
        power = _QUANTITY_POWER[quantity]
        low, high = (self.omega[0], self.omega[-1]) if band is None else band
        low, high = max(float(low), self.omega[0]), min(float(high), self.omega[-1])
        if not low < high:
            return 0.0
        edges = np.concatenate([[low], self.omega[(self.omega > low) & (self.omega < high)], [high]])
        total = 0.0
        for a, b in zip(edges[:-1], edges[1:]):  # smooth on each log-log piece: quad per piece
            total += quad(lambda w: float(self.psd(w)) * w**power, a, b, epsrel=1e-10)[0]
        return 2.0 * total

    def __eq__(self, other) -> bool:  # by value: two reads of one case give equal motions
        if not isinstance(other, TabulatedPSD):
            return NotImplemented
        return (self.label == other.label and np.array_equal(self.omega, other.omega)
                and np.array_equal(self.density, other.density))

    __hash__ = None

    def to_dict(self) -> dict:
        """Plain values for results metadata."""
        return {"label": self.label, "omega_rad_s": self.omega.tolist(), "density_m2_s3": self.density.tolist()}

    def __repr__(self) -> str:
        return f"TabulatedPSD({self.label!r}, {self.omega.size} nodes on [{self.omega[0]:g}, {self.omega[-1]:g}] rad/s)"
