"""A sweep's base case as the report reads it: parsed, its bridge built and its readings named, once per base TOML."""

from __future__ import annotations

import functools
import tomllib

import numpy as np

from tbsym.solve.model.bridge import build_bridge
from tbsym.solve.config.case import Case, case_from_dict


@functools.lru_cache(maxsize=4)
def base_case(base_toml: str) -> Case:
    """The :class:`~tbsym.solve.config.case.Case` of a sweep's ``base_toml`` (parsed once per base; a Case is frozen)."""
    return case_from_dict(tomllib.loads(base_toml), "base")


def readings_in_effect(base_toml: str) -> dict[str, str]:
    """The value of every reading of :data:`~tbsym.solve.paper.paper_targets.READINGS` in the base case."""
    case = base_case(base_toml)
    lateral = case.earthquake.lateral
    return {
        "ground": case.ground,
        "damping": f"{case.bridge.rayleigh_beta:g}",
        "coherence": f"{case.earthquake.coherence:g}",
        # a design spectrum's tabulated PSD has no filter ratio
        "filter": f"{lateral.omega_f / lateral.omega_g:g}" if hasattr(lateral, "omega_f") else "none (design spectrum)",
        "steady_start": str(case.steady_start).lower(),
        "sources": "+".join(case.sources),
    }


@functools.lru_cache(maxsize=2)
def bridge_model(base_toml: str):
    """The base case's :class:`~tbsym.solve.model.bridge.BridgeModel` (built once per base)."""
    return build_bridge(base_case(base_toml).bridge)


@functools.lru_cache(maxsize=4)
def bridge_modes(base_toml: str) -> tuple[tuple[float, ...], tuple[str, ...]]:
    """Natural frequencies (rad/s) and labels ("lateral", "vertical", …) of the base case's bridge
    (the bridge of :func:`bridge_model`, not built a second time)."""
    bridge = bridge_model(base_toml)
    return tuple(float(w) for w in bridge.omega), tuple(bridge.mode_labels)


def bridge_frequencies(base_toml: str, label: str, count: int = 5) -> np.ndarray:
    """The first ``count`` bridge frequencies (rad/s) of modes labelled ``label``."""
    omega, labels = bridge_modes(base_toml)
    return np.array([w for w, name in zip(omega, labels) if name == label][:count])
