"""Exact vertex enumeration of the small polytopes of the static hover test (pure numpy).

The hover test works on polytopes of rotor commands
    P(A, b) = {u in R^n : lo <= u <= hi, A u = b},   A (m, n), m <= 6 rows.
A vertex of P has n linearly independent active constraints; if A has rank r, at least n - r
of them are bounds, so every vertex is found by choosing r "free" coordinates whose columns
(in A's row space) are independent, fixing the others at lo or hi and solving an r x r system.
For n = 6, r = 3 that is C(6, 3) * 2^3 = 160 solves, done as one batched numpy call.
Maxima of convex functions (|Bf u|, a moment component) over P sit at vertices, so they are
found exactly by evaluating the vertices.
"""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np

#: rank tolerance on singular values of the (scaled) constraint matrix
RANK_TOL = 1e-9
#: a solved free coordinate may overshoot its bound by this much (then it is clipped)
BOUND_TOL = 1e-9
#: largest condition number of a free-coordinate basis that is solved
MAX_CONDITION = 1e8


@cache
def _tables(n: int, r: int):
    """Index tables for choosing r free coordinates out of n.

    Returns (free (C, r) int, fixed (C, n - r) int, bits (2^(n-r), n-r) float of 0/1).
    """
    free = np.array(list(itertools.combinations(range(n), r)), dtype=int).reshape(-1, r)
    fixed = np.array([[i for i in range(n) if i not in row] for row in free], dtype=int)
    fixed = fixed.reshape(free.shape[0], n - r)
    bits = np.array(list(itertools.product((0.0, 1.0), repeat=n - r)), dtype=float)
    bits = bits.reshape(2 ** (n - r), n - r)
    for table in (free, fixed, bits):
        table.setflags(write=False)
    return free, fixed, bits


def polytope_vertices(A, b, lo, hi) -> np.ndarray:
    """All vertices of {lo <= u <= hi, A u = b} (possibly repeated).

    Args:
        A: (m, n) constraint matrix, rows scaled to comparable magnitudes (e.g. divided by the
            rotor's maximum thrust so that force rows are dimensionless and moment rows in m).
        b: (m,) right-hand side in the same scaling.
        lo, hi: scalars or (n,) bounds with lo <= hi.
    Returns:
        (K, n) vertices; K = 0 when the polytope is empty.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    b = np.asarray(b, dtype=float).reshape(A.shape[0])
    n = A.shape[1]
    lo = np.broadcast_to(np.asarray(lo, dtype=float), (n,))
    hi = np.broadcast_to(np.asarray(hi, dtype=float), (n,))
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    r = int(np.sum(s > RANK_TOL * max(1.0, s[0] if s.size else 0.0)))
    coeff = U[:, :r].T @ b
    if np.linalg.norm(b - U[:, :r] @ coeff) > RANK_TOL * max(1.0, np.linalg.norm(b)):
        return np.zeros((0, n))  # b outside the range of A: no solution at all
    M = Vt[:r]  # (r, n) orthonormal rows spanning A's row space
    c = coeff / s[:r]  # A u = b  <=>  M u = c
    free, fixed, bits = _tables(n, r)
    corners = lo[fixed][:, None, :] + bits[None] * (hi - lo)[fixed][:, None, :]  # (C, B, n-r)
    if r == 0:
        return corners.reshape(-1, n)[:, np.argsort(fixed[0])]
    MF = np.swapaxes(M[:, free], 0, 1)  # (C, r, r)
    MN = np.swapaxes(M[:, fixed], 0, 1)  # (C, r, n-r)
    sv = np.linalg.svd(MF, compute_uv=False)  # (C, r)
    ok = sv[:, -1] > sv[:, 0] / MAX_CONDITION
    if not np.any(ok):
        return np.zeros((0, n))
    MF, MN, corners, free_i, fixed_i = MF[ok], MN[ok], corners[ok], free[ok], fixed[ok]
    rhs = c[None, None, :] - corners @ np.swapaxes(MN, 1, 2)  # (C, B, r)
    uf = rhs @ np.swapaxes(np.linalg.inv(MF), 1, 2)  # (C, B, r): MF^-1 rhs per corner
    lo_f, hi_f = lo[free_i][:, None, :], hi[free_i][:, None, :]
    inside = np.all((uf >= lo_f - BOUND_TOL) & (uf <= hi_f + BOUND_TOL), axis=-1)  # (C, B)
    uf = np.clip(uf, lo_f, hi_f)
    out = np.empty(uf.shape[:2] + (n,))
    cidx = np.arange(out.shape[0])[:, None, None]
    bidx = np.arange(out.shape[1])[None, :, None]
    out[cidx, bidx, free_i[:, None, :]] = uf
    out[cidx, bidx, fixed_i[:, None, :]] = corners
    return out[inside]


def zero_moment_vertices(Bf, Bm, lo, hi, scale: float) -> np.ndarray:
    """Vertices (K, n) of the zero-moment polytope {lo <= u <= hi, Bm u = 0}.

    Args:
        Bf, Bm: (3, n) force (N) and moment (N m) rows per unit command (Bf unused but kept
            for a uniform signature with `level_vertices`).
        scale: the rotor's maximum thrust (N), used to scale the rows.
    """
    del Bf
    return polytope_vertices(np.asarray(Bm) / scale, np.zeros(3), lo, hi)


def level_vertices(Bf, Bm, lo, hi, scale: float) -> np.ndarray:
    """Vertices (K, n) of {lo <= u <= hi, Bm u = 0, (Bf u)_x = (Bf u)_y = 0} (straight-up force)."""
    A = np.vstack([np.asarray(Bm), np.asarray(Bf)[:2]]) / scale
    return polytope_vertices(A, np.zeros(5), lo, hi)


def moment_margins(Bf, Bm, force, lo, hi, scale: float) -> dict:
    """Moment authority left at hover along each body axis (N m).

    For axis k (roll x, pitch y, yaw z) and sign s = +-1:
        M_k^s = max s (Bm u)_k  s.t.  Bf u = force, (Bm u)_j = 0 for j != k, lo <= u <= hi,
    i.e. the largest pure moment about that axis while the body-frame force stays at its hover
    value. The margin is min(M_k^+, M_k^-) >= 0: what the body can still apply either way.
    An LP over a polytope, solved exactly at its vertices.

    Args:
        Bf, Bm: (3, n) force (N) and moment (N m) rows per unit command.
        force: (3,) hover force Bf u* in the body frame (N).
        scale: the rotor's maximum thrust (N).
    Returns:
        {"roll": N m, "pitch": N m, "yaw": N m}.
    """
    Bf, Bm = np.asarray(Bf, dtype=float), np.asarray(Bm, dtype=float)
    out = {}
    for k, name in enumerate(("roll", "pitch", "yaw")):
        others = [j for j in range(3) if j != k]
        A = np.vstack([Bf, Bm[others]]) / scale
        b = np.concatenate([np.asarray(force, dtype=float), np.zeros(2)]) / scale
        V = polytope_vertices(A, b, lo, hi)
        if V.shape[0] == 0:
            out[name] = 0.0  # numerically only the hover point itself: no authority
            continue
        mk = V @ Bm[k]
        out[name] = float(max(0.0, min(mk.max(), -mk.min())))
    return out
