"""numba kernels of the GC-QAP annealing's incremental facility-location cost.

They replace ``argsort`` and ``where``/``minimum`` temporaries with single passes that produce the
same floats: the best and second-best dissimilarity of each cover point over the selected columns
(ties resolved like a stable argsort: the first position wins), and the cover-point distances if one
selected column is replaced. The weighted sum itself stays a numpy ``w @ x`` (a BLAS dot whose
summation order is the library's and the CPU's), so the costs, and every annealing decision, are
bit-identical to the plain numpy code.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def best_two(d, selected, best_pos, best, second):  # type: ignore[no-untyped-def]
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


@njit(cache=True)
def replaced_distances(d, best_pos, best, second, pos, new_v, out):  # type: ignore[no-untyped-def]
    """``out = minimum(where(best_pos == pos, second, best), d[:, new_v])``."""
    for i in range(d.shape[0]):
        w = second[i] if best_pos[i] == pos else best[i]
        v = d[i, new_v]
        out[i] = w if w <= v else v


@njit(cache=True)
def neighbourhoods_csr(points_m, radius_m):  # type: ignore[no-untyped-def]
    """``local_neighbourhoods`` as CSR (ptr, idx): the same ``hypot`` test, ascending indices.

    A sweep over the points sorted by x visits only pairs with ``|dx| <= radius + 1e-9`` (``hypot``
    is at least ``|dx|``, so no other pair can pass); the test itself is numpy's, pair by pair.
    """
    n = points_m.shape[0]
    lim = radius_m + 1e-9
    xs = points_m[:, 0].copy()
    order = np.argsort(xs, kind="mergesort")
    sx = xs[order]
    ptr = np.zeros(n + 1, dtype=np.int64)
    rows = []
    total = 0
    for i in range(n):
        px = points_m[i, 0]
        py = points_m[i, 1]
        lo = np.searchsorted(sx, px - lim - 1.0, side="left")
        hi = np.searchsorted(sx, px + lim + 1.0, side="right")
        found = np.empty(hi - lo, dtype=np.int64)
        c = 0
        for t in range(lo, hi):
            j = order[t]
            d = np.hypot(points_m[j, 0] - px, points_m[j, 1] - py)
            if d <= lim and d > 0:
                found[c] = j
                c += 1
        row = np.sort(found[:c])
        rows.append(row)
        total += c
        ptr[i + 1] = total
    idx = np.empty(total, dtype=np.int64)
    for i in range(n):
        idx[ptr[i] : ptr[i + 1]] = rows[i]
    return ptr, idx
