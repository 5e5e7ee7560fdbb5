"""numba kernels of the fast engine: one uplink slot, one training episode, the oracle's scoring.

Each kernel reproduces the arithmetic of :func:`gcqap_mission.model.radio.evaluate_slots` and of
``train_reference`` operation for operation, so that both engines agree bit for bit:

- the large-scale gain ``10^(-L/10)`` and the open-loop transmit power in watts are precomputed per
  (waypoint, user) with the same numpy expressions the reference evaluates per slot (element-wise
  functions give the same value wherever they are evaluated), so the kernels only multiply,
  compare and add;
- the interference sum of ``interference="full"`` is numpy's pairwise summation
  (:func:`pairwise_sum`, the algorithm of numpy's ``add.reduce`` over a contiguous axis: 8
  accumulators per block of at most 128, halving above), over the same masked row;
- the per-block sums of ``interference="rb"`` are sequential in user order, which is what
  ``np.einsum("bnk,bkr->bnr")`` does when a cell has at least 2 blocks; with a single block (R = 1)
  numpy's einsum switches to a CPU-dependent SIMD reduction, which the kernel does not mimic (the
  last bit of an interference sum may then differ; see docs/PERFORMANCE.md);
- the TD update and the epsilon-greedy choice are the reference's scalar expressions (numba does not
  contract ``a * b + c`` into an FMA without fastmath, which stays off).

The kernels take the scenario's per-(waypoint, user) tables and radio scalars as one bundle,
``tables``: a :class:`~gcqap_mission.learning.fast.SlotTables` (a NamedTuple, which numba passes as
one typed argument and whose fields it reads by name), built once per plan by
:meth:`SlotTables.build <gcqap_mission.learning.fast.SlotTables.build>`. The expected-reward
learner's placement store and common draws are a second bundle, ``store``
(:class:`~gcqap_mission.learning.expected.PlacementStore`).

Every kernel is compiled with ``cache=True``: the first process compiles (a few seconds) and writes
the machine code next to this module; later processes load it. The long-running kernels (an
episode, the oracle's scoring, the evaluation) release the GIL (``nogil=True``), so that other
Python threads of the same process keep running while a plan computes (a caller's own threads, a
sweep worker's watch thread). The REST service does not rely on it: it computes each plan in a
worker process of its own (:mod:`api.services.plan_process`), so its event loop never waits on a kernel.
Each kernel touches only its own arrays and the plan's private generators.
"""

from __future__ import annotations

import numpy as np
from numba import int64, njit, uint64

_PW_BLOCK = 128  # numpy's PW_BLOCKSIZE
# serving_interference sums over each user's block-mates from this fleet size on (coordinated
# blocks): 100 users on 100 blocks, 3.5 against 3.9 us a draw at 12 UAVs, 3.0 against 3.4 at 8,
# even at 6, 0.1-0.3 us dearer at 3-4 (the per-block sums vectorise)
_BLOCK_MATES_MIN_UAVS = 7


@njit(cache=True, error_model="numpy")
def _pairwise_block(a, lo, n):
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    # Unsigned indices into the block's view: numba then drops the negative-index wraparound
    # test on every load, and the 8 accumulators (numpy's) become one vector (2x faster).
    b = a[lo : lo + n]
    r0 = b[0]
    r1 = b[1]
    r2 = b[2]
    r3 = b[3]
    r4 = b[4]
    r5 = b[5]
    r6 = b[6]
    r7 = b[7]
    stop = uint64(n - n % 8)
    i = uint64(8)
    while i < stop:
        r0 += b[i]
        r1 += b[i + uint64(1)]
        r2 += b[i + uint64(2)]
        r3 += b[i + uint64(3)]
        r4 += b[i + uint64(4)]
        r5 += b[i + uint64(5)]
        r6 += b[i + uint64(6)]
        r7 += b[i + uint64(7)]
        i += uint64(8)
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < uint64(n):
        res += b[i]
        i += uint64(1)
    return res


