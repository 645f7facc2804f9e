"""The 3D Euler–Bernoulli frame element: 12 DOF, two nodes, straight, prismatic.

Local DOF order of every 12-vector and 12×12 matrix in this module:
``[u1, v1, w1, θx1, θy1, θz1, u2, v2, w2, θx2, θy2, θz2]`` — node 1 then node 2, each with the
translations along the local axes x (the element axis, node 1 → node 2), y, z and the small
rotations about them, all in a right-handed local frame (m, rad).

Because the frame is right-handed, a rotation θz about z turns the axis towards +y (``v' = +θz``)
while a rotation θy about y turns it towards −z (``w' = −θy``); the x–z bending plane therefore
carries sign flips on its rotational terms relative to the x–y plane. This holds for the project's
z-down global frame too, since it is right-handed as well.

Bending follows Euler–Bernoulli (no shear deformation, no rotary inertia of bending); axial and
torsional fields are linear; the torsional mass per length is ρ·J with J the torsion constant
(docs/model.md §4, *checked*), distributed consistently (1/3, 1/6).
"""

from __future__ import annotations

import numpy as np

# Local DOF positions inside the 12-vector.
U1, V1, W1, TX1, TY1, TZ1, U2, V2, W2, TX2, TY2, TZ2 = range(12)


def shear_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """Isotropic shear modulus G = E / (2(1 + ν)) in Pa, from E (Pa) and ν (–)."""
    return youngs_modulus / (2.0 * (1.0 + poisson_ratio))


def local_stiffness(
    length: float,
    youngs_modulus: float,
    shear_modulus: float,
    area: float,
    torsion_constant: float,
    inertia_y: float,
    inertia_z: float,
) -> np.ndarray:
    """Element stiffness (12×12, N/m, N, N·m in the local DOF order of the module docstring).

    ``length`` m; ``youngs_modulus``, ``shear_modulus`` Pa; ``area`` m²; ``torsion_constant`` m⁴;
    ``inertia_y`` m⁴ about local y (bending in the x–z plane, displacement w);
    ``inertia_z`` m⁴ about local z (bending in the x–y plane, displacement v).
    """
    L = length
    axial = youngs_modulus * area / L
    torsion = shear_modulus * torsion_constant / L
    bz = youngs_modulus * inertia_z / L**3  # x–y plane: (v, θz)
    by = youngs_modulus * inertia_y / L**3  # x–z plane: (w, θy), rotational signs flipped
    k = np.zeros((12, 12))
    k[np.ix_([U1, U2], [U1, U2])] = axial * np.array([[1.0, -1.0], [-1.0, 1.0]])
    k[np.ix_([TX1, TX2], [TX1, TX2])] = torsion * np.array([[1.0, -1.0], [-1.0, 1.0]])
    k[np.ix_([V1, TZ1, V2, TZ2], [V1, TZ1, V2, TZ2])] = bz * _bending_stiffness(L, +1.0)
    k[np.ix_([W1, TY1, W2, TY2], [W1, TY1, W2, TY2])] = by * _bending_stiffness(L, -1.0)
    return k


def local_mass(length: float, density: float, area: float, torsion_constant: float) -> np.ndarray:
    """Consistent element mass (12×12, kg, kg·m, kg·m² in the local DOF order).

    ``length`` m, ``density`` kg/m³, ``area`` m², ``torsion_constant`` m⁴ (torsional mass moment
    per length ρ·J, kg·m).
    """
    L = length
    line_mass = density * area * L
    line_torsion = density * torsion_constant * L
    linear = np.array([[1.0 / 3.0, 1.0 / 6.0], [1.0 / 6.0, 1.0 / 3.0]])
    m = np.zeros((12, 12))
    m[np.ix_([U1, U2], [U1, U2])] = line_mass * linear
    m[np.ix_([TX1, TX2], [TX1, TX2])] = line_torsion * linear
    m[np.ix_([V1, TZ1, V2, TZ2], [V1, TZ1, V2, TZ2])] = line_mass / 420.0 * _bending_mass(L, +1.0)
    m[np.ix_([W1, TY1, W2, TY2], [W1, TY1, W2, TY2])] = line_mass / 420.0 * _bending_mass(L, -1.0)
    return m


