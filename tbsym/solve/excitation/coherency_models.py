"""Lagged coherency models of spatially varying ground motion: γ(distance, ω), real, γ(0, ω) = 1.

:class:`WavePassage` (γ ≡ 1, the paper), :class:`HarichandranVanmarcke` and :class:`LucoWong`,
and their case-file reader :func:`coherency_from_dict`; any object with the same ``__call__``
serves :class:`tbsym.solve.excitation.coherency.SpatialGroundMotion`. Distances in m, ω in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from tbsym.errors import InputError
from tbsym.validation import Errors, check_keys, check_number, key_path

# ---------------------------------------------------------------------------------------
# Coherency models (lagged coherency: real, γ(0, ω) = 1)
# ---------------------------------------------------------------------------------------


def _broadcast(distance, omega):
    """``|d|`` (m) and ``|ω|`` (rad/s) shaped for a result ``(nω, *distance.shape)``."""
    d = np.abs(np.asarray(distance, dtype=float))
    w = np.abs(np.asarray(omega, dtype=float).ravel())
    return d[None, ...], w.reshape((w.size,) + (1,) * d.ndim)


@dataclass(frozen=True)
class WavePassage:
    """Full coherence: lagged coherency γ ≡ 1 (the paper's model; only the delays x/ve differ)."""

    name = "wave_passage"

    def __call__(self, distance, omega) -> np.ndarray:
        """γ = 1, shape ``(nω, *distance.shape)`` (distance in m, ω in rad/s)."""
        d, w = _broadcast(distance, omega)
        return np.ones(np.broadcast_shapes(d.shape, w.shape))

    def to_dict(self) -> dict:
        return {"model": self.name}


@dataclass(frozen=True)
class HarichandranVanmarcke:
    """Harichandran–Vanmarcke (1986) lagged coherency, fitted to the SMART-1 array (Lotung, Taiwan).

    R. S. Harichandran and E. H. Vanmarcke, "Stochastic variation of earthquake ground motion
    in space and time", J. Eng. Mech. (ASCE) 112(2), 154–174, 1986:

        γ(d, ω) = A·exp(−2d(1 − A + αA)/(α·θ(ω))) + (1 − A)·exp(−2d(1 − A + αA)/θ(ω)),
        θ(ω) = k·[1 + (ω/ω0)^b]^(−1/2),

    d the distance (m), ω in rad/s. Defaults: the paper's fit to Event 20, A = 0.736,
    α = 0.147, k = 5210 m, ω0 = 6.85 rad/s, b = 2.78 (as quoted, e.g., in A. Zerva, *Spatial
    Variation of Seismic Ground Motions*, CRC Press 2009). Allowed: 0 ≤ A ≤ 1, 0 < α ≤ 1,
    k > 0 (m), ω0 > 0 (rad/s), b > 0. γ(0, ω) = 1; for fixed ω a positive mix of exponential
    kernels of d, hence positive definite.
    """

    A: float = 0.736
    alpha: float = 0.147
    k: float = 5210.0
    omega0: float = 6.85
    b: float = 2.78

    name = "harichandran_vanmarcke"
    limits = {
        "A": dict(minimum=0.0, maximum=1.0),
        "alpha": dict(minimum=0.0, maximum=1.0, include_minimum=False),
        "k": dict(minimum=0.0, include_minimum=False),
        "omega0": dict(minimum=0.0, include_minimum=False),
        "b": dict(minimum=0.0, include_minimum=False),
    }

    def __post_init__(self):
        for field, limits in self.limits.items():
            object.__setattr__(self, field, check_number(field, getattr(self, field), **limits))

    def correlation_distance(self, omega) -> np.ndarray:
        """θ(ω) = k·[1 + (|ω|/ω0)^b]^(−1/2), m, at ω (rad/s)."""
        w = np.abs(np.asarray(omega, dtype=float))
        return self.k / np.sqrt(1.0 + (w / self.omega0) ** self.b)

    def __call__(self, distance, omega) -> np.ndarray:
        """γ(d, ω), shape ``(nω, *distance.shape)`` (distance in m, ω in rad/s)."""
        d, w = _broadcast(distance, omega)
        theta = self.correlation_distance(w)
        scale = 2.0 * d * (1.0 - self.A + self.alpha * self.A)
        return self.A * np.exp(-scale / (self.alpha * theta)) + (1.0 - self.A) * np.exp(-scale / theta)

    def to_dict(self) -> dict:
        return {"model": self.name, "A": self.A, "alpha": self.alpha, "k": self.k, "omega0": self.omega0, "b": self.b}


@dataclass(frozen=True)
class LucoWong:
    """Luco–Wong (1986) lagged coherency: ``γ(d, ω) = exp(−(α·ω·d)²)``.

    J. E. Luco and H. L. Wong, "Response of a rigid foundation to a spatially random ground
    motion", Earthquake Eng. Struct. Dyn. 14(6), 891–908, 1986; α = μ/v_s (s/m) is the
    incoherence parameter (μ the relative scattering, v_s the shear-wave velocity of the
    medium), typically 2e-4 … 2e-3 s/m. Allowed: 0 ≤ α ≤ 0.01 s/m (0 is full coherence; the
    upper limit catches a parameter given in the wrong unit). A Gaussian kernel of d: positive
    definite.
    """

    alpha: float

    name = "luco_wong"
    limits = {"alpha": dict(minimum=0.0, maximum=1e-2)}

    def __post_init__(self):
        object.__setattr__(self, "alpha", check_number("alpha", self.alpha, **self.limits["alpha"]))

    def __call__(self, distance, omega) -> np.ndarray:
        """γ(d, ω), shape ``(nω, *distance.shape)`` (distance in m, ω in rad/s)."""
        d, w = _broadcast(distance, omega)
        return np.exp(-np.square(self.alpha * w * d))

    def to_dict(self) -> dict:
        return {"model": self.name, "alpha": self.alpha}


#: Coherency models by case-file name, with their parameter keys.
COHERENCY_MODELS = {
    WavePassage.name: (WavePassage, ()),
    HarichandranVanmarcke.name: (HarichandranVanmarcke, tuple(HarichandranVanmarcke.limits)),
    LucoWong.name: (LucoWong, tuple(LucoWong.limits)),
}


def coherency_from_dict(value, where: str = "coherency"):
    """A coherency model from a case-file value: a model name, or a table ``{model = …, <parameters>}``.

    Models: "wave_passage" (no parameters), "harichandran_vanmarcke" (A, alpha, k in m, omega0
    in rad/s, b; defaults: Event 20 of the 1986 paper), "luco_wong" (alpha in s/m, required).
    Errors name the key by its path, ``where.alpha``, or ``where`` itself for a bare name.
    """
    names = ", ".join(COHERENCY_MODELS)
    if isinstance(value, str):
        if value not in COHERENCY_MODELS:
            raise InputError(f"{where} = {value!r}: expected a model name, one of {names}, or a table with key 'model'")
        value = {"model": value}
    if not isinstance(value, Mapping) or "model" not in value:
        raise InputError(f"{where} = {value!r}: expected a model name ({names}) or a table with key 'model'")
    model = value["model"]
    if not isinstance(model, str) or model not in COHERENCY_MODELS:
        raise InputError(f"{key_path(where, 'model')} = {model!r}: expected one of {names}")
    cls, keys = COHERENCY_MODELS[model]
    check_keys(value, ("model",) + keys, where)
    if cls is LucoWong and "alpha" not in value:
        raise InputError(f"{key_path(where, 'alpha')}: missing key, the incoherence parameter (s/m, typically "
                         "2e-4 … 2e-3) of model 'luco_wong'")
    problems = Errors()
    parameters = {k: problems.check(check_number, key_path(where, k), value[k], **cls.limits[k])
                  for k in keys if k in value}
    problems.raise_if_any()
    return cls(**parameters)