@njit(cache=True, error_model="numpy")
def pairwise_sum(a, lo, n):
    """numpy's pairwise sum of ``a[lo:lo+n]`` (bit-identical to ``a[lo:lo+n].sum()``).

    numpy recurses: ``n <= 128`` is a block, else ``sum(first n2) + sum(rest)`` with ``n2 = n // 2``
    rounded down to a multiple of 8. The same tree is walked here with explicit stacks (numba's
    on-disk cache cannot hold a self-recursive function).
    """
    if n <= _PW_BLOCK:
        return _pairwise_block(a, lo, n)
    t_lo = np.empty(128, dtype=np.int64)
    t_n = np.empty(128, dtype=np.int64)
    t_phase = np.empty(128, dtype=np.int64)
    vals = np.empty(128)
    nt = 0
    nv = 0
    t_lo[0] = lo
    t_n[0] = n
    t_phase[0] = 0
    nt = 1
    while nt > 0:
        nt -= 1
        c_lo = t_lo[nt]
        c_n = t_n[nt]
        if t_phase[nt] == 1:  # both halves done: combine left + right
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
        elif c_n <= _PW_BLOCK:
            vals[nv] = _pairwise_block(a, c_lo, c_n)
            nv += 1
        else:
            n2 = c_n // 2
            n2 -= n2 % 8
            t_lo[nt] = c_lo
            t_n[nt] = c_n
            t_phase[nt] = 1
            t_lo[nt + 1] = c_lo + n2
            t_n[nt + 1] = c_n - n2
            t_phase[nt + 1] = 0
            t_lo[nt + 2] = c_lo
            t_n[nt + 2] = n2
            t_phase[nt + 2] = 0
            nt += 3
    return vals[0]


@njit(cache=True, error_model="numpy")
def stable_argsort(keys, order, tmp):
    """Indices that sort ``keys`` ascending, ties by index (like ``kind="stable"``), into ``order``.

    A bottom-up merge sort in plain loops (numba's generic ``argsort`` compiles slowly).
    """
    n = keys.shape[0]
    for i in range(n):
        order[i] = i
    width = 1
    src = order
    dst = tmp
    in_tmp = False
    while width < n:
        lo = 0
        while lo < n:
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i = lo
            j = mid
            o = lo
            while i < mid and j < hi:
                if keys[src[j]] < keys[src[i]]:
                    dst[o] = src[j]
                    j += 1
                else:
                    dst[o] = src[i]
                    i += 1
                o += 1
            while i < mid:
                dst[o] = src[i]
                i += 1
                o += 1
            while j < hi:
                dst[o] = src[j]
                j += 1
                o += 1
            lo += 2 * width
        src, dst = dst, src
        in_tmp = not in_tmp
        width *= 2
    if in_tmp:
        for i in range(n):
            order[i] = src[i]


@njit(cache=True, error_model="numpy")
def fading_rows_into(tup, m, rows):
    """``fading_rows`` of :mod:`gcqap_mission.learning.evaluate` into ``rows`` (N,): a UAV's fading
    row is its waypoint's, a UAV on a waypoint an earlier one holds takes the lowest unused row."""
    n = tup.shape[0]
    spare = 0
    for i in range(n):
        w = tup[i]
        dup = False
        for j in range(i):
            if tup[j] == w:
                dup = True
                break
        if not dup:
            rows[i] = w
            continue
        while True:  # the lowest row no UAV of the tuple holds and no duplicate took yet
            used = False
            for j in range(n):
                if tup[j] == spare:
                    used = True
                    break
            if not used:
                break
            spare += 1
        rows[i] = spare
        spare += 1


@njit(cache=True, error_model="numpy")
def assign_blocks(
    order,  # (K,) int64 users in ascending key, ties by index
    keys_row,  # (K,) the users' keys ("random" only)
    serving,  # (K,) int64
    tables,  # SlotTables: is_priority, blocks, assign (0 lowest, 1 random, 2 coordinated; + 4)
    counts,  # (N, 4) int64 scratch
    occupied,  # (N, R) int64 scratch ("random" only)
    block,  # (K,) int64 out
):
    """``_rb_blocks`` of :mod:`gcqap_mission.model.radio` for one slot (docs/MODEL.md (M21)).

    The cell's users are visited in key order (priority users in a first pass under priority
    first), which is the reference's ``lexsort`` rank order inside every cell.
    """
    is_pr = tables.is_priority
    blocks = tables.blocks
    assign = tables.assign
    n_uav = counts.shape[0]
    k_users = order.shape[0]
    mode = assign % 4
    pfirst = assign >= 4
    for n in range(n_uav):
        counts[n, 0] = 0  # rank of the cell's next user
        counts[n, 1] = 0  # the cell's first position in the band ("coordinated")
    if mode == 2:
        for n in range(n_uav):
            counts[n, 2] = 0
        for k in range(k_users):
            counts[serving[k], 2] += 1
        acc = 0
        for n in range(n_uav):
            counts[n, 1] = acc
            acc += counts[n, 2]
    if mode == 1:
        for n in range(n_uav):
            for r in range(blocks):
                occupied[n, r] = 0
    for p in range(2 if pfirst else 1):
        for j in range(k_users):
            k = order[j]
            if pfirst and is_pr[k] != (p == 0):
                continue
            s = serving[k]
            rank = counts[s, 0]
            if mode == 0:
                block[k] = rank % blocks
            elif mode == 2:
                block[k] = (counts[s, 1] + rank) % blocks
            else:
                level = rank // blocks
                b = min(int(keys_row[k] * blocks), blocks - 1)
                while occupied[s, b] > level:
                    b += 1
                    if b == blocks:
                        b = 0
                occupied[s, b] += 1
                block[k] = b
            counts[s, 0] = rank + 1


