"""DLT points in bulk, for the triangulation and the lag search: the SVD's answer without a
batched SVD.

The weighted DLT point of a keypoint's views is the right singular vector of the smallest
singular value of its ``(2C, 4)`` system ``A``, i.e. the eigenvector of the smallest eigenvalue
of the ``4 x 4`` ``M = A^T A``. A batched SVD costs a LAPACK call per point (most of the lag
search's time, and of subject selection's); here every point is solved at once with
elementwise array arithmetic:

- ``adj(M)`` (the adjugate, ``det(M) M^-1``) has the same eigenvectors, with that one
  dominant (``det / l1`` against ``det / l2``);
- squaring it ``k`` times (trace-normalised) raises the eigenvalue ratio ``l1 / l2`` to the
  power ``2^k``; the column with the largest diagonal is the eigenvector;
- one more product checks convergence; points where it moved by more than :data:`_TOL` are
  squared further, and those still moving (two near-equal smallest eigenvalues: a point no
  pair of rays pins down) or with a degenerate ``M`` are solved by LAPACK's ``eigh``.

The eigenvector agrees with the SVD's to about 1e-12 (the sign aside, which cancels in
``X = h[:3] / h[3]``): the lag curve's medians agreed with the SVD's to 1e-12 of their value
on the synthetic sessions and 5e-14 on the real sample, and every offset, status and count of
lags evaluated was the same (tests/pipeline/triangulation/test_dlt_normal.py holds it to 1e-9).
"""

from __future__ import annotations

import numpy as np

#: ``M``'s unique entries, in this order, on the first axis of the ``(10, N)`` arrays.
SYM4 = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))
#: Squarings for every matrix, then for those not converged (on the real sample 9% after
#: two, 0.2% left for ``eigh`` after four).
_SQUARINGS = (2, 2)
#: Converged when one more product moves the vector by less than this (its error is then
#: about the square of it).
_TOL = 1e-8
#: Matrices solved together: the temporaries stay in the CPU's cache.
_BLOCK = 16384


def outer_sym4(rows: np.ndarray) -> np.ndarray:
    """DLT rows ``(..., R, 4)`` -> ``(..., 10)`` the unique entries of ``sum_r r r^T``."""
    return np.stack([(rows[..., i] * rows[..., j]).sum(axis=-1) for i, j in SYM4], axis=-1)


def _adjugate(m: np.ndarray) -> np.ndarray:
    """``(10, N)`` symmetric 4x4 matrices -> their adjugates, same layout (by 2x2 minors)."""
    m00, m01, m02, m03, m11, m12, m13, m22, m23, m33 = m
    s0, s1, s2 = m00 * m11 - m01 * m01, m00 * m12 - m01 * m02, m00 * m13 - m01 * m03
    s3, s4, s5 = m01 * m12 - m11 * m02, m01 * m13 - m11 * m03, m02 * m13 - m12 * m03
    c5, c4, c3 = m22 * m33 - m23 * m23, m12 * m33 - m13 * m23, m12 * m23 - m13 * m22
    c2, c1 = m02 * m33 - m03 * m23, m02 * m23 - m03 * m22
    return np.stack(
        [
            m11 * c5 - m12 * c4 + m13 * c3,
            -m01 * c5 + m02 * c4 - m03 * c3,
            m13 * s5 - m23 * s4 + m33 * s3,
            -m12 * s5 + m22 * s4 - m23 * s3,
            m00 * c5 - m02 * c2 + m03 * c1,
            -m03 * s5 + m23 * s2 - m33 * s1,
            m02 * s5 - m22 * s2 + m23 * s1,
            m03 * s4 - m13 * s2 + m33 * s0,
            -m02 * s4 + m12 * s2 - m23 * s0,
            m02 * s3 - m12 * s1 + m22 * s0,
        ]
    )


def _full(b: np.ndarray) -> list[list[np.ndarray]]:
    """``(10, N)`` -> the 4x4 nested list of ``(N,)`` rows (symmetric views, no copies)."""
    e = {ij: b[k] for k, ij in enumerate(SYM4)}
    return [[e[(min(i, j), max(i, j))] for j in range(4)] for i in range(4)]


def _normalised_square(b: np.ndarray) -> np.ndarray:
    """``B @ B`` of ``(10, N)`` symmetric matrices, over its trace."""
    f = _full(b)
    sq = np.stack([sum(f[i][k] * f[k][j] for k in range(4)) for i, j in SYM4])
    return sq / (sq[0] + sq[4] + sq[7] + sq[9])


def _power(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Trace-normalised ``(10, N)`` ``B``: its column of largest diagonal ``h`` and ``B h``,
    unit ``(4, N)``, and how far ``h`` moved ``(N,)`` (about ``B``'s eigenvalue ratio)."""
    f = _full(b)
    pick = np.argmax(np.stack([b[0], b[4], b[7], b[9]]), axis=0)
    h = np.stack([np.choose(pick, f[i]) for i in range(4)])
    h /= np.linalg.norm(h, axis=0)
    nxt = np.stack([sum(f[i][k] * h[k] for k in range(4)) for i in range(4)])
    nxt /= np.linalg.norm(nxt, axis=0)
    return nxt, np.abs(nxt - h * np.sign((nxt * h).sum(axis=0))).max(axis=0)


def _block(m: np.ndarray) -> np.ndarray:
    """:func:`smallest_eigenvector` of at most :data:`_BLOCK` matrices."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        b = _adjugate(m)
        b = b / (b[0] + b[4] + b[7] + b[9])
        for _ in range(_SQUARINGS[0]):
            b = _normalised_square(b)
        h, moved = _power(b)
        slow = np.flatnonzero(~(moved <= _TOL))  # NaN (a degenerate M) included
        if slow.size:  # a smaller eigenvalue gap: square those further
            b = b[:, slow]
            for _ in range(_SQUARINGS[1]):
                b = _normalised_square(b)
            h[:, slow], moved[slow] = _power(b)
    bad = ~np.isfinite(m).all(axis=0)
    h[:, bad] = np.nan
    slow = np.flatnonzero(~(moved <= _TOL) & ~bad)
    if slow.size:
        full = np.empty((slow.size, 4, 4))
        for k, (i, j) in enumerate(SYM4):
            full[:, i, j] = full[:, j, i] = m[k, slow]
        h[:, slow] = np.linalg.eigh(full)[1][:, :, 0].T
    return h


def smallest_eigenvector(m: np.ndarray) -> np.ndarray:
    """``(10, N)`` symmetric positive semi-definite 4x4 matrices -> ``(4, N)`` unit
    eigenvectors of their smallest eigenvalues (sign arbitrary)."""
    n = m.shape[1]
    out = np.empty((4, n))
    for a in range(0, n, _BLOCK):
        out[:, a : a + _BLOCK] = _block(m[:, a : a + _BLOCK])
    return out


def normal_points(m: np.ndarray) -> np.ndarray:
    """``(10, N)`` DLT normal matrices -> points ``(N, 3)`` (NaN where at infinity)."""
    h = smallest_eigenvector(m)
    with np.errstate(divide="ignore", invalid="ignore"):
        X = (h[:3] / h[3]).T
    X[~np.isfinite(X).all(axis=1)] = np.nan
    return X
