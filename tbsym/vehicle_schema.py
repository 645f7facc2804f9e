"""Names shared by the derivation and the solver: the vehicle layout, its parameters and coordinates.

Pure data, no SymPy and no NumPy, so both ``tbsym.derive`` and ``tbsym.solve``
import it. The order of ``PARAMETERS`` is the order of the parameter vector ``p``
that every generated vehicle function takes. Every count of the layout (bodies, wheelsets,
coordinates, wheels) is defined here and nowhere else.
"""

from __future__ import annotations

from typing import NamedTuple

#: Name of the vehicle layout: the paper's 27-coordinate vehicle (car body, two bogies, four
#: wheelsets). Every generated function of the layout is named ``{MODEL}_{what}`` (acados'
#: convention), so a second layout's functions can sit beside these in ``tbsym/generated``.
MODEL = "vehicle27"


def generated_name(what: str, model: str = MODEL) -> str:
    """Name of the generated function ``what`` of a layout, e.g. ``vehicle27_free_mck``."""
    return f"{model}_{what}"


class Parameter(NamedTuple):
    key: str  # key in a vehicle TOML file
    symbol: str  # SymPy / CasADi symbol name
    unit: str  # SI unit of the value held in p
    description: str
    in_matrices: bool  # enters the derived matrices (False: kinematics only)


# Table 2 of the paper. Springs and dampers are per side; both sides act.
PARAMETERS: tuple[Parameter, ...] = (
    Parameter("car_body_mass", "M_c", "kg", "mass of car body Mc", True),
    Parameter("car_body_roll_inertia", "J_c_roll", "kg*m^2", "roll mass moment of car body", True),
    Parameter("car_body_pitch_inertia", "J_c_pitch", "kg*m^2", "pitch mass moment of car body", True),
    Parameter("car_body_yaw_inertia", "J_c_yaw", "kg*m^2", "yaw mass moment of car body", True),
    Parameter("bogie_mass", "M_t", "kg", "mass of bogie Mt", True),
    Parameter("bogie_roll_inertia", "J_t_roll", "kg*m^2", "roll mass moment of bogie", True),
    Parameter("bogie_pitch_inertia", "J_t_pitch", "kg*m^2", "pitch mass moment of bogie", True),
    Parameter("bogie_yaw_inertia", "J_t_yaw", "kg*m^2", "yaw mass moment of bogie", True),
    Parameter("wheelset_mass", "M_w", "kg", "mass of wheelset Mw", True),
    Parameter("wheelset_roll_inertia", "J_w", "kg*m^2", "roll mass moment of wheelset Jw", True),
    Parameter("primary_vertical_stiffness", "k_v1", "N/m", "primary vertical stiffness per side", True),
    Parameter("primary_lateral_stiffness", "k_h1", "N/m", "primary lateral stiffness per side", True),
    Parameter("secondary_vertical_stiffness", "k_v2", "N/m", "secondary vertical stiffness per side", True),
    Parameter("secondary_lateral_stiffness", "k_h2", "N/m", "secondary lateral stiffness per side", True),
    Parameter("primary_vertical_damping", "c_v1", "N*s/m", "primary vertical damping per side", True),
    Parameter("primary_lateral_damping", "c_h1", "N*s/m", "primary lateral damping per side", True),
    Parameter("secondary_vertical_damping", "c_v2", "N*s/m", "secondary vertical damping per side", True),
    Parameter("secondary_lateral_damping", "c_h2", "N*s/m", "secondary lateral damping per side", True),
    Parameter("bogie_half_distance", "s", "m", "half distance between bogie centres", True),
    Parameter("wheelset_half_distance", "d", "m", "half distance between the wheelsets of a bogie", True),
    Parameter("primary_half_span", "a", "m", "half lateral span of the primary suspension", True),
    Parameter("secondary_half_span", "b", "m", "half lateral span of the secondary suspension", True),
    Parameter("car_body_height", "h_1", "m", "height of car-body centre above the secondary suspension", True),
    Parameter("secondary_height", "h_2", "m", "height of the secondary suspension above the bogie centre", True),
    Parameter("bogie_height", "h_3", "m", "height of the bogie centre above the wheelset axle", True),
    Parameter("axle_height", "h_4", "m", "height of the wheelset axle above the bridge centroid", True),
    Parameter("track_offset", "e", "m", "lateral offset of the track from the bridge centroid", True),
    Parameter("gravity", "g", "m/s^2", "gravitational acceleration (along +z, downward)", True),
    Parameter("length", "L_v", "m", "full length of the vehicle (coupling gaps)", False),
    Parameter("wheelset_half_gauge", "B", "m", "half span of the wheelset", False),
)

PARAMETER_KEYS = tuple(p.key for p in PARAMETERS)
MATRIX_PARAMETERS = tuple(p for p in PARAMETERS if p.in_matrices)

# Free coordinates q (15): car body, front bogie (j=1), rear bogie (j=2);
# each body: lateral Y, roll theta, yaw psi, vertical Z, pitch phi.
BODIES = ("c", "t1", "t2")
BODY_COORDINATES = ("Y", "theta", "psi", "Z", "phi")
FREE_COORDINATES = tuple(f"{c}_{b}" for b in BODIES for c in BODY_COORDINATES)
N_BODIES = len(BODIES)  # 3
N_BODY_COORDINATES = len(BODY_COORDINATES)  # 5

# Prescribed wheelset coordinates w (12): wheelsets front to rear
# (j, l) = (1, 1), (1, 2), (2, 1), (2, 2); each: lateral Y, roll theta, vertical Z.
WHEELSETS = ("w11", "w12", "w21", "w22")
WHEELSET_COORDINATES = ("Y", "theta", "Z")
CONTACT_COORDINATES = tuple(f"{c}_{w}" for w in WHEELSETS for c in WHEELSET_COORDINATES)
N_WHEELSETS = len(WHEELSETS)  # 4
N_WHEELSET_COORDINATES = len(WHEELSET_COORDINATES)  # 3

# The deck point under each wheelset (Eq. 11): lateral Yb, torsion thetab, vertical Zb; the
# contact map T takes them to the wheelset's (Y, theta, Z), so the deck-point vector d of a vehicle
# is wheelset-major like w. The track irregularities (ry, rtheta, rz) are in wheelset coordinates.
DECK_POINT_COORDINATES = ("Yb", "thetab", "Zb")
N_DECK_POINT_COORDINATES = len(DECK_POINT_COORDINATES)  # 3

N_FREE = len(FREE_COORDINATES)  # 15
N_CONTACT = len(CONTACT_COORDINATES)  # 12

# Wheel–rail forces (16) per vehicle: wheels front to rear, left (y < 0) then right (y > 0) of each
# wheelset; per wheel the lateral force Q and the vertical force P, both N.
WHEELS = tuple(f"{w}{side}" for w in WHEELSETS for side in ("L", "R"))
WHEEL_FORCES = ("lateral_force", "vertical_force")
N_WHEELS = len(WHEELS)  # 8
N_WHEEL_FORCES = N_WHEELS * len(WHEEL_FORCES)  # 16


def wheelset_offsets(s: float, d: float) -> tuple[float, ...]:
    """Forward offsets (m) of the wheelsets (WHEELSETS order) from the car-body centre, front first."""
    return (s + d, s - d, -s + d, -s - d)
