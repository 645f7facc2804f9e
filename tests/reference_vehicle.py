"""Hand-coded numpy reference for one vehicle's matrices (cross-check of the SymPy derivation).

Written entry by entry from the Appendix of Zhang et al., Engineering Structures 33 (2011)
3546-3558 (blocks ``K_tjB``, ``P_r1``, ``P_r2``, ``M_BB``, ``K_BB``) and the geometry of
``docs/model.md`` §2. It deliberately does not differentiate any energy, so it
is an independent route to the same matrices as ``tbsym.derive``.

Conventions
-----------
Frame x forward, y lateral, z down. A rigid-body point at forward offset xp, lateral offset yp and
height h above the body's reference point moves ``dY = Y + h*theta + xp*psi``,
``dZ = Z + yp*theta - xp*phi``.

Free coordinates q (15), ``tbsym.vehicle_schema.FREE_COORDINATES``: car body c, bogie t1 (front,
xp = +s), bogie t2 (rear, xp = -s); each body (Y, theta, psi, Z, phi).
Wheelset coordinates w (12), ``tbsym.vehicle_schema.CONTACT_COORDINATES``: w11, w12, w21, w22
(forward offsets s+d, s-d, -s+d, -s-d); each (Y, theta, Z).

Equations: ``Mvv q'' + Cvv q' + Kvv q = -Kvw w - Cvw w' + fg_v``; the generalised spring, damper
and inertia forces on the wheelset coordinates are
``Mww w'' + Cww w' + Kww w + Kvw^T q + Cvw^T q'``.

Per-side versus per-wheelset constants
--------------------------------------
Table 2 (and the TOML files) give every spring and damper **per side**; both sides act. The
Appendix writes ``k_h1``, ``k_v1`` (and ``c``) as the total of one wheelset, i.e. twice the per-side
value; likewise the secondary ``k_h2``, ``k_v2`` of one bogie. Below, ``kh1_pair = 2*kh1`` etc. are
those Appendix totals. A vertical spring pair at yp = +-a resists roll with ``2*kv1*a**2`` =
``a**2 * kv1_pair`` (the Appendix's ``a_i^2 k_v1ij``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

import tbsym
from tbsym.vehicle_schema import CONTACT_COORDINATES, FREE_COORDINATES

GRAVITY = 9.81  # m/s^2, along +z (down)

VEHICLE_DIRECTORY = Path(tbsym.__file__).parent / "data" / "vehicles"

# factor from a Table 2 unit to SI
UNIT_TO_SI = {
    "kg": 1.0,
    "kg*m^2": 1.0,
    "m": 1.0,
    "kN/m": 1.0e3,
    "kN*s/m": 1.0e3,
    "N/m": 1.0,
    "N*s/m": 1.0,
}

# index of each coordinate inside a body's block of 5 and a wheelset's block of 3
Y, THETA, PSI, Z, PHI = range(5)
WY, WTHETA, WZ = range(3)
N_FREE = len(FREE_COORDINATES)
N_CONTACT = len(CONTACT_COORDINATES)

# sign of the forward offset: bogie j=1 at +s, j=2 at -s; wheelset l=1 at +d, l=2 at -d
BOGIE_SIGNS = (1.0, -1.0)
WHEELSET_SIGNS = (1.0, -1.0)


def load_table2(name: str) -> dict[str, float]:
    """Parameters of vehicle ``name`` (``tbsym/data/vehicles/{name}.toml``) in SI, plus ``gravity``.

    kN/m becomes N/m, kN*s/m becomes N*s/m; masses (kg), inertias (kg*m^2) and lengths (m) are
    kept. ``gravity`` = 9.81 m/s^2.
    """
    with open(VEHICLE_DIRECTORY / f"{name}.toml", "rb") as handle:
        table = tomllib.load(handle)
    parameters: dict[str, float] = {}
    for key, entry in table["parameters"].items():
        if entry["unit"] not in UNIT_TO_SI:
            raise ValueError(f"{name}.toml: {key}.unit = {entry['unit']!r}: expected one of {sorted(UNIT_TO_SI)}")
        parameters[key] = float(entry["value"]) * UNIT_TO_SI[entry["unit"]]
    parameters["gravity"] = GRAVITY
    return parameters


def contact_map(h4: float, e: float) -> np.ndarray:
    """Matrix T of Eq. (11): [Yw, theta_w, Zw] = T @ [Yb, theta_b, Zb] + [ry, r_theta, rz].

    h4 (m): height of the axle above the bridge centroid; e (m): lateral track offset.
    Rows/columns: (lateral m, roll rad, vertical m).
    """
    return np.array(
        [
            [1.0, h4, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, e, 1.0],
        ]
    )


def _body(index: int) -> slice:
    """Rows of body ``index`` (0 car, 1 front bogie, 2 rear bogie) in q."""
    return slice(5 * index, 5 * index + 5)


def _wheelset(index: int) -> slice:
    """Rows of wheelset ``index`` (0..3, front to rear) in w."""
    return slice(3 * index, 3 * index + 3)


def _suspension_blocks(
    kh1: float, kv1: float, kh2: float, kv2: float, p: dict[str, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Kvv, Kvw, Kww) of springs with per-side constants kh1, kv1, kh2, kv2 (N/m, or N*s/m for C).

    Damping matrices have the same form (Appendix: "replace k by c").
    """
    s = p["bogie_half_distance"]
    d = p["wheelset_half_distance"]
    a = p["primary_half_span"]
    b = p["secondary_half_span"]
    h1 = p["car_body_height"]
    h2 = p["secondary_height"]
    h3 = p["bogie_height"]
    # Appendix totals of both sides (per wheelset for the primary, per bogie for the secondary)
    kh1_pair, kv1_pair, kh2_pair, kv2_pair = 2 * kh1, 2 * kv1, 2 * kh2, 2 * kv2

    # DOF order of q: (Yc, θc, ψc, Zc, φc, Yt1, θt1, ψt1, Zt1, φt1, Yt2, θt2, ψt2, Zt2, φt2)
    KVV = np.zeros((N_FREE, N_FREE))
    # DOF order: rows q as above; columns w = (Yw11, θw11, Zw11, ..., Yw22, θw22, Zw22)
    KVW = np.zeros((N_FREE, N_CONTACT))
    # DOF order of w: (Yw11, θw11, Zw11, Yw12, θw12, Zw12, Yw21, ..., Zw22)
    KWW = np.zeros((N_CONTACT, N_CONTACT))

    for j, eta_s in enumerate(BOGIE_SIGNS):
        xs = eta_s * s  # forward offset of bogie j from the car centre
        car, bogie = _body(0), _body(j + 1)

        # Secondary suspension of bogie j. Lateral: car point (xs, h=-h1) moves Yc - h1 θc + xs ψc,
        # bogie point (h=+h2) moves Yt + h2 θt. Vertical pair: car (xs, ±b) moves Zc ± b θc - xs φc,
        # bogie (0, ±b) moves Zt ± b θt; the ± terms cancel in Z-θ cross entries and add in θ-θ.
        # car-car, rows/cols (Yc, θc, ψc, Zc, φc)
        k_cc = np.array(
            [
                [kh2_pair, -kh2_pair * h1, kh2_pair * xs, 0, 0],
                [-kh2_pair * h1, kh2_pair * h1**2 + kv2_pair * b**2, -kh2_pair * h1 * xs, 0, 0],
                [kh2_pair * xs, -kh2_pair * h1 * xs, kh2_pair * xs**2, 0, 0],
                [0, 0, 0, kv2_pair, -kv2_pair * xs],
                [0, 0, 0, -kv2_pair * xs, kv2_pair * xs**2],
            ]
        )
        # car-bogie, rows (Yc, θc, ψc, Zc, φc), cols (Yt, θt, ψt, Zt, φt)
        k_ct = np.array(
            [
                [-kh2_pair, -kh2_pair * h2, 0, 0, 0],
                [kh2_pair * h1, kh2_pair * h1 * h2 - kv2_pair * b**2, 0, 0, 0],
                [-kh2_pair * xs, -kh2_pair * xs * h2, 0, 0, 0],
                [0, 0, 0, -kv2_pair, 0],
                [0, 0, 0, kv2_pair * xs, 0],
            ]
        )
        # bogie-car, written out (not transposed) so that the symmetry test checks the typing
        # rows (Yt, θt, ψt, Zt, φt), cols (Yc, θc, ψc, Zc, φc)
        k_tc = np.array(
            [
                [-kh2_pair, kh2_pair * h1, -kh2_pair * xs, 0, 0],
                [-kh2_pair * h2, kh2_pair * h1 * h2 - kv2_pair * b**2, -kh2_pair * xs * h2, 0, 0],
                [0, 0, 0, 0, 0],
                [0, 0, 0, -kv2_pair, kv2_pair * xs],
                [0, 0, 0, 0, 0],
            ]
        )
        # bogie-bogie from the secondary, rows/cols (Yt, θt, ψt, Zt, φt)
        k_tt = np.array(
            [
                [kh2_pair, kh2_pair * h2, 0, 0, 0],
                [kh2_pair * h2, kh2_pair * h2**2 + kv2_pair * b**2, 0, 0, 0],
                [0, 0, 0, 0, 0],
                [0, 0, 0, kv2_pair, 0],
                [0, 0, 0, 0, 0],
            ]
        )
        KVV[car, car] += k_cc
        KVV[car, bogie] += k_ct
        KVV[bogie, car] += k_tc
        KVV[bogie, bogie] += k_tt

        for l, eta_d in enumerate(WHEELSET_SIGNS):
            xd = eta_d * d  # forward offset of wheelset jl from the bogie centre (η_jl d_i)
            wheelset = _wheelset(2 * j + l)
            # Primary suspension of wheelset jl. Lateral: bogie point (xd, h=-h3) moves
            # Yt - h3 θt + xd ψt against Yw. Vertical pair: bogie (xd, ±a) moves Zt ± a θt - xd φt
            # against Zw ± a θw.
            # bogie-bogie, rows/cols (Yt, θt, ψt, Zt, φt)
            k_tt_primary = np.array(
                [
                    [kh1_pair, -kh1_pair * h3, kh1_pair * xd, 0, 0],
                    [-kh1_pair * h3, kh1_pair * h3**2 + kv1_pair * a**2, -kh1_pair * h3 * xd, 0, 0],
                    [kh1_pair * xd, -kh1_pair * h3 * xd, kh1_pair * xd**2, 0, 0],
                    [0, 0, 0, kv1_pair, -kv1_pair * xd],
                    [0, 0, 0, -kv1_pair * xd, kv1_pair * xd**2],
                ]
            )
            # Appendix K_tjB (one column group l), rows (Yt, θt, ψt, Zt, φt), cols (Yw, θw, Zw):
            #   K_tjB = -[kh1 R'_h; a² kv1 R'_θ - h3 kh1 R'_h; η d kh1 R'_h; kv1 R'_v; η d kv1 R'_v]
            # with R' reduced to the identity on the wheelset's own coordinates.
            # Sign difference: the Appendix's pitch row is -η d kv1; with z down and
            # dZ = Z - xp φ (a nose-up pitch lifts the front), the bogie point over wheelset jl
            # moves -xd φt, so the φt-Zw entry is +η d kv1 here. Only the sign convention of φ
            # differs; frequencies and every other entry are unaffected.
            k_tw = np.array(
                [
                    [-kh1_pair, 0, 0],
                    [kh1_pair * h3, -kv1_pair * a**2, 0],
                    [-kh1_pair * xd, 0, 0],
                    [0, 0, -kv1_pair],
                    [0, 0, kv1_pair * xd],
                ]
            )
            # Appendix K_BB wheelset part: kh1 R'_h R'_h^T + kv1 R'_v R'_v^T + a² kv1 R'_θ R'_θ^T,
            # rows/cols (Yw, θw, Zw)
            k_ww = np.diag([kh1_pair, kv1_pair * a**2, kv1_pair])
            KVV[bogie, bogie] += k_tt_primary
            KVW[bogie, wheelset] += k_tw
            KWW[wheelset, wheelset] += k_ww
    return KVV, KVW, KWW