@njit(cache=True, error_model="numpy", inline="always")
def _serving(pos, fad, fad_rows, tables, work, other):
    """Into ``work`` each user's gain at every UAV (``gain``), its serving UAV (``serving``: the
    strongest, ties to the lowest index) and its transmit power [W] (``row``); where ``other`` is
    (K,) rather than empty, in the same pass the strongest gain among the other UAVs (the second
    largest counting ties, the serving UAV holding the largest; 0 with one UAV)."""
    gain = work.gain  # (N, K)
    serving = work.serving  # (K,) int64
    row = work.row  # (K,)
    gain_tab = tables.gain_lin  # (M, K) 10^(-L/10)
    txw_tab = tables.tx_w  # (M, K) open-loop tx power [W] if served from the waypoint
    n_uav = pos.shape[0]
    k_users = gain_tab.shape[1]
    # Loops run over users innermost (contiguous rows) so that LLVM vectorises them; the argmax
    # over UAVs takes ties to the lowest index (strict >), with selects, not branches.
    g_row = gain_tab[pos[0]]
    f_row = fad[fad_rows[0]]
    for k in range(k_users):
        g = g_row[k] * f_row[k]
        gain[0, k] = g
        row[k] = g
        serving[k] = 0
    if other.shape[0] == 0:  # two loops, not one with a test inside: slot()'s stays lean
        for n in range(1, n_uav):
            g_row = gain_tab[pos[n]]
            f_row = fad[fad_rows[n]]
            for k in range(k_users):
                g = g_row[k] * f_row[k]
                gain[n, k] = g
                better = g > row[k]
                serving[k] = n if better else serving[k]
                row[k] = g if better else row[k]
    else:
        for k in range(k_users):
            other[k] = 0.0
        for n in range(1, n_uav):
            g_row = gain_tab[pos[n]]
            f_row = fad[fad_rows[n]]
            for k in range(k_users):  # the second largest is max(2nd, min(1st, g))
                g = g_row[k] * f_row[k]
                gain[n, k] = g
                t = row[k]
                better = g > t
                serving[k] = n if better else serving[k]
                other[k] = max(other[k], min(t, g))
                row[k] = max(t, g)
    for k in range(k_users):
        row[k] = txw_tab[pos[serving[k]], k]  # tx power [W] of user k (from its serving UAV)


@njit(cache=True, error_model="numpy", inline="always")
def _block_sums(order, keys_row, tables, work):
    """Under "rb", after :func:`_serving`: every user's received power at every UAV (``rx``), its
    block (``block``) and the sum per UAV and block of the received powers of the block's users,
    in user order (``per_block``)."""
    gain = work.gain
    rx = work.rx
    row = work.row
    per_block = work.per_block
    block = work.block
    n_uav, k_users = gain.shape
    for n in range(n_uav):
        for k in range(k_users):
            rx[n, k] = row[k] * gain[n, k]
    assign_blocks(order, keys_row, work.serving, tables, work.counts, work.occupied, block)
    for n in range(n_uav):
        for r in range(tables.blocks):
            per_block[n, r] = 0.0
    for k in range(k_users):
        b = block[k]
        for n in range(n_uav):
            per_block[n, b] += rx[n, k]


@njit(cache=True, error_model="numpy", inline="always")
def _full_sums(tables, work):
    """Under "full", after :func:`_serving`: into ``per_block[n, 0]`` the interference sum at
    every UAV n, numpy's pairwise sum over the users of rx = tx * gain, zero where n serves the
    user (``sinr`` is the scratch row; rx is formed on the fly, the same product)."""
    sinr = work.sinr
    gain = work.gain  # (N, K)
    serving = work.serving  # (K,) int64
    row = work.row  # (K,)
    per_block = work.per_block  # (N, 1)
    n_uav, k_users = gain.shape
    for n in range(n_uav):
        for k in range(k_users):
            sinr[k] = 0.0 if serving[k] == n else row[k] * gain[n, k]
        per_block[n, 0] = pairwise_sum(sinr, 0, k_users)


@njit(cache=True, error_model="numpy", inline="always")
def slot_interference(pos, fad, fad_rows, tables, order, keys_row, work):
    """The first part of :func:`slot` (same arguments): into ``work`` each user's gain at every
    UAV (``gain``), serving UAV (``serving``), transmit power (``row``), under "rb" received power
    (``rx``) and block (``block``), and the interference sum per UAV and block (``per_block``,
    under "full" one column: every user but the UAV's own)."""
    _serving(pos, fad, fad_rows, tables, work, work.row[:0])
    if tables.rb:
        _block_sums(order, keys_row, tables, work)
    else:
        _full_sums(tables, work)


