"""The Newmark step's product over the parts of a system that its matrices do not couple, and
over a hub that couples the others only through itself.

Why: the dense step of :func:`~tbsym.solve.engine.engine.newmark` multiplies ``G = A⁻¹[I, −C, −K]``
with every column, zeros included, and forms ``A⁻¹`` of the whole system at every change of the
matrices. A train–bridge system couples a vehicle to the others only through the bridge, and a
vehicle before or past the bridge to nothing: its rows of ``G`` vanish outside its own
coordinates, and the vehicles on the bridge meet only in the bridge's modes.

How: whenever the sparsity pattern of (M, C, K) changes, the DOFs are split
(:meth:`BlockFormer._replan`) into

* the *hub*: the DOFs whose removal cuts the largest connected component of the pattern into
  small pieces (:func:`hub_of`, the bridge modes), with every part too small or too rare to batch;
* the *spokes*: the parts of the one size that occurs at least twice, has at least
  :data:`MIN_BATCHED_SIZE` DOFs and holds the most DOFs (the vehicles), each coupled to no other
  spoke and, when *attached*, to the hub (a vehicle on the bridge).

The state is held per DOF with its three rows side by side, in a DOF order that puts the
detached spokes first, then the attached ones, then the hub, so that each is one contiguous block
of rows:

    X[i] = [load coefficient; ṽ; ũ] of DOF order[i]          (n, 3, ncr)

With ``A = M + γΔt·C + βΔt²·K`` split as spokes ``s`` and hub ``h`` (no spoke–spoke blocks), the
step ``A·a = F − C·ṽ − K·ũ`` is solved by block elimination of the spokes: with ``P = A_ss⁻¹[I, −C_ss, −K_ss]``
(per spoke), the Schur complement ``S = A_hh − A_hs·A_ss⁻¹·A_sh`` and
``G_h = S⁻¹·([0, −C_hs, −K_hs] − A_hs·P  |  [I, −(C_hh − T·C_sh), −(K_hh − T·K_sh)])``, ``T = A_hs·A_ss⁻¹``,
per step

    [checksum; a_h]            = [1ᵀG_h; G_h]·X_attached+hub            one gemm
    [v_h; u_h]                 = [ṽ_h + γΔt·a_h; ũ_h + βΔt²·a_h]         the hub's corrected state
    [a; checksum]_c            = [P_c; 1ᵀP_c]·X_c                        one batched matmul over spokes c
    a_c                       += Q_c·[(a_h); v_h; u_h]                   attached spokes, one gemm
    y                          = R·[a_h; v_h; u_h] + Σ H_c·X_c           spokes the outputs read

with ``Q_c = −A_cc⁻¹[M_ch, C_ch, K_ch]`` (the a_h block only where M couples), ``H_c`` the output
rows ``Ca_eff·P_c + [D, Cv, Cu]`` of a spoke and ``R = [Ca_h, Cv_h, Cu_h] + Σ Ca_eff,c·Q_c`` (module
notes of :mod:`tbsym.solve.engine.engine`). The numbers are those of the dense step up to rounding
(tests/test_engine_decoupled.py). A formation costs the spokes' small inverses (kept while their
matrices stay as they were), a few products of the hub's size and one inverse of ``S``, instead of
the inverse of the whole coupled group and two products of its cube.

The velocity predictor is held as ``Δt·ṽ`` and the products give ``Δt²·a`` (the blocks' columns
scaled once per formation), so that the predictors of the next step are two additions,
``Δt·ṽ += Δt²·a`` and ``ũ += Δt·ṽ``, with no multiplication pass over the state.

Plain load blocks only (pattern identity): the load coefficient of DOF i is its load.
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.engine.newmark_kernels import advance_held_predictors, explicit_inverse

__all__ = ["BlockFormer", "DecoupledBlocks", "DecoupledStep", "MIN_BATCHED_SIZE", "MAX_SPOKE_SIZE", "acceleration_rows",
           "dof_runs", "held_spoke_rows", "interleaved_gain", "on_held_state", "output_rows", "spoke_inverses",
           "with_checksum"]

#: Smallest part batched as a spoke; smaller ones (a bridge mode with no vehicle on the bridge is
#: a part of one DOF) join the hub, where BLAS runs at its rate.
MIN_BATCHED_SIZE = 8
#: Largest piece the hub may leave of the largest component: the spokes are small blocks.
MAX_SPOKE_SIZE = 32


def _labels(pattern: np.ndarray) -> np.ndarray:
    """The connected component of every DOF of a pattern."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    return connected_components(csr_array(pattern), directed=False)[1]


