"""Systems whose parts couple to a hub through projections: the constant blocks and, per step, the
projections alone.

Why: a train on a bridge couples each vehicle (a *spoke*, s coordinates) to the bridge's modes
(the *hub*, h coordinates) only through the deck under its wheelsets, ``r`` deck-point
coordinates that are the modes projected by ``G_c(t)`` (r × h). Everything else of the matrices
is constant. Handing the engine ``G_c(t)`` instead of the dense matrices lets it eliminate the
spokes with r × r blocks formed once (:mod:`~tbsym.solve.engine.projected_blocks`), and spares
each step the assembly, the checks and the comparisons of three n × n matrices.

The matrices, with spoke c's DOFs ``spoke_dofs[c]`` and the hub's ``hub_dofs``::

    M_cc = M_s[c],   C_cc = C_s[c],   K_cc = K_s[c]                   (constant, s × s)
    M_hh = M_h + Σ_c G_cᵀ·M_p[c]·G_c   and C_hh, K_hh alike          (h × h)
    C_ch = C_x[c]·G_c,  K_ch = K_x[c]·G_c,  M_ch = 0,  C_hc = C_chᵀ, K_hc = K_chᵀ
    no coupling between two spokes

A spoke whose ``G_c`` is zero (a vehicle off the bridge) is coupled to nothing.

Units: those of the system's matrices (kg, N·s/m, N/m, or modal); ``G`` in deck-point units per
unit hub coordinate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.errors import InputError

__all__ = ["ProjectedCoupling", "ProjectedMatrices", "checked_projection"]


@dataclass(frozen=True, eq=False)
class ProjectedCoupling:
    """The constant part of a system of spokes coupled to a hub through projections (module
    notes): ``spoke_dofs`` (k, s) and ``hub_dofs`` (h,) the DOFs, together every DOF of an
    ``n_dof`` system once; ``spoke`` (M_s, C_s, K_s) each (k, s, s); ``hub`` (M_h, C_h, K_h) each
    (h, h); ``cross`` (C_x, K_x) each (k, s, r); ``projected`` (M_p, C_p, K_p) each (k, r, r).
    Compared by identity: one object per system."""

    n_dof: int
    spoke_dofs: np.ndarray
    hub_dofs: np.ndarray
    spoke: tuple[np.ndarray, np.ndarray, np.ndarray]
    hub: tuple[np.ndarray, np.ndarray, np.ndarray]
    cross: tuple[np.ndarray, np.ndarray]
    projected: tuple[np.ndarray, np.ndarray, np.ndarray]

    def __post_init__(self):
        k, s = self.spoke_dofs.shape
        h = self.hub_dofs.size
        r = self.projected[0].shape[-1]
        every = np.sort(np.concatenate([self.spoke_dofs.ravel(), self.hub_dofs]))
        if not np.array_equal(every, np.arange(self.n_dof)):
            raise ValueError("ProjectedCoupling: the spokes' and the hub's DOFs must hold every DOF once")
        for name, blocks, shape in (("spoke", self.spoke, (k, s, s)), ("hub", self.hub, (h, h)),
                                    ("cross", self.cross, (k, s, r)), ("projected", self.projected, (k, r, r))):
            if any(np.shape(block) != shape for block in blocks):
                raise ValueError(f"ProjectedCoupling.{name}: blocks of shape {shape} expected")

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(spokes k, their size s, projection rows r, hub DOFs h)."""
        k, s = self.spoke_dofs.shape
        return k, s, self.projected[0].shape[-1], self.hub_dofs.size

    def dense(self, G: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, C, K) (n_dof × n_dof) at the projections ``G`` (k, r, h)."""
        n, hub = self.n_dof, self.hub_dofs
        grid = np.ix_(hub, hub)
        across = [self.cross[0] @ G, self.cross[1] @ G]  # (k, s, h): C_ch, K_ch
        flat = G.reshape(-1, hub.size)
        dense = []
        for which in range(3):
            matrix = np.zeros((n, n))
            for c, dofs in enumerate(self.spoke_dofs):
                matrix[np.ix_(dofs, dofs)] = self.spoke[which][c]
                if which:
                    matrix[np.ix_(dofs, hub)] = across[which - 1][c]
                    matrix[np.ix_(hub, dofs)] = across[which - 1][c].T
            matrix[grid] = self.hub[which] + flat.T @ (self.projected[which] @ G).reshape(-1, hub.size)
            dense.append(matrix)
        return tuple(dense)


class ProjectedMatrices:
    """The matrices of a step of a :class:`ProjectedCoupling` system: its ``coupling`` and the
    projections ``G`` (k, r, h) at the step."""

    __slots__ = ("coupling", "G")

    def __init__(self, coupling: ProjectedCoupling, G: np.ndarray):
        self.coupling, self.G = coupling, G

    def dense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.coupling.dense(self.G)


def checked_projection(matrices, coupling: ProjectedCoupling | None, where: str) -> ProjectedMatrices:
    """``matrices`` as a :class:`ProjectedMatrices` of ``coupling`` (the first step's; None: any)
    with finite float projections of its shape, else InputError naming ``where``."""
    if not isinstance(matrices, ProjectedMatrices):
        raise InputError(f"{where}: projected_matrices must return ProjectedMatrices")
    if coupling is not None and matrices.coupling is not coupling:
        raise InputError(f"{where}: the projected system changed its constant blocks during the run")
    k, _, r, h = matrices.coupling.shape
    G = np.asarray(matrices.G, dtype=float)
    if G.shape != (k, r, h):
        raise InputError(f"{where}: projections shape {G.shape}: expected ({k}, {r}, {h})")
    if not np.all(np.isfinite(G)):
        raise InputError(f"{where}: the projections contain NaN or inf; expected finite numbers")
    return ProjectedMatrices(matrices.coupling, G)