@njit(cache=True, error_model="numpy", inline="always")
def serving_interference(pos, fad, fad_rows, tables, order, keys_row, work, other):
    """Under "rb", the part of :func:`slot_interference` the conditional outage reads (same
    arguments): ``gain``, ``serving``, ``row`` and ``block`` as there, into ``work.sinr`` each
    user's interference at its serving UAV, ``max(per_block[serving, block] - rx[serving, k],
    0)``, and into ``other`` (K,) each user's strongest gain among the other UAVs
    (:func:`_serving`).

    Under coordinated blocks (at most ceil(K / R) users on a block) and from
    ``_BLOCK_MATES_MIN_UAVS`` UAVs on it sums, per user, the received powers at its serving UAV of
    the users on its block, in user order, which are the same floats as the per-block sums: about
    K + K^2 / R products instead of the N K of forming every UAV's every block, what a large
    fleet's step costs. Elsewhere (small fleets, blocks drawn at random: sums of varying length)
    the per-block sums are faster.
    """
    _serving(pos, fad, fad_rows, tables, work, other)
    gain = work.gain
    serving = work.serving
    row = work.row
    block = work.block
    interf = work.sinr  # (K,) out
    k_users = tables.gain_lin.shape[1]
    if tables.assign % 4 != 2 or pos.shape[0] < _BLOCK_MATES_MIN_UAVS:
        _block_sums(order, keys_row, tables, work)
        per_block = work.per_block
        rx = work.rx
        for k in range(k_users):
            sv = serving[k]
            interf[k] = max(per_block[sv, block[k]] - rx[sv, k], 0.0)
        return
    members = work.members  # (K,) users by block, ascending within a block
    first = work.first  # (R + 1,): block b's users are members[first[b]:first[b + 1]]
    blocks = tables.blocks
    assign_blocks(order, keys_row, serving, tables, work.counts, work.occupied, block)
    for r in range(blocks + 1):
        first[r] = 0
    for k in range(k_users):
        first[block[k] + 1] += 1
    acc = 0
    for r in range(blocks):  # first[r + 1]: where block r begins, then its fill cursor
        size = first[r + 1]
        first[r + 1] = acc
        acc += size
    for k in range(k_users):
        b = block[k]
        members[first[b + 1]] = k
        first[b + 1] += 1  # ends as where block b ends, which is where block b + 1 begins
    for k in range(k_users):
        sv = serving[k]
        b = block[k]
        total = 0.0
        for j in range(first[b], first[b + 1]):
            u = members[j]
            total += row[u] * gain[sv, u]
        interf[k] = max(total - row[k] * gain[sv, k], 0.0)


@njit(cache=True, error_model="numpy")
def slot(
    pos,  # (N,) int64 waypoint of each UAV
    fad,  # (X, K) fading rows
    fad_rows,  # (N,) int64: UAV n's fading is fad[fad_rows[n]]
    tables,  # SlotTables: gain_lin (M, K), tx_w (M, K), is_priority (K,), the radio scalars
    order,  # (K,) int64 users in ascending block-order key, ties by index (rb only)
    keys_row,  # (K,) the block-order keys ("random" assignment only)
    work,  # SlotScratch: the slot's working arrays and outputs (sinr, outage, reward)
):
    """One slot of ``evaluate_slots`` (B = 1) into ``work``; returns its outage counts.

    Fills ``work.sinr`` (K,), ``work.outage`` (K,) and ``work.reward`` (N,); ``gain``, ``rx``,
    ``serving``, ``per_block`` and ``block`` hold the slot's values afterwards.

    Returns ``(priority users in outage, non-priority users in outage)``.
    """
    slot_interference(pos, fad, fad_rows, tables, order, keys_row, work)
    sinr = work.sinr
    reward = work.reward
    gain = work.gain
    rx = work.rx
    serving = work.serving
    outage = work.outage
    row = work.row
    per_block = work.per_block
    block = work.block
    counts = work.counts
    is_pr = tables.is_priority
    noise_w = tables.noise_w
    thr_lin = tables.threshold_lin
    mu_pr = tables.mu_pr
    mu_nr = tables.mu_nr
    n_uav = pos.shape[0]
    k_users = tables.gain_lin.shape[1]
    if not tables.rb:
        for k in range(k_users):
            s = serving[k]
            sinr[k] = (row[k] * gain[s, k]) / (noise_w + per_block[s, 0])
    else:
        for k in range(k_users):
            s = serving[k]
            signal = rx[s, k]
            interf = max(per_block[s, block[k]] - signal, 0.0)
            sinr[k] = signal / (noise_w + interf)
    for n in range(n_uav):
        for c in range(4):
            counts[n, c] = 0
    out_pr = 0
    out_nr = 0
    for k in range(k_users):  # branch-free: outage is a coin flip the predictor cannot learn
        s = serving[k]
        o = sinr[k] < thr_lin
        outage[k] = o
        p = np.int64(is_pr[k])
        oi = np.int64(o)
        counts[s, 0] += p
        counts[s, 1] += 1 - p
        counts[s, 2] += oi * p
        counts[s, 3] += oi * (1 - p)
        out_pr += oi * p
        out_nr += oi * (1 - p)
    for n in range(n_uav):
        n_pr = float(counts[n, 0])
        n_nr = float(counts[n, 1])
        o_pr = float(counts[n, 2])
        o_nr = float(counts[n, 3])
        phi_pr = o_pr / n_pr if n_pr > 0 else 0.0
        phi_nr = o_nr / n_nr if n_nr > 0 else 0.0
        reward[n] = -mu_pr * o_pr - mu_nr * o_nr - mu_pr * phi_pr - mu_nr * phi_nr
    return out_pr, out_nr


