"""The Newmark step's product over the parts of a system that its matrices do not couple.

Why: the dense step of :func:`~tbsym.solve.engine.engine.newmark` multiplies ``G = A⁻¹[I, −C, −K]``
with every column, zeros included. A train–bridge system couples a vehicle to the others only
through the bridge, and a vehicle before or past the bridge to nothing: its rows of ``G`` vanish
outside its own coordinates. On the paper's case about 4.6 of 11 vehicles are off the bridge on
average, and the dense product spends about half its operations on zeros.

How: whenever the sparsity pattern of (M, C, K) changes, the DOFs are split into parts that no
coupling joins (:func:`uncoupled_parts`). The parts of the size that occurs at least twice, has at
least :data:`MIN_BATCHED_SIZE` DOFs and holds the most DOFs (the vehicles off the bridge) are
*batched*; everything else (the bridge with the vehicles on it, lone or tiny parts) forms the
*coupled group*. The state is held per DOF with its three rows side by side, in a DOF
order that puts the coupled group first and each batched component after it, so that each is
one contiguous block of rows:

    X[i] = [load coefficient; ṽ; ũ] of DOF order[i]          (n, 3, ncr)

and per step

    [a; y; checksum]_coupled = [G_D; H_D; 1ᵀG_D]·X_D          one gemm
    [a; checksum]_c           = [G_c; 1ᵀG_c]·X_c               one batched matmul over c
    y                        += H_c·X_c                        components the outputs read

with ``H`` the output rows ``Ca_eff·G + [D, Cv, Cu]`` of the engine (module notes of
:mod:`tbsym.solve.engine.engine`). The numbers are those of the dense step up to rounding (the
sums run over fewer zeros; tests/test_engine_decoupled.py).

The velocity predictor is held as ``Δt·ṽ`` and the product gives ``Δt²·a`` (the columns of ``G``
and ``H`` scaled once per formation), so that the predictors of the next step are two additions,
``Δt·ṽ += Δt²·a`` and ``ũ += Δt·ṽ``, with no multiplication pass over the state. The vehicles
off the bridge keep their matrices from step to step: their blocks are formed again only when
those matrices (or the output rows that read them) change.

Plain load blocks only (pattern identity): the load coefficient of DOF i is its load.
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.engine.newmark_kernels import advance_held_predictors, explicit_inverse

__all__ = ["BlockFormer", "DecoupledBlocks", "DecoupledStep", "MIN_BATCHED_SIZE"]

#: Smallest component batched on its own; smaller ones (a bridge mode with no vehicle on the
#: bridge is a component of one DOF) join the coupled group, where BLAS runs at its rate.
MIN_BATCHED_SIZE = 8


def uncoupled_parts(M, C, K) -> list[np.ndarray]:
    """The DOFs of (M, C, K) as parts that no coupling joins: the largest connected component of
    the matrices' pattern first, then the other DOFs in runs, in order.

    A run is the smallest sequence of consecutive DOFs (the largest component's taken out) that
    holds whole components: a vehicle off the bridge, whose lateral and vertical motions are
    separate components with their coordinates interleaved, is one run; a bridge mode that
    nothing couples is a run of one. The largest component (the bridge with the vehicles on it)
    is taken out first because it spans the DOFs of the vehicles still before it.
    """
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    _, label = connected_components(csr_array((M != 0.0) | (C != 0.0) | (K != 0.0)), directed=False)
    core = np.flatnonzero(label == np.argmax(np.bincount(label)))
    rest = np.setdiff1d(np.arange(M.shape[0]), core)
    if rest.size == 0:
        return [core]
    position = np.arange(rest.size)
    rest_label = label[rest]
    last = np.zeros(label.max() + 1, dtype=int)
    np.maximum.at(last, rest_label, position)
    reach = np.maximum.accumulate(last[rest_label])  # the furthest position joined to any up to here
    ends = np.flatnonzero(reach == position)  # a run closes where nothing reaches beyond it
    starts = np.concatenate([[0], ends[:-1] + 1])
    return [core] + [rest[a:b + 1] for a, b in zip(starts, ends)]


def _runs(order: np.ndarray) -> list[tuple[int, int, int]]:
    """``order`` as runs of consecutive DOFs: (first position, first DOF, length)."""
    breaks = np.flatnonzero(np.diff(order) != 1) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [order.size]])
    return [(int(a), int(order[a]), int(b - a)) for a, b in zip(starts, ends)]


def _interleaved(inverse: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """``A⁻¹[I, −C, −K]`` with the columns of each DOF side by side: (…, s, 3s), for one block or
    a stack of them."""
    s = inverse.shape[-1]
    G = np.empty((*inverse.shape[:-1], s, 3), dtype=inverse.dtype)
    G[..., 0] = inverse
    np.matmul(inverse, C, out=G[..., 1])
    np.matmul(inverse, K, out=G[..., 2])
    np.negative(G[..., 1:], out=G[..., 1:])
    return G.reshape(*inverse.shape[:-1], 3 * s)


def _output_block(blocks, dofs: np.ndarray, G: np.ndarray, dt: float, gamma: float, beta: float) -> np.ndarray:
    """The output rows (n_out, 3s) on the interleaved state of the DOFs ``dofs``."""
    Cu, Cv, Ca, D = blocks
    Ca_eff = Ca[:, dofs] + (beta * dt * dt) * Cu[:, dofs] + (gamma * dt) * Cv[:, dofs]
    direct = np.stack([D[:, dofs], Cv[:, dofs], Cu[:, dofs]], axis=2).reshape(Ca.shape[0], 3 * dofs.size)
    return Ca_eff @ G + direct


def _on_held_state(rows: np.ndarray, dt: float) -> np.ndarray:
    """Rows on the interleaved state [load; ṽ; ũ] made rows on the held state [load; Δt·ṽ; ũ], in
    place (returned)."""
    rows[..., 1::3] *= 1.0 / dt
    return rows


def _acceleration_rows(G: np.ndarray, dt: float) -> np.ndarray:
    """``Δt²·G`` on the held state, in place (returned): the rows whose product is ``Δt²·a``."""
    G *= dt * dt
    return _on_held_state(G, dt)


class DecoupledBlocks:
    """The blocks of one formation (:class:`BlockFormer`): the DOF order and its runs, the sizes
    of the coupled group and of the batched parts, and the rows of the step's product on the held
    state. Never written after it is formed, so that a step can use it while the next is formed."""

    __slots__ = ("order", "runs", "n_coupled", "size", "count", "G_coupled", "G_batched", "H_read")

    def __init__(self, order, runs, n_coupled, size, count, G_coupled, G_batched, H_read):
        self.order, self.runs = order, runs
        self.n_coupled, self.size, self.count = n_coupled, size, count
        self.G_coupled, self.G_batched, self.H_read = G_coupled, G_batched, H_read


class BlockFormer:
    """Forms the :class:`DecoupledBlocks` of a step from its matrices: plans the DOF order at
    every change of their coupling pattern, and keeps the batched parts' blocks while their
    matrices (and the output rows on them) stay as they were.

    ``n`` DOFs, ``n_out`` output rows, ``dt`` (s), ``gamma``, ``beta`` the Newmark parameters,
    ``work`` the dtype of the product (blocks formed in float64, rounded once)."""

    def __init__(self, n: int, n_out: int, dt: float, gamma: float, beta: float, work):
        self.n, self.n_out, self.work = n, n_out, work
        self.dt, self.gamma, self.beta = dt, gamma, beta
        self._pattern = None
        self._plan = None  # (order, runs, n_coupled, size, count)
        self._batched_inputs = None  # what the batched blocks were formed from
        self._batched = (None, [])  # (G_batched, H_read)

    def _replan(self, M, C, K) -> None:
        """The DOF order for the parts of (M, C, K): coupled group, then batched parts."""
        pattern = (M != 0.0) | (C != 0.0) | (K != 0.0)
        if self._pattern is not None and np.array_equal(pattern, self._pattern):
            return
        self._pattern = pattern
        core, *parts = uncoupled_parts(M, C, K)
        sizes = np.array([p.size for p in parts], dtype=int)
        batched_size, batched_dofs = 0, 0  # the size class holding the most DOFs
        for size in np.unique(sizes):
            count = int(np.sum(sizes == size))
            if size >= MIN_BATCHED_SIZE and count >= 2 and count * size > batched_dofs:
                batched_size, batched_dofs = int(size), int(count * size)
        batched = [p for p in parts if p.size == batched_size]
        coupled = np.sort(np.concatenate([core] + [p for p in parts if p.size != batched_size]))
        order = np.concatenate([coupled, *batched]).astype(int)
        if self._plan is not None and np.array_equal(order, self._plan[0]):
            order = self._plan[0]  # the same array: a step sees at once that the order holds
        self._plan = (order, _runs(order), coupled.size, batched_size, len(batched))
        self._batched_inputs = None

    def form(self, M, C, K, output_blocks, t: float) -> DecoupledBlocks:
        """The blocks of ``G`` and of the output rows at the matrices of time t (s)."""
        self._replan(M, C, K)
        order, runs, nc, s, k = self._plan
        dt, gamma, beta, n_out = self.dt, self.gamma, self.beta, self.n_out
        coupled = order[:nc]
        grid = np.ix_(coupled, coupled)
        C_c, K_c = C[grid], K[grid]
        A = M[grid] + (gamma * dt) * C_c + (beta * dt * dt) * K_c
        G = _interleaved(explicit_inverse(A, t), C_c, K_c)
        G_coupled = np.empty((nc + n_out + 1, 3 * nc), dtype=self.work)
        if n_out:
            G_coupled[nc:nc + n_out] = _on_held_state(_output_block(output_blocks, coupled, G, dt, gamma, beta), dt)
        _acceleration_rows(G, dt)
        G_coupled[:nc] = G
        G_coupled[-1] = G.sum(axis=0)
        if k:
            self._form_batched(M, C, K, output_blocks, t)
        return DecoupledBlocks(order, runs, nc, s, k, G_coupled, *self._batched)

    def _form_batched(self, M, C, K, output_blocks, t: float) -> None:
        """The blocks of the batched parts, formed again only when their matrices or the output
        rows on them changed (the vehicles off the bridge keep theirs)."""
        dt, gamma, beta = self.dt, self.gamma, self.beta
        order, _, nc, s, k = self._plan
        dofs = order[nc:].reshape(k, s)
        index = dofs[:, :, None], dofs[:, None, :]
        inputs = [M[index], C[index], K[index]]
        if self.n_out:
            inputs += [block[:, dofs] for block in output_blocks]
        if self._batched_inputs is not None and all(np.array_equal(a, b) for a, b in zip(inputs, self._batched_inputs)):
            return
        self._batched_inputs = inputs
        A = inputs[0] + (gamma * dt) * inputs[1] + (beta * dt * dt) * inputs[2]
        try:
            inverse = np.linalg.inv(A)
        except np.linalg.LinAlgError:  # name the time as the dense step does
            inverse = np.array([explicit_inverse(block, t) for block in A])
        G_all = _interleaved(inverse, inputs[1], inputs[2])
        H_read = []  # (component index, its output rows) of the components the outputs read
        if self.n_out:
            Cu, Cv, Ca, D = output_blocks
            reads = np.abs(Cu) + np.abs(Cv) + np.abs(Ca) + np.abs(D)
            for c in range(k):
                if np.any(reads[:, dofs[c]]):
                    H = _output_block(output_blocks, dofs[c], G_all[c], dt, gamma, beta)
                    H_read.append((c, _on_held_state(H, dt).astype(self.work)))
        _acceleration_rows(G_all, dt)
        G_batched = np.empty((k, s + 1, 3 * s), dtype=self.work)
        G_batched[:, :s] = G_all
        G_batched[:, s] = G_all.sum(axis=1)
        self._batched = (G_batched, H_read)


class DecoupledStep:
    """The state and the per-step product of :func:`~tbsym.solve.engine.engine.newmark` over the
    uncoupled parts of its matrices (module notes), on the blocks of a :class:`BlockFormer`.

    ``X0`` the stacked predictor block of the dense engine, rows [loads (n); ṽ (n); ũ (n)], real
    columns in the work precision; ``n_out`` output rows; ``dt`` (s) the step.
    """

    def __init__(self, X0: np.ndarray, n: int, n_out: int, dt: float):
        self.n, self.n_out = n, n_out
        self.ncr = X0.shape[1]
        self.work = X0.dtype
        self.dt = dt
        self.order = np.arange(n)
        self.X = np.ascontiguousarray(X0.reshape(3, n, self.ncr).transpose(1, 0, 2))
        self.X[:, 1] *= dt  # held as Δt·ṽ (module notes)
        self.blocks = None

    def use(self, blocks: DecoupledBlocks) -> None:
        """Multiply with ``blocks`` from this step on, moving the state to their DOF order."""
        previous = self.blocks
        if blocks.order is not self.order and not np.array_equal(blocks.order, self.order):
            old_position = np.empty(self.n, dtype=int)
            old_position[self.order] = np.arange(self.n)
            self.X = self.X[old_position[blocks.order]]
        self.order = blocks.order
        if previous is None or (previous.n_coupled, previous.size, previous.count) != \
                (blocks.n_coupled, blocks.size, blocks.count):
            self.Z_coupled = np.empty((blocks.n_coupled + self.n_out + 1, self.ncr), dtype=self.work)
            self.Z_batched = np.empty((blocks.count, blocks.size + 1, self.ncr), dtype=self.work)
        self.blocks = blocks

    # -- the step ---------------------------------------------------------------------------
    def set_loads(self, coefficients: np.ndarray) -> None:
        """The load rows (n, ncr) of the step, in the original DOF order."""
        for first, source, length in self.blocks.runs:  # slices: no gathered temporary
            self.X[first:first + length, 0, :] = coefficients[source:source + length]

    def product(self) -> None:
        b = self.blocks
        nc, s, k = b.n_coupled, b.size, b.count
        np.matmul(b.G_coupled, self.X[:nc].reshape(3 * nc, self.ncr), out=self.Z_coupled)
        if k:
            batched = self.X[nc:].reshape(k, 3 * s, self.ncr)
            np.matmul(b.G_batched, batched, out=self.Z_batched)
            y = self.Z_coupled[nc : nc + self.n_out]
            for c, H in b.H_read:
                y += H @ batched[c]

    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.Z_coupled[-1])) and np.all(np.isfinite(self.Z_batched[:, -1])))

    @property
    def outputs(self) -> np.ndarray:
        nc = self.blocks.n_coupled
        return self.Z_coupled[nc : nc + self.n_out]

    def advance(self, extra_u: float) -> None:
        """ũ, ṽ of the next step from this step's accelerations (``extra_u`` = (γ − ½)Δt², the
        coefficient of a in ũ): the coupled group, then every batched part in one pass."""
        b = self.blocks
        nc, s, k = b.n_coupled, b.size, b.count
        held_extra = extra_u / (self.dt * self.dt)  # the coefficient of the product's Δt²·a
        advance_held_predictors(self.Z_coupled[:nc], self.X[:nc, 1], self.X[:nc, 2], held_extra)
        if k:
            batched = self.X[nc:].reshape(k, s, 3, self.ncr)
            advance_held_predictors(self.Z_batched[:, :s], batched[:, :, 1], batched[:, :, 2], held_extra)

    # -- the state in the original DOF order ----------------------------------------------
    def _original(self, permuted: np.ndarray) -> np.ndarray:
        out = np.empty_like(permuted)
        out[self.order] = permuted
        return out

    def acceleration(self) -> np.ndarray:
        """(n, ncr) this step's accelerations in the original DOF order."""
        b = self.blocks
        nc, s, k = b.n_coupled, b.size, b.count
        permuted = np.concatenate([self.Z_coupled[:nc], self.Z_batched[:, :s].reshape(k * s, self.ncr)])
        return self._original(permuted) * (1.0 / (self.dt * self.dt))

    def loads(self) -> np.ndarray:
        return self._original(np.ascontiguousarray(self.X[:, 0]))

    def velocity_predictor(self) -> np.ndarray:
        return self._original(np.ascontiguousarray(self.X[:, 1])) * (1.0 / self.dt)

    def displacement_predictor(self) -> np.ndarray:
        return self._original(np.ascontiguousarray(self.X[:, 2]))

    def largest_displacement(self) -> float:
        U = self.X[:, 2]
        return float(max(U.max(), -U.min()))