def _bending_stiffness(L: float, sign: float) -> np.ndarray:
    # (translation 1, rotation 1, translation 2, rotation 2); sign = −1 for the x–z plane.
    s = sign
    return np.array(
        [
            [12.0, s * 6 * L, -12.0, s * 6 * L],
            [s * 6 * L, 4 * L**2, -s * 6 * L, 2 * L**2],
            [-12.0, -s * 6 * L, 12.0, -s * 6 * L],
            [s * 6 * L, 2 * L**2, -s * 6 * L, 4 * L**2],
        ]
    )


def _bending_mass(L: float, sign: float) -> np.ndarray:
    s = sign
    return np.array(
        [
            [156.0, s * 22 * L, 54.0, -s * 13 * L],
            [s * 22 * L, 4 * L**2, s * 13 * L, -3 * L**2],
            [54.0, s * 13 * L, 156.0, -s * 22 * L],
            [-s * 13 * L, -3 * L**2, -s * 22 * L, 4 * L**2],
        ]
    )


def local_axes(start: np.ndarray, end: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """Rows = the element's local x, y, z unit vectors in global coordinates (3×3, –).

    Local x points from ``start`` to ``end`` (m); local y is ``y_hint`` made orthogonal to x
    (the direction the element's ``inertia_z`` bends towards); local z = x × y.
    """
    axis = np.asarray(end, float) - np.asarray(start, float)
    ex = axis / np.linalg.norm(axis)
    hint = np.asarray(y_hint, float)
    ey = hint - ex * (hint @ ex)
    norm = np.linalg.norm(ey)
    if norm < 1e-9 * np.linalg.norm(hint):
        raise ValueError("y_hint is parallel to the element axis")
    ey /= norm
    return np.vstack([ex, ey, np.cross(ex, ey)])


def transformation(axes: np.ndarray) -> np.ndarray:
    """12×12 T with ``d_local = T @ d_global`` (orthogonal), from the 3×3 ``local_axes`` rows."""
    t = np.zeros((12, 12))
    for block in range(4):
        t[3 * block : 3 * block + 3, 3 * block : 3 * block + 3] = axes
    return t


def to_global(matrix_local: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Element matrix in global axes, ``Tᵀ · m_local · T`` (same units as ``matrix_local``)."""
    t = transformation(axes)
    return t.T @ matrix_local @ t


def hermite(xi: np.ndarray, length: float | np.ndarray) -> np.ndarray:
    """Hermite cubic shape functions at ξ = s/L ∈ [0, 1], shape (..., 4), for the x–y plane.

    Order (v1, θz1, v2, θz2): ``v(ξ) = N·[v1, θz1, v2, θz2]`` (m). The x–z plane uses the same
    functions with the two rotational columns negated (``w' = −θy``).
    """
    xi = np.asarray(xi, float)
    L = np.asarray(length, float)
    xi2, xi3 = xi * xi, xi * xi * xi
    return np.stack(
        [1 - 3 * xi2 + 2 * xi3, L * (xi - 2 * xi2 + xi3), 3 * xi2 - 2 * xi3, L * (xi3 - xi2)],
        axis=-1,
    )


def hermite_slope(xi: np.ndarray, length: float | np.ndarray) -> np.ndarray:
    """d/ds of :func:`hermite` (1/m for the translational columns, – for the rotational)."""
    xi = np.asarray(xi, float)
    L = np.asarray(length, float)
    xi2 = xi * xi
    return np.stack(
        [(-6 * xi + 6 * xi2) / L, 1 - 4 * xi + 3 * xi2, (6 * xi - 6 * xi2) / L, 3 * xi2 - 2 * xi],
        axis=-1,
    )


def hermite_curvature(xi: np.ndarray, length: float | np.ndarray) -> np.ndarray:
    """d²/ds² of :func:`hermite` (1/m² for the translational columns, 1/m for the rotational)."""
    xi = np.asarray(xi, float)
    L = np.asarray(length, float)
    return np.stack([(-6 + 12 * xi) / L**2, (-4 + 6 * xi) / L, (6 - 12 * xi) / L**2, (-2 + 6 * xi) / L], axis=-1)


def hermite_third(xi: np.ndarray, length: float | np.ndarray) -> np.ndarray:
    """d³/ds³ of :func:`hermite` (1/m³, 1/m²), constant along the element."""
    xi = np.asarray(xi, float)
    L = np.asarray(length, float) * np.ones_like(xi)
    return np.stack([12 / L**3, 6 / L**2, -12 / L**3, 6 / L**2], axis=-1)