@njit(cache=True, error_model="numpy", inline="always")
def _greedy(q, i, s, feas_idx, lo, hi):
    """UAV ``i``'s greedy move from ``s``: the feasible ``feas_idx[lo:hi]`` of the largest
    ``q[i, s]``, ties to the first (Q rows are read in place: a row view costs more than the
    search)."""
    best = lo
    bv = q[i, s, feas_idx[lo]]
    for j in range(lo + 1, hi):
        v = q[i, s, feas_idx[j]]
        if v > bv:
            bv = v
            best = j
    return feas_idx[best]


@njit(cache=True, error_model="numpy", inline="always")
def _max_feasible(q, i, s, feas_idx, lo, hi):
    """The largest ``q[i, s, w]`` over the feasible ``w`` in ``feas_idx[lo:hi]``."""
    bv = q[i, s, feas_idx[lo]]
    for j in range(lo + 1, hi):
        v = q[i, s, feas_idx[j]]
        if v > bv:
            bv = v
    return bv


@njit(cache=True, error_model="numpy", inline="always")
def _choose(q, pos, explore, action, t, eps, feas_ptr, feas_idx, act):
    """Each UAV's epsilon-greedy move from ``pos`` into ``act`` at step ``t``: a uniform feasible
    move where ``explore[i, t] < eps`` (picked by ``action[i, t]``), else the greedy one (ties
    to the first)."""
    for i in range(pos.shape[0]):
        s = pos[i]
        lo = feas_ptr[s]
        hi = feas_ptr[s + 1]
        if explore[i, t] < eps:
            act[i] = feas_idx[lo + int(action[i, t] * (hi - lo))]
        else:
            act[i] = _greedy(q, i, s, feas_idx, lo, hi)


@njit(cache=True, error_model="numpy", inline="always")
def _learn(q, pos, act, reward, system, team, alpha, gamma, feas_ptr, feas_idx):
    """Every UAV's TD update (eq. (M15)) of the move ``pos -> act`` with reward ``system`` (team)
    or its own ``reward[i]``, then the move: ``pos`` becomes ``act``."""
    one_minus_alpha = 1.0 - alpha
    for i in range(pos.shape[0]):
        r = system if team else reward[i]
        s = pos[i]
        a = act[i]
        target = r + gamma * _max_feasible(q, i, a, feas_idx, feas_ptr[a], feas_ptr[a + 1])
        q[i, s, a] = one_minus_alpha * q[i, s, a] + alpha * target
    for i in range(pos.shape[0]):
        pos[i] = act[i]