def _runs_of(dofs: np.ndarray, label: np.ndarray) -> list[np.ndarray]:
    """``dofs`` (sorted) in runs: the smallest sequences of consecutive entries that hold whole
    components (``label`` of each entry); a vehicle whose lateral and vertical motions are
    separate components with interleaved coordinates is one run."""
    if dofs.size == 0:
        return []
    position = np.arange(dofs.size)
    _, dense_label = np.unique(label, return_inverse=True)
    last = np.zeros(dense_label.max() + 1, dtype=int)
    np.maximum.at(last, dense_label, position)
    reach = np.maximum.accumulate(last[dense_label])  # the furthest position joined to any up to here
    ends = np.flatnonzero(reach == position)  # a run closes where nothing reaches beyond it
    starts = np.concatenate([[0], ends[:-1] + 1])
    return [dofs[a:b + 1] for a, b in zip(starts, ends)]


def uncoupled_parts(M, C, K) -> list[np.ndarray]:
    """The DOFs of (M, C, K) as parts that no coupling joins: the largest connected component of
    the matrices' pattern first, then the other DOFs in runs (:func:`_runs_of`), in order.

    A bridge mode that nothing couples is a run of one. The largest component (the bridge with
    the vehicles on it) is taken out first because it spans the DOFs of the vehicles still before it.
    """
    return _parts_of((M != 0.0) | (C != 0.0) | (K != 0.0))


def _parts_of(pattern: np.ndarray) -> list[np.ndarray]:
    """:func:`uncoupled_parts` of a pattern."""
    label = _labels(pattern)
    core = np.flatnonzero(label == np.argmax(np.bincount(label)))
    rest = np.setdiff1d(np.arange(pattern.shape[0]), core)
    return [core] + _runs_of(rest, label[rest])


def hub_of(pattern: np.ndarray, core: np.ndarray) -> np.ndarray:
    """The hub of the component ``core`` of a symmetric ``pattern`` (sorted DOFs): what couples
    the rest of it, the others only through itself.

    The DOFs are taken out most connected first (degrees updated as they go) until the rest falls
    into pieces (runs, :func:`_runs_of`) that :func:`cuts` accepts; the shortest such prefix is the
    hub. A core that no prefix cuts so (one vehicle on a bridge) is all hub.
    """
    sub = pattern[np.ix_(core, core)].copy()
    np.fill_diagonal(sub, False)
    degree = sub.sum(axis=1).astype(float)
    removal = []
    for _ in range(max(core.size - 2, 0)):
        i = int(np.argmax(degree))
        removal.append(i)
        degree -= sub[i]
        degree[i] = -np.inf
    removal = np.array(removal, dtype=int)

    def piece_sizes(count: int) -> np.ndarray:
        keep = np.ones(core.size, dtype=bool)
        keep[removal[:count]] = False
        return _piece_sizes(sub, core, keep)

    # the smallest count that leaves no piece too large (bisection: taking more out only splits),
    # then on until two pieces are large enough to batch, or none is
    lo, hi = 0, removal.size
    if hi == 0 or piece_sizes(hi).max() > MAX_SPOKE_SIZE:
        return core
    while lo < hi:
        mid = (lo + hi) // 2
        if piece_sizes(mid).max() <= MAX_SPOKE_SIZE:
            hi = mid
        else:
            lo = mid + 1
    for count in range(hi, removal.size + 1):
        sizes = piece_sizes(count)
        if _cut(sizes):
            return np.sort(core[removal[:count]])
        if sizes.max() < MIN_BATCHED_SIZE:
            break
    return core


