"""The 12-DOF frame element against the textbook closed forms, an independent SymPy derivation
from the shape functions, rigid-body motions, and a cantilever's analytic frequencies."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import sympy

from tbsym.solve.model import beam

# An element with every property different, so a swapped term cannot hide.
LENGTH, E, NU, AREA, J, IY, IZ, RHO = 3.7, 2.1e11, 0.3, 0.013, 2.2e-5, 3.1e-5, 7.9e-5, 7850.0
G = E / (2 * (1 + NU))


def textbook_stiffness(L, E, G, A, J, Iy, Iz):
    """Przemieniecki, Theory of Matrix Structural Analysis (1968), Eq. 5.116, typed in full.
    DOF order [u1 v1 w1 θx1 θy1 θz1 u2 v2 w2 θx2 θy2 θz2]."""
    a, t = E * A / L, G * J / L
    z12, z6, z4, z2 = 12 * E * Iz / L**3, 6 * E * Iz / L**2, 4 * E * Iz / L, 2 * E * Iz / L
    y12, y6, y4, y2 = 12 * E * Iy / L**3, 6 * E * Iy / L**2, 4 * E * Iy / L, 2 * E * Iy / L
    return np.array(
        [
            [a, 0, 0, 0, 0, 0, -a, 0, 0, 0, 0, 0],
            [0, z12, 0, 0, 0, z6, 0, -z12, 0, 0, 0, z6],
            [0, 0, y12, 0, -y6, 0, 0, 0, -y12, 0, -y6, 0],
            [0, 0, 0, t, 0, 0, 0, 0, 0, -t, 0, 0],
            [0, 0, -y6, 0, y4, 0, 0, 0, y6, 0, y2, 0],
            [0, z6, 0, 0, 0, z4, 0, -z6, 0, 0, 0, z2],
            [-a, 0, 0, 0, 0, 0, a, 0, 0, 0, 0, 0],
            [0, -z12, 0, 0, 0, -z6, 0, z12, 0, 0, 0, -z6],
            [0, 0, -y12, 0, y6, 0, 0, 0, y12, 0, y6, 0],
            [0, 0, 0, -t, 0, 0, 0, 0, 0, t, 0, 0],
            [0, 0, -y6, 0, y2, 0, 0, 0, y6, 0, y4, 0],
            [0, z6, 0, 0, 0, z2, 0, -z6, 0, 0, 0, z4],
        ]
    )


def textbook_mass(L, rho, A, J):
    """Przemieniecki Eq. 11.42 (consistent mass, no rotary inertia of bending), torsional
    inertia ρ·J·L/3 and ρ·J·L/6, typed in full."""
    m = rho * A * L
    r = rho * J * L
    c = m / 420.0
    return np.array(
        [
            [m / 3, 0, 0, 0, 0, 0, m / 6, 0, 0, 0, 0, 0],
            [0, 156 * c, 0, 0, 0, 22 * L * c, 0, 54 * c, 0, 0, 0, -13 * L * c],
            [0, 0, 156 * c, 0, -22 * L * c, 0, 0, 0, 54 * c, 0, 13 * L * c, 0],
            [0, 0, 0, r / 3, 0, 0, 0, 0, 0, r / 6, 0, 0],
            [0, 0, -22 * L * c, 0, 4 * L * L * c, 0, 0, 0, -13 * L * c, 0, -3 * L * L * c, 0],
            [0, 22 * L * c, 0, 0, 0, 4 * L * L * c, 0, 13 * L * c, 0, 0, 0, -3 * L * L * c],
            [m / 6, 0, 0, 0, 0, 0, m / 3, 0, 0, 0, 0, 0],
            [0, 54 * c, 0, 0, 0, 13 * L * c, 0, 156 * c, 0, 0, 0, -22 * L * c],
            [0, 0, 54 * c, 0, -13 * L * c, 0, 0, 0, 156 * c, 0, 22 * L * c, 0],
            [0, 0, 0, r / 6, 0, 0, 0, 0, 0, r / 3, 0, 0],
            [0, 0, 13 * L * c, 0, -3 * L * L * c, 0, 0, 0, 22 * L * c, 0, 4 * L * L * c, 0],
            [0, -13 * L * c, 0, 0, 0, -3 * L * L * c, 0, -22 * L * c, 0, 0, 0, 4 * L * L * c],
        ]
    )


def sympy_element_matrices():
    """K and M (12×12) integrated by SymPy from the shape functions, with the slope–rotation
    relations taken from the right-hand rule (rotation θ moves the axis point ds·ex by θ × ds·ex)."""
    s, L = sympy.symbols("s L", positive=True)
    E_, G_, A_, J_, Iy_, Iz_, rho_ = sympy.symbols("E G A J I_y I_z rho", positive=True)
    d = sympy.symbols("u1 v1 w1 tx1 ty1 tz1 u2 v2 w2 tx2 ty2 tz2")
    u1, v1, w1, tx1, ty1, tz1, u2, v2, w2, tx2, ty2, tz2 = d

    def slopes(tx, ty, tz):  # d(u, v, w)/ds of the axis for nodal rotation (tx, ty, tz)
        return sympy.Matrix([tx, ty, tz]).cross(sympy.Matrix([1, 0, 0]))

    slope1, slope2 = slopes(tx1, ty1, tz1), slopes(tx2, ty2, tz2)

    def cubic(value1, slope_1, value2, slope_2):
        c = sympy.symbols("c0:4")
        f = c[0] + c[1] * s + c[2] * s**2 + c[3] * s**3
        equations = [
            f.subs(s, 0) - value1,
            sympy.diff(f, s).subs(s, 0) - slope_1,
            f.subs(s, L) - value2,
            sympy.diff(f, s).subs(s, L) - slope_2,
        ]
        return sympy.expand(f.subs(sympy.solve(equations, c)))

    u = u1 + (u2 - u1) * s / L
    theta = tx1 + (tx2 - tx1) * s / L
    v = cubic(v1, slope1[1], v2, slope2[1])
    w = cubic(w1, slope1[2], w2, slope2[2])
    strain = (
        E_ * A_ * sympy.diff(u, s) ** 2
        + G_ * J_ * sympy.diff(theta, s) ** 2
        + E_ * Iz_ * sympy.diff(v, s, 2) ** 2
        + E_ * Iy_ * sympy.diff(w, s, 2) ** 2
    ) / 2
    kinetic = (rho_ * A_ * (u**2 + v**2 + w**2) + rho_ * J_ * theta**2) / 2  # with velocities = d
    energy_k = sympy.integrate(sympy.expand(strain), (s, 0, L))
    energy_m = sympy.integrate(sympy.expand(kinetic), (s, 0, L))
    K = sympy.hessian(energy_k, d)
    M = sympy.hessian(energy_m, d)
    values = {L: LENGTH, E_: E, G_: G, A_: AREA, J_: J, Iy_: IY, Iz_: IZ, rho_: RHO}
    return np.array(K.subs(values), float), np.array(M.subs(values), float)


@pytest.fixture(scope="module")
def sympy_matrices():
    return sympy_element_matrices()


def test_shear_modulus_is_isotropic():
    assert beam.shear_modulus(2.5e10, 0.2) == pytest.approx(2.5e10 / 2.4, rel=1e-15)


def test_stiffness_matches_textbook_closed_form():
    k = beam.local_stiffness(LENGTH, E, G, AREA, J, IY, IZ)
    np.testing.assert_allclose(k, textbook_stiffness(LENGTH, E, G, AREA, J, IY, IZ), rtol=1e-13, atol=0)


def test_mass_matches_textbook_closed_form():
    m = beam.local_mass(LENGTH, RHO, AREA, J)
    np.testing.assert_allclose(m, textbook_mass(LENGTH, RHO, AREA, J), rtol=1e-13, atol=0)


def test_stiffness_matches_sympy_integration(sympy_matrices):
    k_sym, _ = sympy_matrices
    k = beam.local_stiffness(LENGTH, E, G, AREA, J, IY, IZ)
    np.testing.assert_allclose(k, k_sym, rtol=1e-12, atol=1e-12 * np.abs(k).max())


def test_mass_matches_sympy_integration(sympy_matrices):
    _, m_sym = sympy_matrices
    m = beam.local_mass(LENGTH, RHO, AREA, J)
    np.testing.assert_allclose(m, m_sym, rtol=1e-12, atol=1e-12 * np.abs(m).max())


def test_hermite_functions_interpolate_values_and_slopes():
    xi = np.array([0.0, 1.0])
    n, dn = beam.hermite(xi, LENGTH), beam.hermite_slope(xi, LENGTH)
    np.testing.assert_allclose(n, [[1, 0, 0, 0], [0, 0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(dn, [[0, 1, 0, 0], [0, 0, 0, 1]], atol=1e-15)
    # the slope function is the derivative of the value function (central difference)
    xi = np.linspace(0.1, 0.9, 5)
    step = 1e-6
    numeric = (beam.hermite(xi + step, LENGTH) - beam.hermite(xi - step, LENGTH)) / (2 * step * LENGTH)
    np.testing.assert_allclose(beam.hermite_slope(xi, LENGTH), numeric, rtol=1e-7, atol=1e-9)


def _oblique_axes():
    start, end = np.array([1.0, -2.0, 0.5]), np.array([1.0, -2.0, 0.5]) + LENGTH * np.array([1.0, 2.0, 2.0]) / 3
    return start, end, beam.local_axes(start, end, np.array([0.0, 0.0, 1.0]))


def test_local_axes_are_right_handed_orthonormal():
    _, _, axes = _oblique_axes()
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(axes) == pytest.approx(1.0, abs=1e-14)
    with pytest.raises(ValueError):
        beam.local_axes(np.zeros(3), np.array([0, 0, 2.0]), np.array([0, 0, 1.0]))


def test_rigid_motion_of_oblique_element_has_no_elastic_force_and_full_inertia():
    start, end, axes = _oblique_axes()
    k = beam.to_global(beam.local_stiffness(LENGTH, E, G, AREA, J, IY, IZ), axes)
    m = beam.to_global(beam.local_mass(LENGTH, RHO, AREA, J), axes)
    rng = np.random.default_rng(3)
    translation, rotation = rng.normal(size=3), rng.normal(size=3)
    rigid = np.concatenate(
        [translation + np.cross(rotation, start), rotation, translation + np.cross(rotation, end), rotation]
    )
    assert np.linalg.norm(k @ rigid) < 1e-12 * np.linalg.norm(k, 2) * np.linalg.norm(rigid)
    # kinetic energy of a rigid translation: the element mass ρAL
    pure_translation = np.tile(np.concatenate([translation, np.zeros(3)]), 2)
    assert pure_translation @ m @ pure_translation == pytest.approx(RHO * AREA * LENGTH * translation @ translation)
    # spin about the element axis: ρ·J·L
    spin = np.tile(np.concatenate([np.zeros(3), axes[0]]), 2)
    assert spin @ m @ spin == pytest.approx(RHO * J * LENGTH, rel=1e-12)


def test_rotation_preserves_spectrum():
    _, _, axes = _oblique_axes()
    k_local = beam.local_stiffness(LENGTH, E, G, AREA, J, IY, IZ)
    t = beam.transformation(axes)
    np.testing.assert_allclose(t @ t.T, np.eye(12), atol=1e-15)
    np.testing.assert_allclose(
        np.linalg.eigvalsh(beam.to_global(k_local, axes)), np.linalg.eigvalsh(k_local), rtol=1e-9,
        atol=1e-9 * np.abs(k_local).max(),
    )


# --- cantilever along an oblique axis: the first five frequencies of both bending planes -------


def _cantilever_bending_frequencies(n_elements: int):
    """First five FE frequencies (rad/s) of bending about local z and about local y of a
    cantilever along an oblique global axis, clamped at its start."""
    total = 10.0
    start = np.array([0.5, 1.0, -0.3])
    direction = np.array([2.0, -1.0, 2.0]) / 3.0
    nodes = start + np.outer(np.linspace(0.0, total, n_elements + 1), direction)
    axes = beam.local_axes(nodes[0], nodes[1], np.array([1.0, 1.0, 0.0]))
    h = total / n_elements
    k_e = beam.to_global(beam.local_stiffness(h, E, G, AREA, J, IY, IZ), axes)
    m_e = beam.to_global(beam.local_mass(h, RHO, AREA, J), axes)
    n_dof = 6 * (n_elements + 1)
    K, M = np.zeros((n_dof, n_dof)), np.zeros((n_dof, n_dof))
    for e in range(n_elements):
        dofs = np.arange(6 * e, 6 * e + 12)
        K[np.ix_(dofs, dofs)] += k_e
        M[np.ix_(dofs, dofs)] += m_e
    free = np.arange(6, n_dof)
    eigenvalues, vectors = scipy.linalg.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)])
    local = np.einsum("ab,ntbm->ntam", axes, vectors.reshape(n_elements, 2, 3, -1)).reshape(len(free), -1)
    # plane of each mode: displacement along local y (bending about z) or local z (about y)
    along_y = np.linalg.norm(local[1::6], axis=0)
    along_z = np.linalg.norm(local[2::6], axis=0)
    along_axis = np.linalg.norm(local[0::6], axis=0) + np.linalg.norm(local[3::6], axis=0)
    omega = np.sqrt(eigenvalues)
    bending_z = omega[(along_y > along_z) & (along_y > along_axis)][:5]
    bending_y = omega[(along_z > along_y) & (along_z > along_axis)][:5]
    return total, bending_z, bending_y


def _cantilever_exact(total, inertia):
    # roots of cos β·cosh β + 1 = 0, written as cos β + 1/cosh β = 0 to stay well scaled
    roots = [
        scipy.optimize.brentq(
            lambda b: np.cos(b) + 1.0 / np.cosh(b), (n - 0.5) * np.pi - 1.0, (n - 0.5) * np.pi + 1.0, xtol=1e-15
        )
        for n in range(1, 6)
    ]
    return (np.array(roots) / total) ** 2 * np.sqrt(E * inertia / (RHO * AREA))


def test_cantilever_frequencies_converge_at_fourth_order_in_both_planes():
    errors = {}
    # (mesh 40 would put mode 1's error, ~3e-9, at the dense eigensolver's round-off)
    for n in (10, 20):
        total, bending_z, bending_y = _cantilever_bending_frequencies(n)
        errors[n] = (
            bending_z / _cantilever_exact(total, IZ) - 1.0,
            bending_y / _cantilever_exact(total, IY) - 1.0,
        )
    for plane in (0, 1):
        coarse, fine = errors[10][plane], errors[20][plane]
        assert np.all(coarse > 0) and np.all(fine > 0)  # consistent mass: bounds from above
        assert np.all(fine < 2e-4)
        rate = np.log2(coarse / fine)
        assert np.all((rate > 3.8) & (rate < 4.2)), rate
