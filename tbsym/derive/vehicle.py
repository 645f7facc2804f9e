"""Lagrangian derivation of one 27-coordinate vehicle (car body, 2 bogies, 4 wheelsets).

The derivation produces symbolic matrices in the form ``M·ẍ + C·ẋ + K·x = F`` and does no
numerics. Every spring and damper elongation is the difference of two attachment-point
displacements given by :func:`point_displacement` (docs/model.md §1); none is typed in by hand.

The wheel–rail constraints of Eq. (11) make the 12 wheelset coordinates prescribed inputs ``w``,
which splits the 27 equations into

* 15 vehicle rows: ``Mvv q̈ + Cvv q̇ + Kvv q = −Kvw w − Cvw ẇ + fg_v``;
* 12 contact reactions (the loads on the rails, i.e. on the bridge):
  ``Fw = fg_w − (Kvwᵀ q + Kww w + Cvwᵀ q̇ + Cww ẇ + Mww ẅ)``.

Per wheel, the reactions of a wheelset split by virtual work over its two contact points at
``y = ∓B`` (B the half distance between them): ``Fw_Z = P_L + P_R``, ``Fw_θ = B·(P_R − P_L)``
(a point at yp moves ``Z + yp·θ``), and the lateral reaction ``Fw_Y`` is the whole axle's lateral
force Q. With perfect contact nothing shares Q between the wheels, so it is given to the wheel it
pushes outward, the flanging wheel, which carries it in flange contact: ``Q_R = Fw_Y``,
``Q_L = −Fw_Y`` (each positive outward). Q acts at axle height: the wheel radius is not a
parameter of the model, so the small lever of Q about the contact points is left out.

With ``w = T·d + r`` (Eq. 11; ``d`` the deck's lateral, torsional and vertical displacement under
each wheelset, ``r`` the irregularities) the same blocks give the deck-point matrices used by the
coupled system, and the paper's ``P_r1, P_r2, P_r3`` (Appendix): ``P_r1 = −Kvw`` and ``P_r2 = −Cvw``
on the vehicle rows, ``−Tᵀ·Kww``, ``−Tᵀ·Cww``, ``−Tᵀ·Mww`` on the deck rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from tbsym.vehicle_schema import (
    BODIES,
    BODY_COORDINATES,
    CONTACT_COORDINATES,
    FREE_COORDINATES,
    MATRIX_PARAMETERS,
    WHEEL_FORCES,
    WHEELS,
    WHEELSET_COORDINATES,
    WHEELSETS,
    generated_name,
)

t = sp.Symbol("t", real=True)


def parameter_symbols() -> dict[str, sp.Symbol]:
    """Positive real SymPy symbols for every matrix parameter, keyed by schema key."""
    return {p.key: sp.Symbol(p.symbol, positive=True) for p in MATRIX_PARAMETERS}


def point_displacement(body: dict[str, sp.Expr], xp=0, yp=0, h=0) -> tuple[sp.Expr, sp.Expr]:
    """Lateral and vertical displacement (m) of a body point (docs/model.md §1).

    ``xp`` forward offset, ``yp`` lateral offset, ``h`` height above the body's reference point
    (all m). Coordinates absent from ``body`` (a wheelset has no yaw or pitch) count as zero.
    """
    Y, Z = body.get("Y", 0), body.get("Z", 0)
    theta, psi, phi = body.get("theta", 0), body.get("psi", 0), body.get("phi", 0)
    return Y + h * theta + xp * psi, Z + yp * theta - xp * phi


@dataclass(frozen=True)
class Spring:
    """A spring–damper pair acting along one axis between two body points."""

    name: str
    axis: str  # "lateral" or "vertical"
    stiffness: sp.Expr  # N/m
    damping: sp.Expr  # N·s/m
    first: tuple  # (body name, xp, yp, h)
    second: tuple


@dataclass(frozen=True)
class VehicleDerivation:
    """Symbolic matrices of one vehicle; shapes follow the schema's DOF orders."""

    parameters: dict[str, sp.Symbol]
    Mvv: sp.Matrix
    Cvv: sp.Matrix
    Kvv: sp.Matrix
    Kvw: sp.Matrix
    Cvw: sp.Matrix
    Mww: sp.Matrix
    Cww: sp.Matrix
    Kww: sp.Matrix
    fg_v: sp.Matrix
    fg_w: sp.Matrix
    contact_map: sp.Matrix  # (3, 3): wheelset (Y, θ, Z) per unit deck (Yb, θb, Zb), Eq. (11)
    half_gauge: sp.Symbol  # B, m: half the distance between a wheelset's contact points

    @property
    def contact_map_block(self) -> sp.Matrix:
        """(12, 12) block-diagonal Eq. (11) map from deck points under all four wheelsets."""
        return sp.diag(*([self.contact_map] * len(WHEELSETS)))

    @property
    def wheel_split(self) -> sp.Matrix:
        """(16, 12): wheel forces (Q, P of each wheel in WHEELS order) per unit contact reaction
        (Fw_Y, Fw_θ, Fw_Z of each wheelset), by virtual work (module docstring)."""
        B = self.half_gauge
        per_wheelset = sp.Matrix([
            [-1, 0, 0], [0, -1 / (2 * B), sp.Rational(1, 2)],  # left wheel: Q_L, P_L
            [1, 0, 0], [0, 1 / (2 * B), sp.Rational(1, 2)],  # right wheel: Q_R, P_R
        ])
        assert per_wheelset.shape[0] == 2 * len(WHEEL_FORCES) and len(WHEELS) == 2 * len(WHEELSETS)
        return sp.diag(*([per_wheelset] * len(WHEELSETS)))

    @property
    def wheel_force_maps(self) -> dict[str, sp.Matrix]:
        """Wheel forces ``f = f0 − (Fq q + Fqd q̇ + Fw w + Fwd ẇ + Fwdd ẅ)`` (16 rows, N): the contact
        reactions Fw of the module docstring split per wheel."""
        S = self.wheel_split
        return {
            "Fq": S * self.Kvw.T, "Fqd": S * self.Cvw.T,
            "Fw": S * self.Kww, "Fwd": S * self.Cww, "Fwdd": S * self.Mww,
            "f0": S * self.fg_w,
        }