def reference_matrices(p: dict[str, float]) -> dict[str, np.ndarray]:
    """Vehicle matrices from Table 2 parameters ``p`` (SI, keys of ``tbsym.vehicle_schema``).

    Returns Mvv, Cvv, Kvv (15x15; kg and kg*m^2, N*s/m, N/m with rad-based rotational entries),
    Kvw, Cvw (15x12), Mww, Cww, Kww (12x12), fg_v (15,) and fg_w (12,) gravity loads (N) along +z.
    """
    KVV, KVW, KWW = _suspension_blocks(
        p["primary_lateral_stiffness"],
        p["primary_vertical_stiffness"],
        p["secondary_lateral_stiffness"],
        p["secondary_vertical_stiffness"],
        p,
    )
    CVV, CVW, CWW = _suspension_blocks(
        p["primary_lateral_damping"],
        p["primary_vertical_damping"],
        p["secondary_lateral_damping"],
        p["secondary_vertical_damping"],
        p,
    )
    Mc, Mt, Mw = p["car_body_mass"], p["bogie_mass"], p["wheelset_mass"]
    # DOF order (Y, θ, ψ, Z, φ) for c, t1, t2
    MVV = np.diag(
        [Mc, p["car_body_roll_inertia"], p["car_body_yaw_inertia"], Mc, p["car_body_pitch_inertia"]]
        + 2 * [Mt, p["bogie_roll_inertia"], p["bogie_yaw_inertia"], Mt, p["bogie_pitch_inertia"]]
    )
    # DOF order (Y, θ, Z) for w11, w12, w21, w22 (Appendix M_BB: mw R'_h R'_h^T + mw R'_v R'_v^T + Jw R'_θ R'_θ^T)
    MWW = np.diag(4 * [Mw, p["wheelset_roll_inertia"], Mw])
    g = p["gravity"]
    FG_V = np.zeros(N_FREE)
    FG_V[[Z, 5 + Z, 10 + Z]] = [Mc * g, Mt * g, Mt * g]
    FG_W = np.zeros(N_CONTACT)
    FG_W[[3 * k + WZ for k in range(4)]] = Mw * g
    return {
        "Mvv": MVV,
        "Cvv": CVV,
        "Kvv": KVV,
        "Kvw": KVW,
        "Cvw": CVW,
        "Mww": MWW,
        "Cww": CWW,
        "Kww": KWW,
        "fg_v": FG_V,
        "fg_w": FG_W,
    }


