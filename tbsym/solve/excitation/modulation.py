"""The earthquake's uniform modulation function ge(t) of Eq. (8), and the stationary ge ≡ 1.

:class:`Modulation` (Eq. 8) and :class:`Unmodulated` (for checks).

See docs/model.md §5; the earthquake that uses it is :class:`tbsym.solve.excitation.ground_motion.GroundMotion`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.model.defaults import EARTHQUAKE as _EARTHQUAKE
from tbsym.validation import Errors, check_keys, check_number, key_path


#: Ranges of the modulation parameters (tb also below tc): s, s, 1/s.
MODULATION_LIMITS = {
    "tb": dict(minimum=0.0),
    "tc": dict(minimum=0.0, allow_infinite=True),
    "c": dict(minimum=0.0),
}


@dataclass(frozen=True)
class Modulation:
    """Uniform modulation function of Eq. (8), dimensionless, of time t (s).

    ``ge = 0`` for t < 0, ``(t/tb)²`` for 0 ≤ t < tb, 1 for tb ≤ t < tc,
    ``exp(−c (t − tc))`` for t ≥ tc. Allowed: 0 ≤ tb < tc (s, tc may be inf), c ≥ 0 (1/s).
    """

    tb: float = _EARTHQUAKE["modulation"]["tb"]  # defaults: tbsym.solve.model.defaults
    tc: float = _EARTHQUAKE["modulation"]["tc"]
    c: float = _EARTHQUAKE["modulation"]["c"]

    def __post_init__(self):
        tb, tc, c = (check_number(key, getattr(self, key), **MODULATION_LIMITS[key]) for key in MODULATION_LIMITS)
        if not tb < tc:
            raise InputError(f"tb = {self.tb!r}: expected 0 <= tb < tc = {self.tc!r}")
        object.__setattr__(self, "tb", tb)
        object.__setattr__(self, "tc", tc)
        object.__setattr__(self, "c", c)

    @classmethod
    def from_dict(cls, d, where: str = "modulation") -> "Modulation":
        """From a table with optional keys tb, tc (s) and c (1/s); errors name ``where.key``."""
        check_keys(d, tuple(MODULATION_LIMITS), where)
        problems = Errors()
        values = {key: problems.check(check_number, key_path(where, key), d[key], **limits)
                  for key, limits in MODULATION_LIMITS.items() if key in d}
        problems.raise_if_any()
        tb, tc = values.get("tb", cls.tb), values.get("tc", cls.tc)
        if not tb < tc:
            name, value = ("tb", d["tb"]) if "tb" in d else ("tc", d["tc"])
            raise InputError(f"{key_path(where, name)} = {value!r}: expected 0 <= tb < tc (tb = {tb:g} s, "
                             f"tc = {tc:g} s)")
        return cls(**values)

    @property
    def ends(self) -> bool:
        """True when the envelope dies out (finite tc and a decay c > 0), so a record under it
        has an end: see :meth:`end`."""
        return math.isfinite(self.tc) and self.c > 0.0

    def end(self) -> float:
        """Time (s) after which the envelope stays below 1 %: tc + ln(100)/c (needs :attr:`ends`)."""
        return self.tc + math.log(100.0) / self.c

    def _rise_decay(self, t):
        t = np.asarray(t, dtype=float)
        if self.tb > 0.0:
            rise = (np.clip(t, 0.0, self.tb) / self.tb) ** 2
        else:
            rise = (t >= 0.0).astype(float)
        # max(t − tc, 0) keeps tc = inf and c = 0 free of inf·0
        decay = np.exp(-self.c * np.maximum(t - self.tc, 0.0))
        return t, rise, decay

    def __call__(self, t) -> np.ndarray:
        """ge(t), dimensionless, same shape as ``t`` (s)."""
        _, rise, decay = self._rise_decay(t)
        return rise * decay

    def derivative(self, t) -> np.ndarray:
        """dge/dt (1/s) at ``t`` (s); the PEM convention (Eq. 29) and the samples neglect it."""
        t, rise, decay = self._rise_decay(t)
        if self.tb > 0.0:
            d_rise = np.where((t > 0.0) & (t < self.tb), 2.0 * t / self.tb**2, 0.0)
        else:
            d_rise = np.zeros_like(t)
        d_decay = np.where(t > self.tc, -self.c * decay, 0.0)
        return d_rise * decay + rise * d_decay


@dataclass(frozen=True)
class Unmodulated:
    """ge ≡ 1 at every time, negative ones included: the stationary process (for checks)."""

    def __call__(self, t) -> np.ndarray:
        return np.ones_like(np.asarray(t, dtype=float))

    def derivative(self, t) -> np.ndarray:
        return np.zeros_like(np.asarray(t, dtype=float))
