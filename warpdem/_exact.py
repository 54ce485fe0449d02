"""Host arithmetic that gives the same bits on every CPU.

A run's initial state is computed on the host: each template's mass properties and principal frame, its
spheres in that frame, a factory's random poses. NumPy hands matrix products and norms of vectors to
OpenBLAS, which picks its kernels (and with them the order of a sum's terms) by the CPU it finds, and it
computes ``np.sin``/``np.cos`` with SIMD code chosen the same way (AVX2 or AVX-512). LAPACK's ``eigh`` of an
axially symmetric template's inertia picks an arbitrary pair of axes in the degenerate plane, whichever
rounding it met. So the same seed and code gave other body frames and other fill poses on another host, and
a GPU run, which diverges from its first bit like every granular flow, another pile (docs/physics.md,
"Batched worlds").

Here every result is made of operations that IEEE 754 rounds correctly and that run in a fixed order:
element-wise ``+ - * /`` and ``sqrt`` (the same bits in any SIMD width), sums of a fixed few terms written
out, and the math module's ``sin`` and ``cos`` (the C library's, one scalar code path whatever the CPU's
vector units). Nothing here calls BLAS or LAPACK.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["cos_sin", "det3", "dot3", "gram", "line_fit", "norm", "rows_times", "solve", "symmetric_eigen3",
           "transpose_times"]


def cos_sin(angles) -> tuple[np.ndarray, np.ndarray]:
    """Cosines and sines of ``angles`` (rad), each by the math module (not NumPy's SIMD code)."""
    a = np.asarray(angles, dtype=np.float64)
    flat = a.ravel().tolist()
    return (np.array([math.cos(x) for x in flat], dtype=np.float64).reshape(a.shape),
            np.array([math.sin(x) for x in flat], dtype=np.float64).reshape(a.shape))


def norm(v) -> float:
    """Euclidean length of a short vector, its squares summed in order (``np.linalg.norm`` calls BLAS)."""
    total = 0.0
    for x in np.asarray(v, dtype=np.float64).ravel().tolist():
        total += x * x
    return math.sqrt(total)


def dot3(points, a) -> np.ndarray:
    """Each row of ``points`` (..., 3) dotted with the 3-vector ``a``: p0 a0 + p1 a1 + p2 a2, in that order."""
    p = np.asarray(points, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    return p[..., 0] * a[0] + p[..., 1] * a[1] + p[..., 2] * a[2]


def rows_times(points, m) -> np.ndarray:
    """``points`` (n, 3) times the 3 x 3 matrix ``m`` (row vectors: column j of the result is
    sum_k p_k m[k, j], summed in k order), as ``points @ m`` without BLAS."""
    p = np.asarray(points, dtype=np.float64)
    m = np.asarray(m, dtype=np.float64)
    return np.stack([p[:, 0] * m[0, j] + p[:, 1] * m[1, j] + p[:, 2] * m[2, j] for j in range(3)], axis=1)


def det3(m) -> float:
    """Determinant of a 3 x 3 matrix by its first row's cofactors."""
    a = [[float(x) for x in row] for row in np.asarray(m, dtype=np.float64)]
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))