def _irregularity_load(kh1: float, kv1: float, p: dict[str, float]) -> np.ndarray:
    """Vehicle rows of the Appendix P_r1 (or P_r2 with dampers) for per-side kh1, kv1.

    Columns in ``CONTACT_COORDINATES`` order (wheelset-major); the paper orders Γ_r1 component-major
    (all r_y, then all r_θ, then all r_z), which is built first and permuted at the end.
    """
    d = p["wheelset_half_distance"]
    a = p["primary_half_span"]
    h3 = p["bogie_height"]
    kh1_pair, kv1_pair = 2 * kh1, 2 * kv1  # the Appendix's per-wheelset totals
    # per bogie j, rows (Yt, θt, ψt, Zt, φt), cols (l = 1, 2)
    p_y = kh1_pair * np.array([[1, 1], [-h3, -h3], [d, -d], [0, 0], [0, 0]])
    p_theta = kv1_pair * np.array([[0, 0], [a**2, a**2], [0, 0], [0, 0], [0, 0]])
    # The Appendix prints the pitch row as [d, -d]; the kinematic rule dZ = Z - xp φ (z down)
    # gives [-d, d] (see the note on K_tjB in _suspension_blocks).
    p_z = kv1_pair * np.array([[0, 0], [0, 0], [0, 0], [1, 1], [-d, d]])
    # DOF order: rows q (c, t1, t2 × Y θ ψ Z φ); cols (r_y w11..w22, r_θ w11..w22, r_z w11..w22)
    P_COMPONENT_MAJOR = np.zeros((N_FREE, N_CONTACT))
    for m, block in enumerate((p_y, p_theta, p_z)):
        # P^m_i = diag(0, P^{m i1}, P^{m i2}): car rows zero, bogie j acts on its two wheelsets
        for j in range(2):
            P_COMPONENT_MAJOR[_body(j + 1), 4 * m + 2 * j : 4 * m + 2 * j + 2] = block
    # column of (wheelset q, component m) in CONTACT_COORDINATES is 3q + m
    to_component_major = [4 * m + q for q in range(4) for m in range(3)]
    return P_COMPONENT_MAJOR[:, to_component_major]


def irregularity_load_matrices(p: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(Pr1_v, Pr2_v): forces on the 15 free coordinates per unit wheelset irregularity.

    Pr1_v (N/m, N/rad) multiplies the irregularity displacements, Pr2_v (N*s/m, N*s/rad) their
    rates; columns in ``CONTACT_COORDINATES`` order (r_y, r_θ, r_z of w11, w12, w21, w22).
    They equal -Kvw and -Cvw of :func:`reference_matrices` (a second route, from the Appendix).
    """
    pr1 = _irregularity_load(p["primary_lateral_stiffness"], p["primary_vertical_stiffness"], p)
    pr2 = _irregularity_load(p["primary_lateral_damping"], p["primary_vertical_damping"], p)
    return pr1, pr2


def assembled(matrices: dict[str, np.ndarray], kind: str) -> np.ndarray:
    """Full 27x27 matrix [[Xvv, Xvw], [Xvw^T, Xww]] for kind 'K', 'C' or 'M' (q then w)."""
    vv = matrices[f"{kind}vv"]
    ww = matrices[f"{kind}ww"]
    vw = matrices.get(f"{kind}vw", np.zeros((vv.shape[0], ww.shape[0])))
    return np.block([[vv, vw], [vw.T, ww]])
