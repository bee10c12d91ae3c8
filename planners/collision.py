"""Compiled collision checks of the lattice's candidates (paper Fig 8), one pass over all of them.

The footprint is a row of circles along the cart's axis at each sampled pose. Against the static
map it reads the clearance map (bilinear, 0 off the map, on a zero-padded copy); against perceived
objects it places each object's circles where constant velocity puts them when the cart reaches the
sample. The rules are those of :meth:`planners.lattice.LatticePlanner` (module docstring, item 5):
contact always counts; a margin counts only where the candidate goes deeper into it than the cart
already is at its first pose (plus a tolerance); a moving object's prediction ends at the horizon.
Looping in compiled code visits each (candidate, sample, circle, object) once instead of building
four-dimensional numpy temporaries; ``tests/planners/test_lattice.py`` checks it against the
array form it replaced (:func:`candidate_collisions_reference`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _bilinear(clear, nx2, ny2, res, ox, oy, x, y):  # pragma: no cover - compiled
    fx = min(max((x - ox) / res + 0.5, 0.0), nx2 - 1.000001)
    fy = min(max((y - oy) / res + 0.5, 0.0), ny2 - 1.000001)
    ix = int(fx)
    iy = int(fy)
    tx = fx - ix
    ty = fy - iy
    i00 = iy * nx2 + ix
    top = clear[i00] * (1.0 - tx) + clear[i00 + 1] * tx
    bot = clear[i00 + nx2] * (1.0 - tx) + clear[i00 + nx2 + 1] * tx
    return top * (1.0 - ty) + bot * ty


@njit(cache=True)
def candidate_collisions(  # noqa: C901 - one pass over candidates, kept in one piece
    X, Y, H, S,  # (N, P) candidate poses and arc lengths
    check,  # (N,) bool: the rows to check (the others: clear, contact at inf)
    foot_off, foot_r,  # footprint circle offsets along the axis (C,), their radius
    clear, nx2, ny2, res, ox, oy,  # zero-padded clearance map, flattened; padded shape; resolution; origin
    use_grid, static_margin, tolerance,
    centres, vel, radii, moving,  # object circles (K, 2), (K, 2), (K,), (K,) bool
    object_margin, v_pred, horizon_s,  # the margin kept to each object circle (K,)
):  # pragma: no cover - compiled
    """``(col_static, first_static, col_obj, first_obj, first_by_circle)``: per candidate, whether and
    where (arc length) it first meets the map, and the objects; per candidate and object circle, the
    first arc length where it meets that circle (inf where never). Rows not in ``check`` are left
    clear with contact at inf (and may hold NaN)."""
    n, p = X.shape
    nc = foot_off.shape[0]
    nk = radii.shape[0]
    col_static = np.zeros(n, dtype=np.bool_)
    col_obj = np.zeros(n, dtype=np.bool_)
    first_static = np.full(n, np.inf)
    first_obj = np.full(n, np.inf)
    first_k = np.full((n, nk), np.inf)
    fx = np.empty(nc)
    fy = np.empty(nc)
    allowed_k = np.empty(nk)
    for i in range(n):
        if not check[i]:
            continue
        start_depth = -np.inf
        allowed = 0.0
        for j in range(p):
            c, s = math.cos(H[i, j]), math.sin(H[i, j])
            for q in range(nc):
                fx[q] = X[i, j] + foot_off[q] * c
                fy[q] = Y[i, j] + foot_off[q] * s
            sj = S[i, j]
            if use_grid:
                hit = False
                if j == 0:
                    for q in range(nc):
                        d = foot_r + static_margin - _bilinear(clear, nx2, ny2, res, ox, oy, fx[q], fy[q])
                        start_depth = max(start_depth, d)
                    allowed = max(start_depth, 0.0) + tolerance
                for q in range(nc):
                    cl = _bilinear(clear, nx2, ny2, res, ox, oy, fx[q], fy[q])
                    if (cl < foot_r and start_depth <= static_margin) or foot_r + static_margin - cl > allowed:
                        hit = True
                        break
                if hit:
                    col_static[i] = True
                    if sj < first_static[i]:
                        first_static[i] = sj
            if nk:
                t_raw = sj / v_pred
                t = min(t_raw, horizon_s)
                for k in range(nk):
                    qx = centres[k, 0] + vel[k, 0] * t
                    qy = centres[k, 1] + vel[k, 1] * t
                    if j == 0:
                        deepest = -np.inf
                        for q in range(nc):
                            dist = math.hypot(fx[q] - qx, fy[q] - qy)
                            deepest = max(deepest, foot_r + radii[k] + object_margin[k] - dist)
                        allowed_k[k] = max(deepest, 0.0) + tolerance
                    if moving[k] and not t_raw < horizon_s:
                        continue  # the prediction ends at the horizon
                    close = False
                    for q in range(nc):
                        dist = math.hypot(fx[q] - qx, fy[q] - qy)
                        if dist < foot_r + radii[k] or foot_r + radii[k] + object_margin[k] - dist > allowed_k[k]:
                            close = True
                            break
                    if close:
                        col_obj[i] = True
                        if sj < first_obj[i]:
                            first_obj[i] = sj
                        if sj < first_k[i, k]:
                            first_k[i, k] = sj
    return col_static, first_static, col_obj, first_obj, first_k