def suspension(p: dict[str, sp.Symbol]) -> list[Spring]:
    """All springs of the vehicle, per side, at the attachment points of docs/model.md §2."""
    springs: list[Spring] = []
    bogie_x = {"t1": p["bogie_half_distance"], "t2": -p["bogie_half_distance"]}
    wheel_x = {"1": p["wheelset_half_distance"], "2": -p["wheelset_half_distance"]}
    for bogie, xs in bogie_x.items():
        springs.append(
            Spring(
                f"secondary lateral {bogie}", "lateral",
                2 * p["secondary_lateral_stiffness"], 2 * p["secondary_lateral_damping"],
                ("c", xs, 0, -p["car_body_height"]), (bogie, 0, 0, p["secondary_height"]),
            )
        )
        for side in (1, -1):
            yb = side * p["secondary_half_span"]
            springs.append(
                Spring(
                    f"secondary vertical {bogie} side {side:+d}", "vertical",
                    p["secondary_vertical_stiffness"], p["secondary_vertical_damping"],
                    ("c", xs, yb, 0), (bogie, 0, yb, 0),
                )
            )
        for l_index, xw in wheel_x.items():
            wheelset = f"w{bogie[1]}{l_index}"
            springs.append(
                Spring(
                    f"primary lateral {wheelset}", "lateral",
                    2 * p["primary_lateral_stiffness"], 2 * p["primary_lateral_damping"],
                    (bogie, xw, 0, -p["bogie_height"]), (wheelset, 0, 0, 0),
                )
            )
            for side in (1, -1):
                ya = side * p["primary_half_span"]
                springs.append(
                    Spring(
                        f"primary vertical {wheelset} side {side:+d}", "vertical",
                        p["primary_vertical_stiffness"], p["primary_vertical_damping"],
                        (bogie, xw, ya, 0), (wheelset, 0, ya, 0),
                    )
                )
    return springs


