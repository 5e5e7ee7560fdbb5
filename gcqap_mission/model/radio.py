"""The uplink radio model of one slot (docs/MODEL.md section 2), vectorised over a batch of slots.

Geometry and large-scale loss are deterministic; fading is sampled elsewhere and handed in
(sample, then evaluate). :func:`evaluate_slots` is the one implementation of association, power
control, interference, SINR, outage and reward; :func:`evaluate_uplink` wraps it for one slot
given positions, as the public entry point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.params import RadioParams
from gcqap_mission.units import db_to_lin, dbm_to_w, lin_to_db


def _as_xy(name: str, xy_m: object) -> FloatArray:
    arr = np.asarray(xy_m, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ConfigError(f"expected an array of shape (n, 2), got {arr.shape}", field=name)
    if not np.all(np.isfinite(arr)):
        raise ConfigError("positions must be finite", field=name)
    return arr


def elevation_deg(horizontal_m: FloatArray, altitude_m: FloatArray) -> FloatArray:
    """Elevation angle ``asin(h / d)`` in degrees for horizontal distance and altitude (same shape)."""
    distance_m = np.hypot(horizontal_m, altitude_m)
    return np.degrees(np.arcsin(altitude_m / distance_m))


def los_probability(elev_deg: FloatArray, params: RadioParams) -> FloatArray:
    """``clip(b1 (theta - xi), 0, 1) ** b2`` (the letter's fit reaches 8.5 at zenith: clipped)."""
    return np.clip(params.b1 * (elev_deg - params.xi_deg), 0.0, 1.0) ** params.b2


def excess_loss_db(p_los: FloatArray, params: RadioParams) -> FloatArray:
    """LoS/NLoS excess loss: mixed in linear scale (default) or in dB (``kappa_mixing="db"``)."""
    if params.kappa_mixing == "db":
        return p_los * params.kappa_los_db + (1.0 - p_los) * params.kappa_nlos_db
    mixed = p_los * db_to_lin(params.kappa_los_db) + (1.0 - p_los) * db_to_lin(params.kappa_nlos_db)
    return lin_to_db(mixed)


def path_loss_db(
    uav_xy_m: FloatArray,
    user_xy_m: FloatArray,
    *,
    altitude_m: float | FloatArray,
    params: RadioParams,
) -> FloatArray:
    """Large-scale loss ``L_eff = 10 log10 K0 + 10 alpha log10 d + excess`` in dB, shape (N, K).

    Args:
        uav_xy_m: UAV horizontal positions, (N, 2), metres.
        user_xy_m: Ground-user positions, (K, 2), metres (users are at height 0).
        altitude_m: UAV altitude above the users, scalar or (N,), metres (> 0).
        params: Radio parameters.
    """
    alt = np.broadcast_to(np.asarray(altitude_m, dtype=np.float64), (uav_xy_m.shape[0],))
    if np.any(alt <= 0):
        raise ConfigError("UAV altitude must be above the ground (> 0 m)", field="altitude_m")
    diff = uav_xy_m[:, None, :] - user_xy_m[None, :, :]
    horizontal_m = np.hypot(diff[..., 0], diff[..., 1])
    alt_nk = np.broadcast_to(alt[:, None], horizontal_m.shape)
    distance_m = np.hypot(horizontal_m, alt_nk)
    elev = np.degrees(np.arcsin(alt_nk / distance_m))
    excess = excess_loss_db(los_probability(elev, params), params)
    return params.k0_db + 10.0 * params.path_loss_exponent * np.log10(distance_m) + excess


@dataclass(frozen=True, slots=True)
class SlotBatch:
    """Outcome of B slots with N UAVs and K users (arrays own their memory)."""

    serving: IntArray  # (B, K) index of the serving UAV
    tx_power_dbm: FloatArray  # (B, K)
    sinr_lin: FloatArray  # (B, K)
    outage: BoolArray  # (B, K)
    rate_bps: FloatArray  # (B, K)
    reward: FloatArray  # (B, N), eq. (M9)
    outage_priority: FloatArray  # (B,) nan where there is no priority user
    outage_non_priority: FloatArray  # (B,) nan where there is no non-priority user
    outage_network: FloatArray  # (B,)


def block_start(keys: FloatArray, blocks: int) -> IntArray:
    """The block a user's key points to under "random" assignment: ``min(floor(u R), R - 1)``."""
    return np.minimum((np.asarray(keys, dtype=np.float64) * blocks).astype(np.int64), blocks - 1)


def _rb_blocks(
    serving: IntArray,
    keys: FloatArray,
    num_uavs: int,
    blocks: int,
    *,
    assignment: str = "lowest",
    is_priority: BoolArray | None = None,
) -> IntArray:
    """Resource block of each user, docs/MODEL.md (M21).

    A cell ranks its users by ``keys`` (priority users first when ``is_priority`` is given, the
    ``priority_first`` option); the user of rank j of cell s takes

    - "lowest": block ``j mod R``;
    - "coordinated": block ``(o_s + j) mod R``, ``o_s`` the number of users of the cells before s;
    - "random": the first block, from ``min(floor(u R), R - 1)`` on cyclically, that the cell has
      used at most ``floor(j / R)`` times (so distinct blocks until the cell has used all R).
    """
    batch, num_users = serving.shape
    if is_priority is None:
        order = np.lexsort((keys, serving), axis=-1)  # (B, K): by cell, then key
    else:
        non_priority = np.broadcast_to(~np.asarray(is_priority, dtype=bool), serving.shape)
        order = np.lexsort((keys, non_priority, serving), axis=-1)  # by cell, class, then key
    sorted_cell = np.take_along_axis(serving, order, axis=1)
    counts = np.zeros((batch, num_uavs), dtype=np.int64)
    np.add.at(counts, (np.repeat(np.arange(batch), num_users), serving.ravel()), 1)
    starts = np.cumsum(counts, axis=1) - counts  # first sorted position of each cell
    rank_sorted = np.arange(num_users)[None, :] - np.take_along_axis(starts, sorted_cell, axis=1)
    if assignment == "lowest":
        block_sorted = rank_sorted % blocks
    elif assignment == "coordinated":
        block_sorted = np.arange(num_users)[None, :] % blocks  # o_s + j is the sorted position
    elif assignment == "random":
        first = np.take_along_axis(block_start(keys, blocks), order, axis=1)
        occupied = np.zeros((batch, num_uavs, blocks), dtype=np.int64)
        rows = np.arange(batch)
        probe = np.arange(blocks)[None, :]
        block_sorted = np.empty_like(rank_sorted)
        for j in range(num_users):  # in the cells' rank order, every row at once
            cell = sorted_cell[:, j]
            level = rank_sorted[:, j] // blocks
            candidates = (first[:, j, None] + probe) % blocks  # (B, R) in probing order
            free = occupied[rows[:, None], cell[:, None], candidates] <= level[:, None]
            chosen = candidates[rows, np.argmax(free, axis=1)]
            occupied[rows, cell, chosen] += 1
            block_sorted[:, j] = chosen
    else:
        raise ConfigError(f"unknown block assignment {assignment!r}", field="block_assignment")
    block = np.empty_like(serving)
    np.put_along_axis(block, order, block_sorted, axis=1)
    return block


@dataclass(frozen=True, slots=True)
class _Uplink:
    """The intermediate quantities of B slots (shapes in the comments)."""

    large_scale_gain: FloatArray  # (B, N, K) 10^(-L/10)
    gain: FloatArray  # (B, N, K) with fading
    serving: IntArray  # (B, K)
    tx_dbm: FloatArray  # (B, K)
    tx_w: FloatArray  # (B, K)
    served: BoolArray  # (B, N, K)
    signal_w: FloatArray  # (B, K)
    interference_w: FloatArray  # (B, K)
    bandwidth_hz: float


def user_p0_dbm(params: RadioParams, is_priority: BoolArray | None) -> float | FloatArray:
    """The open-loop target of each user, docs/MODEL.md (M27): P0, plus the UE-specific offset
    for priority users. A scalar (the letter's one P0) while the offset is 0; else (K,)."""
    if params.p0_priority_offset_db == 0.0:
        return params.p0_dbm
    if is_priority is None:
        raise ConfigError(
            "p0_priority_offset_db needs the users' priority labels", field="is_priority"
        )
    offset = np.where(np.asarray(is_priority, dtype=bool), params.p0_priority_offset_db, 0.0)
    return params.p0_dbm + offset


def _uplink(
    path_loss_db_bnk: FloatArray,
    fading_bnk: FloatArray | None,
    params: RadioParams,
    rb_keys: FloatArray | None,
    is_priority: BoolArray | None = None,
) -> _Uplink:
    pl = np.asarray(path_loss_db_bnk, dtype=np.float64)
    batch, num_uavs, num_users = pl.shape
    large_scale = db_to_lin(-pl)
    gain = large_scale
    if fading_bnk is not None:
        gain = large_scale * fading_bnk
    # Same transmit power towards every UAV: max received power == max gain; argmax ties -> lowest n.
    serving = np.argmax(gain, axis=1)  # (B, K)
    pl_serving = np.take_along_axis(pl, serving[:, None, :], axis=1)[:, 0, :]
    tx_dbm = np.minimum(
        params.p_max_dbm,
        user_p0_dbm(params, is_priority)
        + params.alpha_ol * pl_serving
        + 10.0 * np.log10(params.resource_blocks),
    )
    tx_w = dbm_to_w(tx_dbm)
    rx_w = tx_w[:, None, :] * gain  # (B, N, K) power of user k received at UAV n
    signal_w = np.take_along_axis(rx_w, serving[:, None, :], axis=1)[:, 0, :]
    served = serving[:, None, :] == np.arange(num_uavs)[None, :, None]  # (B, N, K)
    if params.interference == "full":
        interference_at_w = np.where(served, 0.0, rx_w).sum(axis=2)  # (B, N)
        interference_w = np.take_along_axis(interference_at_w, serving, axis=1)
        bandwidth_hz = params.bandwidth_hz
    else:
        blocks = params.blocks_for(num_users, num_uavs)
        keys = (
            np.broadcast_to(np.arange(num_users, dtype=np.float64), (batch, num_users))
            if rb_keys is None
            else np.asarray(rb_keys, dtype=np.float64)
        )
        block = _rb_blocks(
            serving,
            keys,
            num_uavs,
            blocks,
            assignment=params.block_assignment,
            is_priority=is_priority if params.priority_first else None,
        )
        on_block = block[:, :, None] == np.arange(blocks)[None, None, :]  # (B, K, R)
        per_block_w = np.einsum("bnk,bkr->bnr", rx_w, on_block.astype(np.float64))
        same_w = per_block_w[np.arange(batch)[:, None], serving, block]  # (B, K) incl. own signal
        # Own signal is removed by subtraction; clip the rounding residue at zero.
        interference_w = np.maximum(same_w - signal_w, 0.0)
        bandwidth_hz = params.bandwidth_hz / blocks
    return _Uplink(
        large_scale, gain, serving, tx_dbm, tx_w, served, signal_w, interference_w, bandwidth_hz
    )


def evaluate_slots(
    path_loss_db_bnk: FloatArray,
    fading_bnk: FloatArray | None,
    is_priority: BoolArray,
    params: RadioParams,
    *,
    rb_keys: FloatArray | None = None,
) -> SlotBatch:
    """Association, open-loop power control, interference, SINR, outage and reward of B slots.

    Args:
        path_loss_db_bnk: Large-scale loss L_eff, (B, N, K), dB.
        fading_bnk: Small-scale power gains |f|^2, (B, N, K), or None for |f|^2 = 1.
        is_priority: (K,) priority labels.
        params: Radio parameters.
        rb_keys: (B, K) keys that order each cell's users for block assignment under
            ``interference="rb"`` (uniform draws give the random order of docs/MODEL.md (M7)); None = index order.

    Returns:
        A :class:`SlotBatch`.
    """
    u = _uplink(path_loss_db_bnk, fading_bnk, params, rb_keys, np.asarray(is_priority, dtype=bool))
    serving, tx_dbm, served = u.serving, u.tx_dbm, u.served
    num_users = serving.shape[1]
    batch = serving.shape[0]
    signal_w, interference_w, bandwidth_hz = u.signal_w, u.interference_w, u.bandwidth_hz
    noise_w = dbm_to_w(params.noise_dbm_for(num_users, served.shape[1]))
    sinr = signal_w / (noise_w + interference_w)
    outage = sinr < db_to_lin(params.sinr_threshold_db)
    rate = bandwidth_hz * np.log2(1.0 + sinr)

    pr = np.asarray(is_priority, dtype=bool)
    served_f = served.astype(np.float64)
    out_f = outage.astype(np.float64)[:, None, :]
    pr_f = pr.astype(np.float64)[None, None, :]
    n_pr = (served_f * pr_f).sum(axis=2)
    n_nr = (served_f * (1.0 - pr_f)).sum(axis=2)
    o_pr = (served_f * out_f * pr_f).sum(axis=2)
    o_nr = (served_f * out_f * (1.0 - pr_f)).sum(axis=2)
    phi_pr = np.divide(o_pr, n_pr, out=np.zeros_like(o_pr), where=n_pr > 0)
    phi_nr = np.divide(o_nr, n_nr, out=np.zeros_like(o_nr), where=n_nr > 0)
    reward = (
        -params.mu_pr * o_pr - params.mu_nr * o_nr - params.mu_pr * phi_pr - params.mu_nr * phi_nr
    )

    n_prio = int(pr.sum())
    n_non = num_users - n_prio
    nan = np.full(batch, np.nan)
    out_prio = outage[:, pr].mean(axis=1) if n_prio else nan
    out_non = outage[:, ~pr].mean(axis=1) if n_non else nan
    return SlotBatch(
        serving=serving,
        tx_power_dbm=tx_dbm,
        sinr_lin=sinr,
        outage=outage,
        rate_bps=rate,
        reward=reward,
        outage_priority=out_prio,
        outage_non_priority=out_non,
        outage_network=outage.mean(axis=1),
    )


def conditional_outage_probability(
    path_loss_db_bnk: FloatArray,
    fading_bnk: FloatArray,
    params: RadioParams,
    *,
    rb_keys: FloatArray | None = None,
    is_priority: BoolArray | None = None,
) -> FloatArray:
    """Each user's outage probability given every draw but its own fading to its serving UAV.

    docs/MODEL.md eq. (M12): user k is served by s iff ``|f_ks|^2 > c = max_{n != s} g_kn / gbar_ks``
    (``gbar`` the large-scale gain, ``g`` the instantaneous one); given the other draws, and so the
    interference I_k, the memoryless Rayleigh power makes ``|f_ks|^2 = c + Exp(1)`` on that event, so
    ``P(outage | rest) = 1 - exp(-max(0, y - c))`` with ``y = gamma_th (sigma^2 + I_k) / (p_k gbar_ks)``.
    Its mean over draws is the outage probability itself (the same expectation as the outage
    indicator's), with less variance (Rao-Blackwell): it takes the fading of the signal out of
    the noise.

    Returns:
        (B, K) probabilities, for the draws ``fading_bnk`` (B, N, K) and ``rb_keys`` (B, K)
        (``is_priority`` (K,) is needed under ``priority_first``).
    """
    if params.priority_first and is_priority is None:
        raise ConfigError("priority_first needs the users' priority labels", field="is_priority")
    u = _uplink(path_loss_db_bnk, fading_bnk, params, rb_keys, is_priority)
    noise_w = dbm_to_w(params.noise_dbm_for(u.serving.shape[1], u.served.shape[1]))
    gbar_s = np.take_along_axis(u.large_scale_gain, u.serving[:, None, :], axis=1)[:, 0, :]
    c = np.where(u.served, 0.0, u.gain / gbar_s[:, None, :]).max(axis=1)  # (B, K)
    y = db_to_lin(params.sinr_threshold_db) * (noise_w + u.interference_w) / (u.tx_w * gbar_s)
    return -np.expm1(-np.maximum(y - c, 0.0))


@dataclass(frozen=True, slots=True)
class UplinkReport:
    """One slot of the uplink (shapes: N UAVs, K users)."""

    path_loss_db: FloatArray  # (N, K) large-scale L_eff
    gain_lin: FloatArray  # (N, K) 10^(-L/10) |f|^2
    serving: IntArray  # (K,)
    tx_power_dbm: FloatArray  # (K,)
    sinr_db: FloatArray  # (K,)
    outage: BoolArray  # (K,)
    rate_bps: FloatArray  # (K,)
    reward: FloatArray  # (N,) eq. (M9) per UAV
    outage_priority: float  # nan if there is no priority user
    outage_non_priority: float  # nan if there is no non-priority user
    outage_network: float

    @property
    def system_reward(self) -> float:
        """Sum of the UAVs' rewards, the letter's R[t]."""
        return float(self.reward.sum())


def evaluate_uplink(
    uav_xy_m: object,
    user_xy_m: object,
    is_priority: object,
    *,
    params: RadioParams | None = None,
    fading: object | None = None,
    altitude_m: float | FloatArray = 100.0,
    rng: np.random.Generator | None = None,
) -> UplinkReport:
    """Evaluate one uplink slot exactly as docs/MODEL.md section 2 describes.

    Args:
        uav_xy_m: UAV horizontal positions, (N, 2), metres.
        user_xy_m: User positions, (K, 2), metres.
        is_priority: (K,) booleans, True for priority users.
        params: Radio parameters (default :class:`RadioParams`).
        fading: None for |f|^2 = 1, else an (N, K) array of |f|^2.
        altitude_m: UAV altitude, scalar or (N,).
        rng: Orders each cell's users for block assignment under ``interference="rb"``
            (None: index order).

    Returns:
        An :class:`UplinkReport`.

    Raises:
        ConfigError: on malformed shapes or values.
    """
    params = params or RadioParams()
    uav = _as_xy("uav_xy_m", uav_xy_m)
    users = _as_xy("user_xy_m", user_xy_m)
    pr = np.asarray(is_priority, dtype=bool)
    if pr.shape != (users.shape[0],):
        raise ConfigError(
            f"expected shape ({users.shape[0]},), got {pr.shape}", field="is_priority"
        )
    if uav.shape[0] == 0:
        raise ConfigError("at least one UAV is needed", field="uav_xy_m")
    pl = path_loss_db(uav, users, altitude_m=altitude_m, params=params)
    fad = None
    if fading is not None:
        fad = np.asarray(fading, dtype=np.float64)
        if fad.shape != pl.shape:
            raise ConfigError(f"expected shape {pl.shape}, got {fad.shape}", field="fading")
        if np.any(fad < 0) or not np.all(np.isfinite(fad)):
            raise ConfigError("fading power gains must be finite and >= 0", field="fading")
        fad = fad[None]
    keys = None if rng is None else rng.random((1, users.shape[0]))
    out = evaluate_slots(pl[None], fad, pr, params, rb_keys=keys)
    gain = db_to_lin(-pl) * (1.0 if fad is None else fad[0])
    with np.errstate(divide="ignore"):
        sinr_db = lin_to_db(out.sinr_lin[0])
    return UplinkReport(
        path_loss_db=pl,
        gain_lin=gain,
        serving=out.serving[0],
        tx_power_dbm=out.tx_power_dbm[0],
        sinr_db=sinr_db,
        outage=out.outage[0],
        rate_bps=out.rate_bps[0],
        reward=out.reward[0],
        outage_priority=float(out.outage_priority[0]),
        outage_non_priority=float(out.outage_non_priority[0]),
        outage_network=float(out.outage_network[0]),
    )


__all__ = [
    "SlotBatch",
    "UplinkReport",
    "elevation_deg",
    "conditional_outage_probability",
    "evaluate_slots",
    "evaluate_uplink",
    "excess_loss_db",
    "los_probability",
    "path_loss_db",
]
