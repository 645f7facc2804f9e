"""Trains: an ordered list of vehicle types running at constant speed, and their wheelset positions.

The front of the train starts ``lead_in`` metres before the bridge's left end at t = 0 (the paper:
50 m) and runs along +x at speed ``V``. Vehicles are coupled end to end (coupling gaps from the
vehicle lengths of Table 2).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.model.defaults import CHINA_STAR
from tbsym.solve.model.vehicle import VehicleType, load_vehicle
from tbsym.vehicle_schema import N_WHEELSETS


@dataclass(frozen=True)
class Train:
    """A train of vehicles, front first; an empty train (the bridge alone) is valid."""

    vehicles: tuple[VehicleType, ...]
    speed: float  # m/s
    lead_in: float = 50.0  # m between the train front and the bridge's left end at t = 0

    def __post_init__(self):
        if not (np.isfinite(self.speed) and self.speed > 0):
            raise InputError(f"train.speed = {self.speed!r}: expected a finite speed > 0 (m/s)")
        if not (np.isfinite(self.lead_in) and self.lead_in >= 0):
            raise InputError(f"train.lead_in = {self.lead_in!r}: expected a finite distance >= 0 (m)")

    @classmethod
    def from_names(cls, names, speed: float, lead_in: float = 50.0) -> "Train":
        """A train from vehicle names or vehicle file paths (each loaded once)."""
        loaded: dict[str, VehicleType] = {}
        vehicles = []
        for name in names:
            if name not in loaded:
                loaded[name] = load_vehicle(name)
            vehicles.append(loaded[name])
        return cls(tuple(vehicles), float(speed), float(lead_in))

    @classmethod
    def china_star(cls, speed: float = 180 / 3.6, lead_in: float = 50.0) -> "Train":
        """The paper's China-Star train: locomotive, 9 passenger coaches, locomotive."""
        return cls.from_names(CHINA_STAR, speed, lead_in)

    @property
    def n_vehicles(self) -> int:
        return len(self.vehicles)

    @property
    def length(self) -> float:
        """Overall train length (m)."""
        return float(sum(v.length for v in self.vehicles))

    @cached_property
    def centre_setback(self) -> np.ndarray:
        """Distance (m) of each car-body centre behind the train front, (n_vehicles,)."""
        lengths = np.array([v.length for v in self.vehicles])
        return np.cumsum(lengths) - lengths / 2

    @cached_property
    def wheelset_setback(self) -> np.ndarray:
        """Distance (m) of each wheelset behind the train front, (n_vehicles, 4), front first."""
        if not self.vehicles:
            return np.zeros((0, N_WHEELSETS))
        offsets = np.array([v.wheelset_offsets for v in self.vehicles])
        return self.centre_setback[:, None] - offsets

    @property
    def wheelset_lag(self) -> np.ndarray:
        """Time lag (s) of each wheelset behind the first one, (n_vehicles, 4): t_q of Eq. (33)."""
        return (self.wheelset_setback - self.wheelset_setback.min(initial=0.0)) / self.speed

    def wheelset_x(self, t) -> np.ndarray:
        """Wheelset positions x (m) from the bridge's left end at times ``t`` (s): (*t.shape, n_vehicles, 4)."""
        t = np.asarray(t, dtype=float)
        return self.speed * t[..., None, None] - self.lead_in - self.wheelset_setback

    def time_to_clear(self, bridge_length: float) -> float:
        """Time (s) at which the last wheelset leaves a bridge of ``bridge_length`` (m)."""
        last = self.wheelset_setback.max(initial=0.0)
        return (self.lead_in + bridge_length + last) / self.speed