@njit(cache=True, error_model="numpy", nogil=True)
def train_episode(
    q,  # (N, M, M) updated in place
    start,  # (N,) int64
    rng,  # the env's np.random.Generator: draws the episode's fading (and "rb" keys)
    fading,  # (T, N, K) under "rb", else (1, N, K): filled here
    rb_keys,  # (T, K) under "rb", else (0, K): filled here
    u_explore,  # (N, T)
    u_action,  # (N, T)
    eps,
    alpha,
    gamma,
    team,
    feas_ptr,  # (M + 1,) CSR of the feasible moves
    feas_idx,
    tables,  # SlotTables
    work,  # SlotScratch of slot()
):
    """One episode of ``train_reference``; returns the episode's summed system reward.

    The env's reset draws, after the starts, ``standard_exponential((T, N, K))`` and under "rb"
    ``random((T, K))``. numba's ``Generator.standard_exponential`` / ``random`` are numpy's
    algorithms on the same bit generator (same numbers, same state afterwards), so drawing here in
    C order reproduces them. Under "full" nothing else is drawn from ``rng`` in the episode, so
    slot t's ``(N, K)`` rows are drawn just before slot t into one buffer that stays in cache
    (the numbers are the same, only when they are drawn differs); under "rb" the keys come after
    the whole fading block, so the block is drawn first.
    """
    rb = tables.rb
    n_uav = start.shape[0]
    t_max = u_explore.shape[1]
    k_users = tables.gain_lin.shape[1]
    pos = start.copy()
    act = np.empty(n_uav, dtype=np.int64)
    rows = np.arange(n_uav)
    reward = work.reward
    no_keys = np.empty(0)
    no_order = np.empty(0, dtype=np.int64)
    order = np.empty(k_users, dtype=np.int64)
    order_tmp = np.empty(k_users, dtype=np.int64)
    total = 0.0
    if rb:
        for t in range(t_max):
            for i in range(n_uav):
                for k in range(k_users):
                    fading[t, i, k] = rng.standard_exponential()
        for t in range(t_max):
            for k in range(k_users):
                rb_keys[t, k] = rng.random()
    for t in range(t_max):
        if not rb:
            for i in range(n_uav):
                for k in range(k_users):
                    fading[0, i, k] = rng.standard_exponential()
        _choose(q, pos, u_explore, u_action, t, eps, feas_ptr, feas_idx, act)
        keys_t = rb_keys[t] if rb else no_keys
        if rb:
            stable_argsort(keys_t, order, order_tmp)
        slot(act, fading[t if rb else 0], rows, tables, order if rb else no_order, keys_t, work)
        system = pairwise_sum(reward, 0, n_uav)
        _learn(q, pos, act, reward, system, team, alpha, gamma, feas_ptr, feas_idx)
        total += system
    return total


@njit(cache=True, error_model="numpy", nogil=True)
def oracle_scores(
    tuples,  # (C, N) int64
    fading,  # (S, M, K) common fading
    keys,  # (S, K) common block-order keys under "rb", else (0, K)
    tables,  # SlotTables
    work,  # SlotScratch of slot()
):
    """The static oracle's letter objective of each tuple, (C,).

    Per tuple: per-slot outage fractions ``count / n_class`` (nan -> 0 when the class is empty),
    their numpy mean over the S samples (pairwise sum / S), ``mu_pr * P_pr + mu_nr * P_nr``.
    """
    is_pr = tables.is_priority
    mu_pr = tables.mu_pr
    mu_nr = tables.mu_nr
    rb = tables.rb
    c_tuples, n_uav = tuples.shape
    s_samples = fading.shape[0]
    k_users = tables.gain_lin.shape[1]
    n_prio = 0
    for k in range(k_users):
        if is_pr[k]:
            n_prio += 1
    n_non = k_users - n_prio
    no_keys = np.empty(0)
    orders = np.empty((s_samples if rb else 0, k_users), dtype=np.int64)
    order_tmp = np.empty(k_users, dtype=np.int64)
    for s in range(orders.shape[0]):  # each draw's block order, once for every tuple
        stable_argsort(keys[s], orders[s], order_tmp)
    no_order = np.empty(0, dtype=np.int64)
    frac_pr = np.empty(s_samples)
    frac_nr = np.empty(s_samples)
    scores = np.empty(c_tuples)
    rows = np.empty(n_uav, dtype=np.int64)
    for c in range(c_tuples):
        tup = tuples[c]
        fading_rows_into(tup, fading.shape[1], rows)
        for s in range(s_samples):
            order_s = orders[s] if rb else no_order
            keys_s = keys[s] if rb else no_keys
            o_pr, o_nr = slot(tup, fading[s], rows, tables, order_s, keys_s, work)
            frac_pr[s] = o_pr / n_prio if n_prio > 0 else 0.0
            frac_nr[s] = o_nr / n_non if n_non > 0 else 0.0
        pr = pairwise_sum(frac_pr, 0, s_samples) / s_samples
        nr = pairwise_sum(frac_nr, 0, s_samples) / s_samples
        scores[c] = mu_pr * pr + mu_nr * nr
    return scores


@njit(cache=True, error_model="numpy", nogil=True)
def eval_slots(
    paths,  # (N, T + 1) int64
    fading,  # (R * T, N, K)
    orders,  # (R * T, K) int64 under "rb": each slot's users in ascending key; else (0, K)
    keys,  # (R * T, K) the slots' block-order keys under "rb", else (0, K)
    tables,  # SlotTables
    work,  # SlotScratch of slot()
    sinr_out,  # (R * T, K) out
    reward_out,  # (R * T, N) out
    out_counts,  # (R * T, 3) int64 out: priority, non-priority, all users in outage
):
    """Slots 1..T of ``paths`` repeated over the rollouts."""
    n_uav = paths.shape[0]
    slots = paths.shape[1] - 1
    b_slots = fading.shape[0]
    pos = np.empty(n_uav, dtype=np.int64)
    rows = np.arange(n_uav)
    rb = tables.rb
    no_keys = np.empty(0)
    no_order = np.empty(0, dtype=np.int64)
    for b in range(b_slots):
        t = b % slots
        for n in range(n_uav):
            pos[n] = paths[n, t + 1]
        order_b = orders[b] if rb else no_order
        keys_b = keys[b] if rb else no_keys
        o_pr, o_nr = slot(pos, fading[b], rows, tables, order_b, keys_b, work)
        # element by element: a row assigned whole compiles numba's shape-mismatch message
        # (its string formatting), seconds of an empty cache's first plan
        for k in range(sinr_out.shape[1]):
            sinr_out[b, k] = work.sinr[k]
        for n in range(n_uav):
            reward_out[b, n] = work.reward[n]
        out_counts[b, 0] = o_pr
        out_counts[b, 1] = o_nr
        out_counts[b, 2] = o_pr + o_nr


