"""numba kernels of the GC-QAP annealing's incremental facility-location cost.

They replace ``argsort`` and ``where``/``minimum`` temporaries with single passes that produce the
same floats: the best and second-best dissimilarity of each cover point over the selected columns
(ties resolved like a stable argsort: the first position wins), and the cover-point distances if one
selected column is replaced. The weighted sum itself stays a numpy ``w @ x`` (a BLAS dot whose
summation order is the library's and the CPU's), so the costs, and every annealing decision, are
bit-identical to the plain numpy code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def replaced_distances(d, best_pos, best, second, pos, new_v, out):  # type: ignore[no-untyped-def]
    """``out = minimum(where(best_pos == pos, second, best), d[:, new_v])``."""
    for i in range(d.shape[0]):
        w = second[i] if best_pos[i] == pos else best[i]
        v = d[i, new_v]
        out[i] = w if w <= v else v


@njit(cache=True, error_model="numpy")
def neighbourhoods_csr(points_m, radius_m):  # type: ignore[no-untyped-def]
    """``local_neighbourhoods`` as CSR (ptr, idx): the same ``hypot`` test, ascending indices.

    Points are bucketed in square cells of side ``radius + 1e-9 + 1``; a point's candidates are
    the 3 x 3 cells around it (``hypot >= max(|dx|, |dy|)``, so no pair outside can pass). The test
    itself is numpy's, pair by pair. Plain loops only (numba compiles them quickly).
    """
    n = points_m.shape[0]
    lim = radius_m + 1e-9
    side = lim + 1.0
    x0 = points_m[0, 0]
    y0 = points_m[0, 1]
    for i in range(n):
        x0 = min(x0, points_m[i, 0])
        y0 = min(y0, points_m[i, 1])
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    nx = 1
    ny = 1
    for i in range(n):
        cx[i] = int((points_m[i, 0] - x0) / side)
        cy[i] = int((points_m[i, 1] - y0) / side)
        nx = max(nx, cx[i] + 1)
        ny = max(ny, cy[i] + 1)
    # counting sort of the points by cell (stable: ascending index inside a cell)
    cell_ptr = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cell_ptr[cy[i] * nx + cx[i] + 1] += 1
    for c in range(nx * ny):
        cell_ptr[c + 1] += cell_ptr[c]
    fill = cell_ptr[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cy[i] * nx + cx[i]
        members[fill[c]] = i
        fill[c] += 1
    ptr = np.zeros(n + 1, dtype=np.int64)
    idx = np.empty(0, dtype=np.int64)
    for sweep in range(2):  # first count, then fill
        cnt = 0
        for i in range(n):
            px = points_m[i, 0]
            py = points_m[i, 1]
            start = cnt
            for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
                for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
                    c = gy * nx + gx
                    for t in range(cell_ptr[c], cell_ptr[c + 1]):
                        j = members[t]
                        d = math.hypot(points_m[j, 0] - px, points_m[j, 1] - py)
                        if d <= lim and d > 0:
                            if sweep == 1:  # insert into the row, kept ascending
                                pos = cnt
                                while pos > start and idx[pos - 1] > j:
                                    idx[pos] = idx[pos - 1]
                                    pos -= 1
                                idx[pos] = j
                            cnt += 1
            ptr[i + 1] = cnt
        if sweep == 0:
            idx = np.empty(cnt, dtype=np.int64)
    return ptr, idx
