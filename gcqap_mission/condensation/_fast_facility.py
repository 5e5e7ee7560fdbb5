"""numba kernels of the GC-QAP annealing's incremental facility-location cost.

They replace ``argsort`` and ``where``/``minimum`` temporaries with single passes that produce the
same floats: the best and second-best dissimilarity of each cover point over the selected columns
(ties resolved like a stable argsort: the first position wins), and the cover-point distances if one
selected column is replaced. The weighted sum itself stays a numpy ``w @ x`` (a BLAS dot whose
summation order is the library's and the CPU's), so the costs, and every annealing decision, are
bit-identical to the plain numpy code.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import math
import os

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from scipy.spatial import cKDTree


@njit(cache=True, error_model="numpy")
def best_two(d, selected, best_pos, best, second):
    """Per row of ``d[:, selected]``: first argmin position, min, and the next value in stable order."""
    c_rows = d.shape[0]
    m = selected.shape[0]
    for i in range(c_rows):
        b = np.inf
        bp = 0
        s = np.inf
        for j in range(m):
            v = d[i, selected[j]]
            if v < b:
                s = b
                b = v
                bp = j
            elif v < s:
                s = v
        if m == 1:
            s = np.inf
        best_pos[i] = bp
        best[i] = b
        second[i] = s


@njit(cache=True, error_model="numpy")
def replaced_distances(d, best_pos, best, second, pos, new_v, out):
    """``out = minimum(where(best_pos == pos, second, best), d[:, new_v])``."""
    for i in range(d.shape[0]):
        w = second[i] if best_pos[i] == pos else best[i]
        v = d[i, new_v]
        out[i] = w if w <= v else v


def neighbourhoods_csr(points_m, radius_m):
    """``local_neighbourhoods`` as CSR (ptr, idx): the same ``hypot`` test, ascending indices.

    scipy's k-d tree finds the candidate pairs (with a small margin); numpy's ``hypot`` then
    applies exactly the test of ``local_neighbourhoods``. Vectorised numpy, no compilation (a
    numba version cost ~1 s of compile time on every cold start for ~10 ms of work).
    """
    pts = np.ascontiguousarray(points_m, dtype=np.float64)
    n = pts.shape[0]
    lim = radius_m + 1e-9
    pairs = cKDTree(pts).query_pairs(lim * (1.0 + 1e-9) + 1e-9, output_type="ndarray")
    i, j = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
    d = np.hypot(pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1])
    keep = (d <= lim) & (d > 0)
    rows = np.concatenate([i[keep], j[keep]])
    cols = np.concatenate([j[keep], i[keep]])
    order = np.lexsort((cols, rows))
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=ptr[1:])
    return ptr, cols[order].astype(np.int64)


# ---------------------------------------------------------------- numpy's own BLAS dot, from numba
@intrinsic
def _call_ddot(typingctx, fn_addr, n, x_ptr, y_ptr):
    """Call ``double cblas_ddot(int64 n, double *x, int64 1, double *y, int64 1)`` at ``fn_addr``."""
    sig = types.float64(types.int64, types.int64, types.voidptr, types.voidptr)

    def codegen(context, builder, signature, args):
        addr, n_, x, y = args
        i64 = ir.IntType(64)
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.DoubleType(), [i64, vp, i64, vp, i64])
        fn = builder.inttoptr(addr, fnty.as_pointer())
        one = ir.Constant(i64, 1)
        return builder.call(fn, [n_, x, one, y, one])

    return sig, codegen


@njit(cache=True, error_model="numpy")
def blas_dot(addr, w, x):
    """``w @ x`` by the BLAS ``ddot`` at ``addr`` (contiguous float64 vectors)."""
    return _call_ddot(addr, w.shape[0], w.ctypes.data, x.ctypes.data)


@functools.cache
def numpy_ddot_address() -> int | None:
    """Address of the ``cblas_ddot`` numpy's ``w @ x`` calls, or None when it cannot be proven.

    numpy's wheels bundle scipy-openblas (ILP64, ``scipy_cblas_ddot64_``); loading the bundled
    library again returns the instance numpy already uses (same kernel, same OPENBLAS_CORETYPE).
    The address is accepted only if it reproduces ``w @ x`` bit for bit on random vectors.
    """
    here = os.path.dirname(np.__file__)
    for path in sorted(glob.glob(os.path.join(here, os.pardir, "numpy.libs", "*openblas64*.so*"))):
        try:
            fn = ctypes.CDLL(path).scipy_cblas_ddot64_
        except (OSError, AttributeError):
            continue
        addr = ctypes.cast(fn, ctypes.c_void_p).value
        if addr is None:
            continue
        rng = np.random.default_rng(12345)
        for n in (1, 7, 33, 100, 129, 1000, 1601, 4099):
            w = rng.random(n) * 4.0
            x = rng.random(n) * 1e5
            if blas_dot(addr, w, x) != float(w @ x):
                break
        else:
            return int(addr)
    return None


@njit(cache=True, error_model="numpy", nogil=True)
def anneal_loop(
    rng,
    d,
    w,
    selected,
    n_grid,
    nb_ptr,
    nb_idx,
    ddot,
    t0,
    t_min,
    rho,
    max_levels,
    proposals_per_level,
    jump_max,
    jump_min,
    flat_levels,
    flat_tolerance,
):
    """The annealing loop of ``AnnealingCondenser.anneal`` with the same draws and arithmetic.

    Draws from ``rng`` in the Python loop's order (numba's Generator methods reproduce numpy's);
    costs are the BLAS dot at ``ddot`` (numpy's own), exp/log are libm's like Python's ``math``.
    ``selected`` (the initial state) is updated in place. Returns (best selection, cost, levels).
    """
    budget = selected.shape[0]
    c_rows = d.shape[0]
    best_pos = np.empty(c_rows, dtype=np.int64)
    best = np.empty(c_rows)
    second = np.empty(c_rows)
    trial = np.empty(c_rows)
    best_two(d, selected, best_pos, best, second)
    cost = blas_dot(ddot, w, best)
    in_set = np.zeros(n_grid, dtype=np.bool_)
    for j in range(budget):
        in_set[selected[j]] = True
    j_init = cost if cost > 0 else 1.0
    best_sel = selected.copy()
    best_cost = cost
    history = np.empty(max_levels)
    temperature = t0
    levels = 0
    flat_scale = flat_tolerance * max(abs(j_init), 1e-300)
    while temperature >= t_min and levels < max_levels:
        frac = math.log(temperature / t_min) / math.log(t0 / t_min)
        frac = min(1.0, max(0.0, frac))
        p_jump = jump_min + (jump_max - jump_min) * frac
        for _ in range(proposals_per_level):
            pos = rng.integers(0, budget)
            old_v = selected[pos]
            new_v = -1
            if rng.random() >= p_jump:
                lo = nb_ptr[old_v]
                hi = nb_ptr[old_v + 1]
                n_free = 0
                for j in range(lo, hi):
                    if not in_set[nb_idx[j]]:
                        n_free += 1
                if n_free > 0:
                    pick = rng.integers(0, n_free)
                    for j in range(lo, hi):
                        v = nb_idx[j]
                        if not in_set[v]:
                            if pick == 0:
                                new_v = v
                                break
                            pick -= 1
            if new_v < 0:
                if budget == n_grid:
                    break
                while True:
                    new_v = rng.integers(0, n_grid)
                    if not in_set[new_v]:
                        break
            replaced_distances(d, best_pos, best, second, pos, new_v, trial)
            new_cost = blas_dot(ddot, w, trial)
            d_pct = 100.0 * (new_cost - cost) / j_init
            if d_pct <= 0.0 or rng.random() < math.exp(-d_pct / temperature):
                in_set[old_v] = False
                in_set[new_v] = True
                selected[pos] = new_v
                best_two(d, selected, best_pos, best, second)
                cost = blas_dot(ddot, w, best)
                if cost < best_cost:
                    best_cost = cost
                    for j in range(budget):  # a loop: slice assignment compiles ~2 s slower
                        best_sel[j] = selected[j]
        history[levels] = cost
        levels += 1
        if levels >= flat_levels:
            mx = history[levels - flat_levels]
            mn = mx
            for j in range(levels - flat_levels, levels):
                mx = max(mx, history[j])
                mn = min(mn, history[j])
            if mx - mn <= flat_scale:
                break
        temperature *= rho
    return best_sel, best_cost, levels


@functools.cache
def load_kernels() -> bool:
    """Compile, or load from the on-disk cache, the kernels of the annealing loop; True if in use.

    Runs them once on tiny inputs with the real call's types (``max_levels=0``: no level, no draw,
    on a throwaway generator), so that a condensation's measured wall time is the algorithm's and
    not numba's one-off start in a fresh process. False when the loop cannot run in numba (no
    bit-exact BLAS dot), in which case nothing is loaded.
    """
    ddot = numpy_ddot_address()
    if ddot is None:
        return False
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    nb_ptr, nb_idx = neighbourhoods_csr(pts, 2.0)
    anneal_loop(
        np.random.default_rng(0),
        np.ones((2, 2)),
        np.ones(2),
        np.zeros(1, dtype=np.int64),
        2,
        nb_ptr,
        nb_idx,
        ddot,
        1.0,
        0.5,
        0.9,
        0,
        1,
        0.5,
        0.05,
        1,
        1e-9,
    )
    return True