@njit(cache=True, error_model="numpy")
def objective_samples(
    tup,  # (N,) int64 waypoints (a UAV's fading row is its waypoint's, fading_rows_into)
    fading,  # (S, M, K)
    orders,  # (S, K) int64 under "rb": each draw's users in ascending block-order key; else (0, K)
    keys,  # (S, K) the draws' block-order keys under "rb", else (0, K)
    tables,  # SlotTables; cond_a (M, K) gamma_th / (p_tx gbar), cond_b (M, K) 1 / gbar
    work,  # SlotScratch of slot()
    out,  # (S,) out: the letter's objective of each draw, on conditional outage probabilities
):
    """``mu_pr P_pr + mu_nr P_nr`` of a static placement per draw, with each user's outage
    probability given the draw but its own signal fading (docs/MODEL.md eq. (M12);
    :func:`gcqap_mission.model.radio.conditional_outage_probability` is the numpy reference):
    ``1 - exp(-max(0, (sigma^2 + I) gamma_th / (p gbar) - max_{n != s} g_n / gbar))``."""
    cond_a = tables.cond_a
    cond_b = tables.cond_b
    noise_w = tables.noise_w
    w_pr = tables.class_weight  # mu_pr / K_pr or mu_nr / K_nr per user
    rb = tables.rb
    n_uav = tup.shape[0]
    k_users = tables.gain_lin.shape[1]
    serving = work.serving
    per_block = work.per_block  # "full": the interference sum at each UAV
    interf_rb = work.sinr  # "rb": each user's interference at its serving UAV
    other = work.other  # the strongest instantaneous gain among the other UAVs
    rows = work.fad_rows[:n_uav]
    fading_rows_into(tup, fading.shape[1], rows)
    for s in range(fading.shape[0]):
        # other: max over n != serving of gain[n, k], the same float as that maximum: the second
        # largest gain counting ties (the serving UAV holds the largest), 0 with one UAV
        if rb:
            serving_interference(tup, fading[s], rows, tables, orders[s], keys[s], work, other)
        else:
            _serving(tup, fading[s], rows, tables, work, other)
            _full_sums(tables, work)
        total = 0.0
        for k in range(k_users):
            sv = serving[k]
            w = tup[sv]
            # the interference at the serving UAV, as slot() formed it
            interf = interf_rb[k] if rb else per_block[sv, 0]
            xk = (noise_w + interf) * cond_a[w, k] - other[k] * cond_b[w, k]
            if xk > 0.0:  # a user clear of outage adds w (1 - exp(0)) = 0 exactly: skipped
                total += w_pr[k] * (1.0 - np.exp(-xk))
        out[s] = total


@njit(cache=True, error_model="numpy", nogil=True)
def conditional_scores(
    tuples,
    fading,
    orders,
    keys,
    tables,  # SlotTables
    work,  # SlotScratch of slot()
    out,
):
    """:func:`objective_samples` of each tuple (C, N) into ``out`` (C, S)."""
    for c in range(tuples.shape[0]):
        objective_samples(tuples[c], fading, orders, keys, tables, work, out[c])


@njit(cache=True, error_model="numpy", inline="always")
def _placement_key(pos, srt, m):
    """The store key of the joint placement ``pos``: its waypoints sorted into ``srt`` (N,), read
    as the digits of a base-``m`` number."""
    n_uav = pos.shape[0]
    for i in range(n_uav):  # insertion sort: N is small
        v = pos[i]
        j = i
        while j > 0 and srt[j - 1] > v:
            srt[j] = srt[j - 1]
            j -= 1
        srt[j] = v
    key = 0
    for i in range(n_uav):
        key = key * m + srt[i]
    return key