def cuts(pattern: np.ndarray, core: np.ndarray, hub: np.ndarray) -> bool:
    """Whether ``hub`` (DOFs of the component ``core`` of a symmetric ``pattern``) leaves the rest
    of it in pieces of at most :data:`MAX_SPOKE_SIZE` DOFs, two or more of at least
    :data:`MIN_BATCHED_SIZE`: the test :func:`hub_of` applies, for a hub found before."""
    keep = ~np.isin(core, hub)
    if keep.all() or not keep.any():
        return False
    sub = pattern[np.ix_(core, core)]
    return _cut(_piece_sizes(sub, core, keep))


def _piece_sizes(sub: np.ndarray, core: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Sizes of the runs of the kept DOFs of a core (``sub`` its pattern): interleaved motions
    of a vehicle are one piece."""
    return np.array([run.size for run in _runs_of(core[keep], _labels(sub[np.ix_(keep, keep)]))])


def _cut(sizes: np.ndarray) -> bool:
    return sizes.max() <= MAX_SPOKE_SIZE and np.count_nonzero(sizes >= MIN_BATCHED_SIZE) >= 2


def _pairs(runs: list[np.ndarray]) -> list[np.ndarray]:
    """Consecutive runs joined two by two."""
    return [np.concatenate(runs[i:i + 2]) for i in range(0, len(runs), 2)]


def _spoke_size(parts: list[np.ndarray]) -> tuple[int, int]:
    """(DOFs held, size) of the size class of ``parts`` that holds the most DOFs among those of at
    least :data:`MIN_BATCHED_SIZE` DOFs that occur at least twice; (0, 0) if none."""
    sizes = np.array([p.size for p in parts], dtype=int)
    best = (0, 0)
    for size in np.unique(sizes):
        count = int(np.sum(sizes == size))
        if size >= MIN_BATCHED_SIZE and count >= 2 and count * size > best[0]:
            best = (int(count * size), int(size))
    return best


def dof_runs(order: np.ndarray) -> list[tuple[int, int, int]]:
    """``order`` as runs of consecutive DOFs: (first position, first DOF, length)."""
    breaks = np.flatnonzero(np.diff(order) != 1) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [order.size]])
    return [(int(a), int(order[a]), int(b - a)) for a, b in zip(starts, ends)]


def interleaved_gain(inverse: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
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


def on_held_state(rows: np.ndarray, dt: float) -> np.ndarray:
    """Rows on the interleaved state [load; ṽ; ũ] made rows on the held state [load; Δt·ṽ; ũ], in
    place (returned)."""
    rows[..., 1::3] *= 1.0 / dt
    return rows


def acceleration_rows(G: np.ndarray, dt: float) -> np.ndarray:
    """``Δt²·G`` on the held state, in place (returned): the rows whose product is ``Δt²·a``."""
    G *= dt * dt
    return on_held_state(G, dt)


def spoke_inverses(A: np.ndarray, t: float) -> np.ndarray:
    """The inverses of a stack of spoke blocks ``A`` (k, s, s) at time t (s); InputError naming
    the time, as the dense step does, when one is singular."""
    try:
        return np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return np.array([explicit_inverse(block, t) for block in A])


def with_checksum(rows: np.ndarray, work) -> np.ndarray:
    """``[1ᵀ·rows; rows]`` in ``work``: the rows of a product whose first value is the sum of the others."""
    out = np.empty((rows.shape[0] + 1, rows.shape[1]), dtype=work)
    out[1:] = rows
    out[0] = rows.sum(axis=0)
    return out


def held_spoke_rows(P: np.ndarray, dt: float, work) -> np.ndarray:
    """The spokes' product rows (k, s + 1, 3s) in ``work`` from their unscaled ``P`` (k, s, 3s):
    :func:`acceleration_rows`, then the checksum row last."""
    held = acceleration_rows(P.copy(), dt)
    k, s, _ = P.shape
    rows = np.empty((k, s + 1, 3 * s), dtype=work)
    rows[:, :s] = held
    rows[:, s] = held.sum(axis=1)
    return rows


class DecoupledBlocks:
    """The blocks of one formation (:class:`BlockFormer`), on the held state: the DOF order and its
    runs; ``count`` spokes of ``size`` DOFs, the last ``attached`` of them coupled to the ``hub``
    DOFs that follow; the rows of the hub's product ``G_hub`` (checksum first), of the spokes'
    ``P_spokes`` (k, size + 1, 3·size; checksum last), of their coupling ``Q`` (attached·size,
    rows of [a_h; Δt·v_h; u_h] from ``q_first``), and the output rows ``R`` on those hub rows,
    ``H_read`` (spoke, rows) and ``D_hub`` (the hub's load feed-through, or None). Never written
    after it is formed, so that a step can use it while the next is formed.

    ``through``: None, or the attached spokes' reach of the hub through a few rows each
    (:mod:`~tbsym.solve.engine.projected_blocks`): ``(Y, G_through)`` with ``Y`` (attached, r,
    3·size) the rows the spokes' state gives the hub and ``G_through`` (hub + 1, attached·r) their
    columns of the hub's product; ``G_hub`` then has the hub's own columns only."""

    __slots__ = ("order", "runs", "count", "size", "attached", "hub", "G_hub", "P_spokes", "Q", "q_first",
                 "R", "H_read", "D_hub", "through")

    def __init__(self, order, runs, count, size, attached, hub, G_hub, P_spokes, Q, q_first, R, H_read, D_hub,
                 through=None):
        self.order, self.runs = order, runs
        self.count, self.size, self.attached, self.hub = count, size, attached, hub
        self.G_hub, self.P_spokes, self.Q, self.q_first = G_hub, P_spokes, Q, q_first
        self.R, self.H_read, self.D_hub = R, H_read, D_hub
        self.through = through

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(spokes, their size, attached spokes, hub DOFs): what the step's work arrays depend on."""
        return self.count, self.size, self.attached, self.hub

    @property
    def through_rows(self) -> int:
        """The rows r each attached spoke gives the hub (0 without ``through``)."""
        return 0 if self.through is None else self.through[0].shape[1]


class BlockFormer:
    """Forms the :class:`DecoupledBlocks` of a step from its matrices: plans the DOF order at
    every change of their coupling pattern, keeps the spokes' inverses while their matrices stay
    as they were, and eliminates the attached spokes onto the hub (module notes).

    ``n`` DOFs, ``n_out`` output rows, ``dt`` (s), ``gamma``, ``beta`` the Newmark parameters,
    ``work`` the dtype of the product (blocks formed in float64, rounded once)."""

    def __init__(self, n: int, n_out: int, dt: float, gamma: float, beta: float, work):
        self.n, self.n_out, self.work = n, n_out, work
        self.dt, self.gamma, self.beta = dt, gamma, beta
        self._pattern = None
        self._pattern_buffers = (np.empty((n, n), dtype=bool), np.empty((n, n), dtype=bool))
        self._plan = None  # (order, runs, count, size, attached, whether M couples them to the hub)
        self._hub = None  # of the largest component, kept while it cuts
        self._spoke_inputs = None  # what the spokes' blocks were formed from
        self._spokes = None  # (A_ss⁻¹, P unscaled, P_spokes held)

    def _replan(self, M, C, K) -> None:
        """The DOF order for the parts of (M, C, K): detached spokes, attached spokes, hub."""
        pattern, scratch = self._pattern_buffers  # every step: no temporaries of n² values
        np.not_equal(M, 0.0, out=pattern)
        for matrix in (C, K):
            np.logical_or(pattern, np.not_equal(matrix, 0.0, out=scratch), out=pattern)
        if self._pattern is not None and np.array_equal(pattern, self._pattern):
            return
        self._pattern, self._pattern_buffers = pattern, (np.empty_like(pattern), scratch)
        core, *outside = _parts_of(pattern)
        if core.size <= MAX_SPOKE_SIZE:  # no hub: the core is a part like the others
            hub, runs = core[:0], [core] + outside
        else:
            symmetric = pattern | pattern.T
            # the hub found before, while it still cuts: the pattern changes whenever a wheelset
            # crosses a node where a mode shape vanishes, the hub hardly ever
            hub = self._hub
            if hub is None or not np.isin(hub, core).all() or not cuts(symmetric, core, hub):
                hub = self._hub = hub_of(symmetric, core)
            if hub.size == core.size:
                runs = outside
            else:  # the pieces the hub leaves, with the DOFs of theirs outside the core
                rest = np.setdiff1d(np.arange(self.n), hub)
                runs = _runs_of(rest, _labels(pattern[np.ix_(rest, rest)]))
        # runs one by one, or in consecutive pairs (a vehicle whose last coordinate only the
        # bridge couples is a run and a lone DOF): whichever batches more DOFs
        (_, size), parts = max(((_spoke_size(parts), parts) for parts in (runs, _pairs(runs))),
                               key=lambda option: option[0][0])
        spokes = [p for p in parts if p.size == size]
        hub = np.sort(np.concatenate([hub] + [p for p in parts if p.size != size])).astype(int)
        attached = [bool(np.any(pattern[np.ix_(p, hub)]) or np.any(pattern[np.ix_(hub, p)])) for p in spokes]
        spokes = [p for p, on in zip(spokes, attached) if not on] + [p for p, on in zip(spokes, attached) if on]
        order = np.concatenate(spokes + [hub]).astype(int)
        if self._plan is not None and np.array_equal(order, self._plan[0]):
            order = self._plan[0]  # the same array: a step sees at once that the order holds
        ka = int(sum(attached))
        mass_couples = bool(ka) and bool(np.any(M[np.ix_(np.concatenate(spokes[len(spokes) - ka:]), hub)]))
        self._plan = (order, dof_runs(order), len(spokes), size, ka, mass_couples)
        spoke_dofs = order[: len(spokes) * size].reshape(len(spokes), size)
        self._spoke_index = spoke_dofs[:, :, None] * self.n + spoke_dofs[:, None, :]  # flat, into an n × n matrix
        self._spoke_inputs = None

    def form(self, M, C, K, output_blocks, t: float) -> DecoupledBlocks:
        """The blocks of the hub, the spokes and the output rows at the matrices of time t (s)."""
        self._replan(M, C, K)
        order, runs, k, s, ka, mass_couples = self._plan
        spoke_dofs = order[: k * s].reshape(k, s)
        hub = order[k * s:]
        h = hub.size
        inverse, P, P_spokes = self._form_spokes(M, C, K, spoke_dofs, t) if k else (None, None, None)
        G, Q, q_first, coupling = self._hub_rows(M, C, K, spoke_dofs[k - ka:], hub, inverse, P, mass_couples, t)
        R, H_read, D_hub = output_rows(self, output_blocks, spoke_dofs, hub, P, coupling, ka)
        G_hub = with_checksum(acceleration_rows(G, self.dt), self.work)
        return DecoupledBlocks(order, runs, k, s, ka, h, G_hub, P_spokes, Q, q_first, R, H_read, D_hub)

    def _hub_rows(self, M, C, K, attached: np.ndarray, hub: np.ndarray, inverse, P, mass_couples: bool, t: float):
        """The hub's rows ``G_h`` with the ``attached`` spokes (ka, s) eliminated onto it, and
        their coupling ``Q`` on the held hub rows from ``q_first`` (module notes; Q None without
        attached spokes); also the coupling on the true [a_h; v_h; u_h] for the output rows."""
        dt, gamma, beta = self.dt, self.gamma, self.beta
        gd, bd = gamma * dt, beta * dt * dt
        ka, s = attached.shape
        h = hub.size
        inverse_a, P_a = (inverse[inverse.shape[0] - ka:], P[P.shape[0] - ka:]) if ka else (None, None)
        grid = np.ix_(hub, hub)
        C_hh, K_hh = C[grid], K[grid]
        A_hh = M[grid] + gd * C_hh + bd * K_hh
        Q, q_first, coupling = None, 1, None
        if ka:
            flat = attached.ravel()
            across, back = np.ix_(hub, flat), np.ix_(flat, hub)
            C_hs, K_hs = C[across], K[across]
            A_hs = M[across] + gd * C_hs + bd * K_hs
            C_sh, K_sh = C[back], K[back]
            M_sh = M[back] if mass_couples else None
            A_sh = gd * C_sh + bd * K_sh if M_sh is None else M_sh + gd * C_sh + bd * K_sh
            per_spoke = lambda block: block.reshape(h, ka, s).transpose(1, 0, 2)  # (ka, h, s)
            T = (per_spoke(A_hs) @ inverse_a).transpose(1, 0, 2).reshape(h, ka * s)
            schur = A_hh - T @ A_sh
            C_eff, K_eff = C_hh - T @ C_sh, K_hh - T @ K_sh
            spoke_columns = -(per_spoke(A_hs) @ P_a)  # (ka, h, 3s)
            spoke_columns[:, :, 1::3] -= per_spoke(C_hs)
            spoke_columns[:, :, 2::3] -= per_spoke(K_hs)
            schur_inverse = explicit_inverse(schur, t)
            G = np.concatenate([schur_inverse @ spoke_columns.transpose(1, 0, 2).reshape(h, 3 * ka * s),
                                interleaved_gain(schur_inverse, C_eff, K_eff)], axis=1)
            # Q on the true [a_h; v_h; u_h] (its first block zero unless the mass couples), then on the held rows
            q_first = 1 if mass_couples else 1 + h
            coupling = np.zeros((ka, s, 3 * h))
            read = coupling[:, :, q_first - 1:]
            np.matmul(inverse_a, -np.concatenate(([M_sh] if mass_couples else []) + [C_sh, K_sh], axis=1)
                      .reshape(ka, s, read.shape[2]), out=read)
            coupling = coupling.reshape(ka * s, 3 * h)
            Q = np.concatenate([coupling[:, :h], coupling[:, h:2 * h] * dt, coupling[:, 2 * h:] * (dt * dt)],
                               axis=1)[:, q_first - 1:].astype(self.work)
        else:
            G = interleaved_gain(explicit_inverse(A_hh, t), C_hh, K_hh) if h else np.zeros((0, 0))
        return G, Q, q_first, coupling

    def _form_spokes(self, M, C, K, spoke_dofs: np.ndarray, t: float):
        """The spokes' ``A_ss⁻¹`` and ``P = A_ss⁻¹[I, −C_ss, −K_ss]`` (unscaled, and on the held
        state with the checksum row), formed again only when their matrices changed."""
        inputs = [np.take(matrix, self._spoke_index) for matrix in (M, C, K)]  # (k, s, s) each
        if self._spoke_inputs is not None and all(np.array_equal(a, b) for a, b in zip(inputs, self._spoke_inputs)):
            return self._spokes
        self._spoke_inputs = inputs
        dt, gamma, beta = self.dt, self.gamma, self.beta
        A = inputs[0] + (gamma * dt) * inputs[1] + (beta * dt * dt) * inputs[2]
        inverse = spoke_inverses(A, t)
        P = interleaved_gain(inverse, inputs[1], inputs[2])
        self._spokes = (inverse, P, held_spoke_rows(P, dt, self.work))
        return self._spokes


def output_rows(former, output_blocks, spoke_dofs, hub, P, coupling, ka: int):
    """``R`` on the hub's held rows [a_h; Δt·v_h; u_h], the read spokes' ``H_read`` and the
    hub's load feed-through (module notes) of ``former`` (its ``n_out``, ``dt`` (s), ``gamma``,
    ``beta`` and ``work``); ``spoke_dofs`` (k, s) in the blocks' order, the last ``ka`` attached,
    ``P`` their unscaled ``A_ss⁻¹[I, −C_ss, −K_ss]`` and ``coupling`` their rows on the true
    [a_h; v_h; u_h]; (None, [], None) without outputs."""
    if not former.n_out:
        return None, [], None
    dt, gamma, beta = former.dt, former.gamma, former.beta
    Cu, Cv, Ca, D = output_blocks
    Ca_eff = Ca + (beta * dt * dt) * Cu + (gamma * dt) * Cv
    R = np.concatenate([Ca[:, hub], Cv[:, hub], Cu[:, hub]], axis=1)
    k, s = spoke_dofs.shape
    if ka:
        R += Ca_eff[:, spoke_dofs[k - ka:].ravel()] @ coupling
    h = hub.size
    R[:, :h] *= 1.0 / (dt * dt)
    R[:, h:2 * h] *= 1.0 / dt
    column_read = np.any(Cu != 0.0, axis=0) | np.any(Cv != 0.0, axis=0) | np.any(Ca != 0.0, axis=0) \
        | np.any(D != 0.0, axis=0)
    H_read = []  # (spoke, its output rows) of the spokes the outputs read
    for c in np.flatnonzero(column_read[spoke_dofs].any(axis=1)) if k else ():
        H = _output_block(output_blocks, spoke_dofs[c], P[c], dt, gamma, beta)
        H_read.append((int(c), on_held_state(H, dt).astype(former.work)))
    D_hub = D[:, hub].astype(former.work) if np.any(D[:, hub]) else None
    return R.astype(former.work), H_read, D_hub


class DecoupledStep:
    """The state and the per-step product of :func:`~tbsym.solve.engine.engine.newmark` over the
    spokes and the hub of its matrices (module notes), on the blocks of a :class:`BlockFormer`.

    ``X0`` the stacked predictor block of the dense engine, rows [loads (n); ṽ (n); ũ (n)], real
    columns in the work precision; ``n_out`` output rows; ``dt`` (s) the step; ``gamma``, ``beta``
    the Newmark parameters.
    """

    def __init__(self, X0: np.ndarray, n: int, n_out: int, dt: float, gamma: float, beta: float):
        self.n, self.n_out = n, n_out
        self.ncr = X0.shape[1]
        self.work = X0.dtype
        self.dt = dt
        self.gamma, self.beta = self.work.type(gamma), self.work.type(beta)
        self.order = np.arange(n)
        self.X = np.ascontiguousarray(X0.reshape(3, n, self.ncr).transpose(1, 0, 2))
        self.X[:, 1] *= dt  # held as Δt·ṽ (module notes)
        self.blocks = None
        self.y = np.empty((n_out, self.ncr), dtype=self.work)
        self._y_part = np.empty_like(self.y)

    def use(self, blocks: DecoupledBlocks) -> None:
        """Multiply with ``blocks`` from this step on, moving the state to their DOF order."""
        previous = self.blocks
        if blocks.order is not self.order and not np.array_equal(blocks.order, self.order):
            old_position = np.empty(self.n, dtype=int)
            old_position[self.order] = np.arange(self.n)
            self.X = self.X[old_position[blocks.order]]
        self.order = blocks.order
        if previous is None or previous.shape != blocks.shape or previous.through_rows != blocks.through_rows:
            k, s, ka, h = blocks.shape
            self.W = np.zeros((3 * h + 1, self.ncr), dtype=self.work)  # [checksum; a_h; Δt·v_h; u_h]
            self.Z_spokes = np.empty((k, s + 1, self.ncr), dtype=self.work)
            self.coupled = np.empty((ka * s, self.ncr), dtype=self.work)
            self.reach = np.empty((ka, blocks.through_rows, self.ncr), dtype=self.work)  # Y·X of the attached
            self._w_part = np.empty((h + 1, self.ncr), dtype=self.work)
        self.blocks = blocks

    # -- the step ---------------------------------------------------------------------------
    def set_loads(self, coefficients: np.ndarray) -> None:
        """The load rows (n, ncr) of the step, in the original DOF order."""
        for first, source, length in self.blocks.runs:  # slices: no gathered temporary
            self.X[first:first + length, 0, :] = coefficients[source:source + length]

    def product(self) -> None:
        b, X, W = self.blocks, self.X, self.W
        k, s, ka, h = b.shape
        if h:
            if b.through is None:
                np.matmul(b.G_hub, X[(k - ka) * s:].reshape(-1, self.ncr), out=W[:h + 1])
            else:  # the attached spokes reach the hub through r rows each
                Y, G_through = b.through
                np.matmul(Y, X[(k - ka) * s:k * s].reshape(ka, 3 * s, self.ncr), out=self.reach)
                np.matmul(b.G_hub, X[k * s:].reshape(-1, self.ncr), out=W[:h + 1])
                np.matmul(G_through, self.reach.reshape(-1, self.ncr), out=self._w_part)
                np.add(W[:h + 1], self._w_part, out=W[:h + 1])
            if ka or self.n_out:
                hub = X[k * s:]
                corrected = W[h + 1:2 * h + 1]
                np.multiply(W[1:h + 1], self.gamma, out=corrected)
                np.add(corrected, hub[:, 1], out=corrected)
                corrected = W[2 * h + 1:]
                np.multiply(W[1:h + 1], self.beta, out=corrected)
                np.add(corrected, hub[:, 2], out=corrected)
        if k:
            spokes = X[: k * s].reshape(k, 3 * s, self.ncr)
            np.matmul(b.P_spokes, spokes, out=self.Z_spokes)
            if ka:
                np.matmul(b.Q, W[b.q_first:], out=self.coupled)
                accelerations = self.Z_spokes[k - ka:, :s]
                np.add(accelerations, self.coupled.reshape(ka, s, self.ncr), out=accelerations)
        if self.n_out:
            y = self.y
            if h:
                np.matmul(b.R, W[1:], out=y)
            else:
                y.fill(0.0)
            for c, H in b.H_read:
                np.matmul(H, spokes[c], out=self._y_part)
                np.add(y, self._y_part, out=y)
            if b.D_hub is not None:
                np.matmul(b.D_hub, X[k * s:, 0], out=self._y_part)
                np.add(y, self._y_part, out=y)

    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.W[0])) and np.all(np.isfinite(self.Z_spokes[:, -1])))

    @property
    def outputs(self) -> np.ndarray:
        return self.y

    def advance(self, extra_u: float) -> None:
        """ũ, ṽ of the next step from this step's accelerations (``extra_u`` = (γ − ½)Δt², the
        coefficient of a in ũ): the hub, then every spoke in one pass."""
        k, s, _, h = self.blocks.shape
        held_extra = extra_u / (self.dt * self.dt)  # the coefficient of the product's Δt²·a
        if h:
            hub = self.X[k * s:]
            advance_held_predictors(self.W[1:h + 1], hub[:, 1], hub[:, 2], held_extra)
        if k:
            spokes = self.X[: k * s].reshape(k, s, 3, self.ncr)
            advance_held_predictors(self.Z_spokes[:, :s], spokes[:, :, 1], spokes[:, :, 2], held_extra)

    # -- the state in the original DOF order ----------------------------------------------
    def _original(self, permuted: np.ndarray) -> np.ndarray:
        out = np.empty_like(permuted)
        out[self.order] = permuted
        return out

    def acceleration(self) -> np.ndarray:
        """(n, ncr) this step's accelerations in the original DOF order."""
        k, s, _, h = self.blocks.shape
        permuted = np.concatenate([self.Z_spokes[:, :s].reshape(k * s, self.ncr), self.W[1:h + 1]])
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