@cache
def derive_vehicle() -> VehicleDerivation:
    """Form T, V, D of the 27-coordinate vehicle and its Lagrange equations; split them by Eq. (11)."""
    p = parameter_symbols()
    g = p["gravity"]

    bodies: dict[str, dict[str, sp.Function]] = {}
    for body in BODIES:
        bodies[body] = {c: sp.Function(f"{c}_{body}", real=True)(t) for c in BODY_COORDINATES}
    for wheelset in WHEELSETS:
        bodies[wheelset] = {c: sp.Function(f"{c}_{wheelset}", real=True)(t) for c in WHEELSET_COORDINATES}

    inertia = {"c": ("car_body_mass", "car_body_roll_inertia", "car_body_yaw_inertia", "car_body_pitch_inertia"),
               "t1": ("bogie_mass", "bogie_roll_inertia", "bogie_yaw_inertia", "bogie_pitch_inertia"),
               "t2": ("bogie_mass", "bogie_roll_inertia", "bogie_yaw_inertia", "bogie_pitch_inertia")}
    kinetic = sp.Integer(0)
    gravity_potential = sp.Integer(0)
    for body, coords in bodies.items():
        if body in inertia:
            mass, roll, yaw, pitch = (p[k] for k in inertia[body])
            moments = {"Y": mass, "Z": mass, "theta": roll, "psi": yaw, "phi": pitch}
        else:
            mass = p["wheelset_mass"]
            moments = {"Y": mass, "Z": mass, "theta": p["wheelset_roll_inertia"]}
        kinetic += sum(moments[c] * sp.diff(x, t) ** 2 for c, x in coords.items()) / 2
        gravity_potential -= mass * g * coords["Z"]  # z points down

    potential = gravity_potential
    dissipation = sp.Integer(0)
    for spring in suspension(p):
        ends = []
        for body, xp, yp, h in (spring.first, spring.second):
            lateral, vertical = point_displacement(bodies[body], xp, yp, h)
            ends.append(lateral if spring.axis == "lateral" else vertical)
        elongation = ends[0] - ends[1]
        potential += spring.stiffness * elongation**2 / 2
        dissipation += spring.damping * sp.diff(elongation, t) ** 2 / 2

    order = [bodies[b][c] for b in BODIES for c in BODY_COORDINATES]
    order += [bodies[w][c] for w in WHEELSETS for c in WHEELSET_COORDINATES]
    assert [str(x.func) for x in order] == list(FREE_COORDINATES + CONTACT_COORDINATES)

    # Lagrange's equations with Rayleigh dissipation, then the plain symbols they are linear in.
    x = sp.symbols(f"x0:{len(order)}")
    xd = sp.symbols(f"xd0:{len(order)}")
    xdd = sp.symbols(f"xdd0:{len(order)}")
    plain = {}
    for i, coordinate in enumerate(order):
        plain[sp.diff(coordinate, t, 2)] = xdd[i]
        plain[sp.diff(coordinate, t)] = xd[i]
        plain[coordinate] = x[i]
    equations = []
    for coordinate in order:
        velocity = sp.diff(coordinate, t)
        residual = (
            sp.diff(sp.diff(kinetic, velocity), t)
            - sp.diff(kinetic, coordinate)
            + sp.diff(dissipation, velocity)
            + sp.diff(potential, coordinate)
        )
        equations.append(sp.expand(residual.subs(plain)))
    equations = sp.Matrix(equations)

    mass_matrix = equations.jacobian(xdd)
    damping_matrix = equations.jacobian(xd)
    stiffness_matrix = equations.jacobian(x)
    zero = {s: 0 for s in (*x, *xd, *xdd)}
    loads = -equations.subs(zero)
    linear_part = mass_matrix * sp.Matrix(xdd) + damping_matrix * sp.Matrix(xd) + stiffness_matrix * sp.Matrix(x)
    if sp.expand(equations - linear_part + loads) != sp.zeros(len(order), 1):
        raise AssertionError("vehicle equations are not linear in the coordinates")

    nv = len(FREE_COORDINATES)
    v, w = slice(0, nv), slice(nv, len(order))
    contact_map = sp.Matrix([[1, p["axle_height"], 0], [0, 1, 0], [0, p["track_offset"], 1]])
    return VehicleDerivation(
        parameters=p,
        Mvv=mass_matrix[v, v], Cvv=damping_matrix[v, v], Kvv=stiffness_matrix[v, v],
        Kvw=stiffness_matrix[v, w], Cvw=damping_matrix[v, w],
        Mww=mass_matrix[w, w], Cww=damping_matrix[w, w], Kww=stiffness_matrix[w, w],
        fg_v=loads[v, :], fg_w=loads[w, :],
        contact_map=contact_map,
        half_gauge=sp.Symbol("B", positive=True),
    )


def generated_expressions(derivation: VehicleDerivation) -> dict[str, dict[str, sp.Matrix]]:
    """The matrices each generated function returns, by function name, outputs in order.

    Names are ``{MODEL}_{what}`` (:func:`tbsym.vehicle_schema.generated_name`). Deck-point
    matrices use ``d`` = (Yb, θb, Zb) under the wheelsets (WHEELSETS order) and ``w = T·d + r``.
    """
    D = derivation
    T = D.contact_map_block
    functions = {
        "free_mck": {"Mvv": D.Mvv, "Cvv": D.Cvv, "Kvv": D.Kvv},
        "contact_blocks": {
            "Kvw": D.Kvw, "Cvw": D.Cvw, "Mww": D.Mww, "Cww": D.Cww, "Kww": D.Kww,
        },
        "gravity_loads": {"fg_v": D.fg_v, "fg_w": D.fg_w},
        "wheel_rail_contact_map": {"T": D.contact_map},
        "deck_coupling": {
            "Kvd": D.Kvw * T, "Cvd": D.Cvw * T,
            "Mdd": T.T * D.Mww * T, "Cdd": T.T * D.Cww * T, "Kdd": T.T * D.Kww * T,
            "fg_d": T.T * D.fg_w,
        },
        "irregularity_loads": {
            "Pr1_v": -D.Kvw, "Pr2_v": -D.Cvw,
            "Pr1_d": -T.T * D.Kww, "Pr2_d": -T.T * D.Cww, "Pr3_d": -T.T * D.Mww,
        },
        "wheel_rail_force_maps": D.wheel_force_maps,
    }
    return {generated_name(what): outputs for what, outputs in functions.items()}


#: Inputs a generated function takes besides ``p``: schema keys of kinematics-only parameters.
EXTRA_INPUTS: dict[str, tuple[str, ...]] = {generated_name("wheel_rail_force_maps"): ("wheelset_half_gauge",)}
