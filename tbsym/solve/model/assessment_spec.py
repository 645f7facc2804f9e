"""The ``[assessment]`` specification of a case: what is assessed, its limits, the contact outputs it needs.

:class:`Assessment` is what a case asks to be assessed beside the SDs; the post-processing that
assesses a result is :mod:`tbsym.solve.post.assessment`. For every assessed vehicle N (1-based) and
wheel ``w{j}{l}{side}`` (bogie j, wheelset l, Left or Right: :data:`~tbsym.vehicle_schema.WHEELS`),
the solver appends the outputs ``vehicle{N}.{wheel}.{kind}`` (:func:`contact_output_name`), with
the kinds :data:`CONTACT_KINDS`:

- ``vertical_force`` P (N, positive pressing the rail down; its mean is the static wheel load plus
  the gravity response). The static wheel load P0 is the mean at the first time step.
- ``lateral_force`` Q (N, the whole axle's lateral force attributed to that wheel, positive when
  it pushes that wheel's rail outward).
- ``derailment_margin`` D = Q − c·P (N), c = :attr:`Assessment.derailment_limit`.

This module imports nothing of the solver's results, so that the case reader and the responses
can take the specification from it.

Default limits and where they come from
---------------------------------------
- ``derailment_limit`` c = 0.8 (:data:`DEFAULT_DERAILMENT_LIMIT`): the limit of the derailment
  quotient Y/Q (= our Q/P) of EN 14363:2016 (Railway applications — Testing and simulation for
  the acceptance of running characteristics of railway vehicles), ``(Y/Q)lim = 0.8`` for running
  safety in curves of radius R ≥ 250 m; the same value is the derailment-coefficient limit that
  the Chinese high-speed railway design code TB 10621-2014 sets for train–bridge dynamic
  analysis. **Not verified here**: the standards' texts were not available to this toolkit's
  authors, so the clause numbers are not given and the values rest on secondary sources.
- ``unloading_limit`` u = 0.6 (:data:`DEFAULT_UNLOADING_LIMIT`): the wheel-load reduction rate
  ΔP/P limit of GB 5599-85 (its "safety" value; the "allowable" value is 0.65) and of
  TB 10621-2014. EN 14363's ``ΔQ/Q0 ≤ 0.6`` is a different quantity (the quasi-static wheel
  unloading of the twist test), not a limit of the dynamic unloading. **Not verified here**
  either, for the same reason.
- Sperling grades: GB 5599-85 passenger-coach grades as :mod:`tbsym.solve.post.comfort` cites them
  (< 2.5 excellent, < 2.75 good, < 3.0 acceptable); they are passenger-coach grades and are
  printed as such for every vehicle, locomotives included.
- ISO 2631-1:1997 weightings (Annex A) and likely reactions (Annex C.2.3), as
  :mod:`tbsym.solve.post.comfort` cites them.
- :data:`~tbsym.solve.post.assessment.SPERLING_RECORD_LENGTH` = 5 s is :func:`tbsym.solve.post.comfort.sperling_index`'s default,
  our choice, not a value of GB 5599-85.

Units: forces N, output levels in the output's unit, limits dimensionless.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tbsym.validation import Errors, InputError, check_boolean, check_number
from tbsym.vehicle_schema import WHEELS

__all__ = [
    "Assessment",
    "CONTACT_KINDS",
    "ASSESSMENT_KEYS",
    "DEFAULT_DERAILMENT_LIMIT",
    "DEFAULT_UNLOADING_LIMIT",
    "contact_output_name",
]

#: Contact outputs per wheel: P (N), Q (N), D = Q − c·P (N).
CONTACT_KINDS = ("vertical_force", "lateral_force", "derailment_margin")
#: Keys of the ``[assessment]`` table of a case file.
ASSESSMENT_KEYS = ("enabled", "vehicles", "derailment_limit", "unloading_limit", "thresholds", "comfort")
#: (Y/Q)lim of EN 14363:2016 / derailment coefficient limit of TB 10621-2014 (module notes: unverified).
DEFAULT_DERAILMENT_LIMIT = 0.8
#: ΔP/P limit of GB 5599-85 ("safety") and TB 10621-2014 (module notes: unverified).
DEFAULT_UNLOADING_LIMIT = 0.6


@dataclass(frozen=True)
class Assessment:
    """What `tbsym run` assesses beside the SDs (module notes), from the ``[assessment]`` table.

    ``vehicles``: 0-based indices of the vehicles whose wheel–rail forces are assessed (the
    solver appends their contact outputs); ``derailment_limit`` c of Q/P (dimensionless, > 0);
    ``unloading_limit`` u of ΔP/P0 (0 < u < 1); ``thresholds``: output name → level b in the
    output's unit (> 0), assessed as |y| > b; ``comfort``: rate the car bodies' accelerations;
    ``enabled``: False turns everything off (then ``vehicles`` is empty).
    """

    vehicles: tuple[int, ...] = (0,)
    derailment_limit: float = DEFAULT_DERAILMENT_LIMIT
    unloading_limit: float = DEFAULT_UNLOADING_LIMIT
    thresholds: dict[str, float] = field(default_factory=dict)
    comfort: bool = True
    enabled: bool = True

    def __post_init__(self):
        errors = Errors()
        vehicles = tuple(self.vehicles)
        if any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0 for v in vehicles) \
                or len(set(vehicles)) != len(vehicles):
            errors.add(f"assessment.vehicles = {self.vehicles!r}: expected distinct 0-based vehicle indices")
        positive = dict(minimum=0.0, include_minimum=False)
        derailment = errors.delegate(check_number, "assessment.derailment_limit", self.derailment_limit, **positive)
        unloading = errors.delegate(check_number, "assessment.unloading_limit", self.unloading_limit,
                                    minimum=0.0, maximum=1.0, include_minimum=False, include_maximum=False)
        thresholds = {}
        if isinstance(self.thresholds, dict):
            thresholds = {str(name): errors.delegate(check_number, f"assessment.thresholds.{name}", level, **positive)
                          for name, level in self.thresholds.items()}
        else:
            errors.add(f"assessment.thresholds = {self.thresholds!r}: expected a table of output = level")
        for name in ("comfort", "enabled"):
            errors.delegate(check_boolean, f"assessment.{name}", getattr(self, name))
        errors.raise_if_any()
        object.__setattr__(self, "vehicles", tuple(int(v) for v in vehicles) if self.enabled else ())
        object.__setattr__(self, "derailment_limit", derailment)
        object.__setattr__(self, "unloading_limit", unloading)
        object.__setattr__(self, "thresholds", thresholds)

    def contact_outputs(self) -> tuple[str, ...]:
        """Names of the contact outputs the solver appends for the assessed vehicles."""
        return tuple(contact_output_name(v, w, k) for v in self.vehicles for w in WHEELS for k in CONTACT_KINDS)


def contact_output_name(vehicle: int, wheel: str, kind: str) -> str:
    """``vehicle{N}.{wheel}.{kind}`` of the 0-based ``vehicle`` (N = vehicle + 1)."""
    if wheel not in WHEELS or kind not in CONTACT_KINDS:
        raise InputError(f"contact output: wheel {wheel!r} / kind {kind!r}: allowed {WHEELS} / {CONTACT_KINDS}")
    return f"vehicle{int(vehicle) + 1}.{wheel}.{kind}"