def symmetric_eigen3(m, sweeps: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and unit eigenvectors (the columns) of a symmetric 3 x 3 matrix, by cyclic
    Jacobi rotations in Python floats (the classic rotation with t = sign(theta) / (|theta| + sqrt(theta^2 + 1))).

    A rotation zeroes one off-diagonal entry; sweeps over the three go on until all three are zero or
    ``sweeps`` have run (they converge quadratically: a few sweeps reach rounding). Each eigenvector's
    component of largest magnitude (the first of equal ones) is made positive, and equal eigenvalues keep
    their order of the diagonal, so the result is a function of the matrix's bits alone. ValueError for a
    matrix that is not finite, square 3 x 3 and symmetric."""
    a = np.asarray(m, dtype=np.float64)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"a finite 3 x 3 matrix is needed, got shape {a.shape}")
    if not np.array_equal(a, a.T):
        raise ValueError("the matrix must be symmetric (equal to its transpose to the bit)")
    A = [[float(x) for x in row] for row in a]
    V = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    for _ in range(sweeps):
        if A[0][1] == 0.0 and A[0][2] == 0.0 and A[1][2] == 0.0:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = A[p][q]
            if apq == 0.0:
                continue
            theta = (A[q][q] - A[p][p]) / (2.0 * apq)
            if abs(theta) > 1e150:  # theta^2 would overflow: t -> 1 / (2 theta)
                t = 0.5 / theta
            else:
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            r = 3 - p - q  # the third index
            app, aqq, apr, aqr = A[p][p], A[q][q], A[p][r], A[q][r]
            A[p][p] = app - t * apq
            A[q][q] = aqq + t * apq
            A[p][q] = A[q][p] = 0.0
            A[p][r] = A[r][p] = c * apr - s * aqr
            A[q][r] = A[r][q] = s * apr + c * aqr
            for k in range(3):
                vkp, vkq = V[k][p], V[k][q]
                V[k][p] = c * vkp - s * vkq
                V[k][q] = s * vkp + c * vkq
    values = [A[0][0], A[1][1], A[2][2]]
    order = sorted(range(3), key=lambda i: (values[i], i))
    w = np.array([values[i] for i in order])
    vectors = np.array([[V[k][i] for i in order] for k in range(3)])
    for j in range(3):
        col = vectors[:, j]
        big = max(range(3), key=lambda k: (abs(col[k]), -k))
        if col[big] < 0.0:
            vectors[:, j] = -col
    return w, vectors


def line_fit(x, y) -> tuple[float, float]:
    """Least-squares line y = a + b x through the points, as (a, b): the centred sums by ``math.fsum``
    (correctly rounded, so in no CPU's order), b = sum dx dy / sum dx^2. NaNs where every x is the same."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = len(x)
    if n == 0:
        return math.nan, math.nan
    xm, ym = math.fsum(x.tolist()) / n, math.fsum(y.tolist()) / n
    dx, dy = x - xm, y - ym
    sxx = math.fsum((dx * dx).tolist())
    if not sxx > 0.0:
        return math.nan, math.nan
    b = math.fsum((dx * dy).tolist()) / sxx
    return ym - b * xm, b


def gram(a) -> np.ndarray:
    """A^T A of an (n, k) matrix, each entry by ``math.fsum`` of its column products."""
    a = np.asarray(a, dtype=np.float64)
    k = a.shape[1]
    g = np.empty((k, k))
    for i in range(k):
        for j in range(i, k):
            g[i, j] = g[j, i] = math.fsum((a[:, i] * a[:, j]).tolist())
    return g


def transpose_times(a, y) -> np.ndarray:
    """A^T y of an (n, k) matrix and an (n,) vector, each entry by ``math.fsum``."""
    a = np.asarray(a, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return np.array([math.fsum((a[:, i] * y).tolist()) for i in range(a.shape[1])])


def solve(m, b) -> np.ndarray:
    """x with m x = b for a small square m, by Gaussian elimination with partial pivoting in Python floats
    (``np.linalg.solve`` calls LAPACK). ValueError for a singular matrix."""
    a = [[float(v) for v in row] for row in np.asarray(m, dtype=np.float64)]
    x = [float(v) for v in np.asarray(b, dtype=np.float64)]
    n = len(x)
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: (abs(a[r][col]), -r))
        if a[pivot][col] == 0.0:
            raise ValueError("the matrix is singular")
        a[col], a[pivot], x[col], x[pivot] = a[pivot], a[col], x[pivot], x[col]
        for r in range(col + 1, n):
            f = a[r][col] / a[col][col]
            if f != 0.0:
                for c in range(col, n):
                    a[r][c] -= f * a[col][c]
                x[r] -= f * x[col]
    out = [0.0] * n
    for r in range(n - 1, -1, -1):
        s = x[r]
        for c in range(r + 1, n):
            s -= a[r][c] * out[c]
        out[r] = s / a[r][r]
    return np.array(out)