@njit(cache=True, error_model="numpy", inline="always")
def _store_slot(store, key):
    """The store slot of the placement ``key`` (the key itself in a dense store); a placement's
    first lookup takes the next free slot. Open addressing with linear probing: the entry is the
    top bits of ``key`` times 2^64 / phi (Fibonacci hashing), the table at most half full."""
    if store.dense:
        return key
    table_keys = store.table_keys
    mask = table_keys.shape[0] - 1
    h = (uint64(key) * uint64(0x9E3779B97F4A7C15)) >> uint64(store.table_shift)
    i = int64(h)
    while True:
        held = table_keys[i]
        if held == key:
            return store.table_slots[i]
        if held < 0:
            at = store.counter[0]
            table_keys[i] = key
            store.table_slots[i] = at
            store.counter[0] = at + 1
            return at
        i = (i + 1) & mask


@njit(cache=True, error_model="numpy")
def placement_reward(
    pos,  # (N,) int64 the joint placement, any order (UAVs may share a waypoint)
    srt,  # (N,) int64 scratch
    store,  # PlacementStore: the values stored per placement and the common draws
    tables,  # SlotTables
    work,  # SlotScratch of slot()
    scratch,  # (S,)
):
    """Minus the expected objective of the placement ``pos`` on common draws, refined with use.

    A placement is keyed by its sorted waypoints in base M. Its first visit scores it on the first
    ``first`` draws; whenever its visits reach its draws, the next as many draws are added (1, 2,
    4, 8, ... up to S): the placements the learner keeps coming back to, the ones its greedy policy
    is decided on, are known to S draws, while the many an exploring UAV passes once cost little.
    The value is the mean over the draws used so far.
    """
    sums = store.sums  # (C,) summed objective of the draws used so far, per slot
    used = store.used  # (C,) int64 draws used
    visits = store.visits  # (C,) int64 lookups
    fading = store.fading  # (S, M, K): the common draws, S the most a placement is scored on
    orders = store.orders
    keys = store.keys
    rb = tables.rb
    at = _store_slot(store, _placement_key(pos, srt, tables.gain_lin.shape[0]))
    seen = visits[at] + 1
    visits[at] = seen
    u = used[at]
    s_max = fading.shape[0]
    if u < s_max and seen >= u:
        nu = min(s_max, max(store.first, 2 * u))  # first: draws at a placement's first visit
        part = scratch[: nu - u]
        objective_samples(
            srt,
            fading[u:nu],
            orders[u:nu] if rb else orders,
            keys[u:nu] if rb else keys,
            tables,
            work,
            part,
        )
        add = 0.0
        for x in part:
            add += x
        sums[at] += add
        used[at] = nu
    return -(sums[at] / used[at])


@njit(cache=True, error_model="numpy", nogil=True)
def train_expected(
    q,  # (N, M, M) updated in place
    starts,  # (E, N) int64
    u_explore,  # (N, E, T)
    u_action,  # (N, E, T)
    eps,  # (E,)
    alpha,
    gamma,
    feas_ptr,
    feas_idx,
    store,  # PlacementStore of placement_reward (and its common draws), shared across runs
    tables,  # SlotTables
    work,  # SlotScratch of slot()
    returns,  # (E,) out: summed reward per episode
):
    """Independent Q-learning on the expected team objective (the learner of docs/MODEL.md
    section "The expected-reward learner"): each step every UAV's reward is minus the letter's
    objective of the joint placement, its expectation over ``fading``'s common draws."""
    n_uav = starts.shape[1]
    n_ep = starts.shape[0]
    t_max = u_explore.shape[2]
    pos = np.empty(n_uav, dtype=np.int64)
    act = np.empty(n_uav, dtype=np.int64)
    srt = np.empty(n_uav, dtype=np.int64)
    scratch = np.empty(store.fading.shape[0])
    # placement_reward's lookup is inline while the dense store needs no more draws (a call
    # passing the store and table bundles on every step cost as much as the learning itself);
    # the arithmetic and its order are placement_reward's. _choose and _learn inline too.
    sums = store.sums
    used = store.used
    visits = store.visits
    s_max = store.fading.shape[0]
    m = tables.gain_lin.shape[0]
    no_reward = np.empty(0)  # _learn() reads the team reward only
    for e in range(n_ep):
        for i in range(n_uav):
            pos[i] = starts[e, i]
        total = 0.0
        ep_eps = eps[e]
        explore = u_explore[:, e]
        action = u_action[:, e]
        for t in range(t_max):
            _choose(q, pos, explore, action, t, ep_eps, feas_ptr, feas_idx, act)
            refine = True
            r = 0.0
            if store.dense:
                at = _placement_key(act, srt, m)
                seen = visits[at] + 1
                u = used[at]
                if u >= s_max or seen < u:
                    visits[at] = seen
                    r = -(sums[at] / u)
                    refine = False
            if refine:
                r = placement_reward(act, srt, store, tables, work, scratch)
            _learn(q, pos, act, no_reward, r, True, alpha, gamma, feas_ptr, feas_idx)
            total += r
        returns[e] = total
