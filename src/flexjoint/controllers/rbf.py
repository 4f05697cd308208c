"""Gaussian RBF basis of Lemma 1, eq. (11).

``Psi_i(X) = exp(-(X - c_i)^T (X - c_i) / omega^2)``, ``i = 1..l``. The paper
uses ``l = 20`` nodes "evenly spaced in [-2, 2] x [-2, 2]" with width 1 for
both ``f2(x1, x2)`` and ``f4(x1..x4)``; the layout of the centres is not
stated for the 4-D input (docs/paper-notes.md, section 3.4). Only ``||Psi(X)||`` enters the
control law (26), (50). Layouts offered:

* ``"diagonal"``: ``c_i = (s_i, ..., s_i)`` with ``s_i`` evenly spaced in
  ``[lo, hi]``, all coordinates equal (the literal reading for any dimension);
* ``"grid"``: a tensor grid with as close to ``l^(1/dim)`` points per axis as
  gives exactly ``l`` nodes, at least 2 per axis (2-D: 5 x 4 for l = 20; 20 nodes
  cannot make a 4-D grid, which is an error);
* ``"halton"``: the first ``l`` points of the Halton sequence scaled to the box.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ConfigError

__all__ = ["rbf_centres", "rbf_norm", "rbf_norm_diagonal", "rbf_norm_diagonal_sums", "diagonal_sums",
           "RBF_LAYOUTS"]

RBF_LAYOUTS = ("diagonal", "grid", "halton")


def _halton(n: int, dim: int) -> np.ndarray:
    primes = [2, 3, 5, 7, 11, 13, 17, 19][:dim]
    out = np.zeros((n, dim))
    for j, b in enumerate(primes):
        for i in range(n):
            f, r, k = 1.0, 0.0, i + 1
            while k > 0:
                f /= b
                r += f * (k % b)
                k //= b
            out[i, j] = r
    return out


def _grid_shape(n: int, dim: int) -> tuple[int, ...] | None:
    """Per-axis counts with product ``n``, as even as possible; None if impossible."""
    best: tuple[int, ...] | None = None

    def rec(rem: int, d: int, acc: tuple[int, ...]) -> None:
        nonlocal best
        if d == 1:
            if rem < 2:
                return
            cand = (*acc, rem)
            if best is None or max(cand) - min(cand) < max(best) - min(best):
                best = cand
            return
        for k in range(2, rem + 1):
            if rem % k == 0:
                rec(rem // k, d - 1, (*acc, k))

    rec(n, dim, ())
    return tuple(sorted(best, reverse=True)) if best else None


def rbf_centres(layout: str, n: int, dim: int, lo: float = -2.0, hi: float = 2.0) -> np.ndarray:
    """Centres ``c_i`` of an ``n``-node basis on ``[lo, hi]^dim``, shape ``(n, dim)``."""
    if n < 1:
        raise ConfigError("controller.rbf_nodes", f"must be >= 1 (got {n})")
    if not hi > lo:
        raise ConfigError("controller.rbf_range", f"needs hi > lo (got [{lo}, {hi}])")
    if layout == "diagonal":
        s = np.linspace(lo, hi, n)
        return np.repeat(s[:, None], dim, axis=1)
    if layout == "grid":
        shape = _grid_shape(n, dim)
        if shape is None:
            raise ConfigError(
                "controller.rbf_nodes",
                f"the 'grid' layout needs {n} nodes to factor into {dim} axes of at least 2 points "
                f"(e.g. {2**dim} or {3**dim}); use 'diagonal' or 'halton' otherwise",
            )
        axes = [np.linspace(lo, hi, k) for k in shape]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)
    if layout == "halton":
        return lo + (hi - lo) * _halton(n, dim)
    raise ConfigError("controller.rbf_layout", f"must be one of {RBF_LAYOUTS} (got {layout!r})")


@njit(cache=True, error_model="numpy", _nrt=False)
def rbf_norm(x, centres, n: int, dim: int, width: float) -> float:
    """``||Psi(X)||`` for ``X = x[0:dim]``: (11) with breadth ``omega = width``.

    ``centres`` is the flat, row-major ``(n, dim)`` array of node centres.
    """
    inv = 1.0 / (width * width)
    acc = 0.0
    for i in range(n):
        d2 = 0.0
        for j in range(dim):
            e = x[j] - centres[i * dim + j]
            d2 += e * e
        # Psi_i^2 = exp(-2 d2 / omega^2)
        acc += math.exp(-2.0 * d2 * inv)
    return math.sqrt(acc)


@njit(cache=True, inline="always")
def diagonal_sums(x, dim: int):
    """``(sum X_j, sum X_j^2)`` of ``X = x[0:dim]``, the inputs of :func:`rbf_norm_diagonal_sums`.

    Inlined into its callers: no array crosses a compiled call (numba counts the
    references of every array argument of a call that is not inlined).
    """
    s1 = 0.0
    s2 = 0.0
    for j in range(dim):
        s1 += x[j]
        s2 += x[j] * x[j]
    return s1, s2


@njit(cache=True)
def rbf_norm_diagonal(x, n: int, dim: int, lo: float, hi: float, width: float) -> float:
    """``||Psi(X)||`` for the ``"diagonal"`` layout, in O(1) exponentials.

    The same quantity as :func:`rbf_norm` with centres ``(s_i, ..., s_i)``,
    ``s_i = lo + i (hi - lo)/(n - 1)``: :func:`rbf_norm_diagonal_sums` of
    :func:`diagonal_sums` of ``x``.
    """
    s1, s2 = diagonal_sums(x, dim)
    return rbf_norm_diagonal_sums(s1, s2, n, dim, lo, hi, width)


@njit(cache=True, error_model="numpy")
def rbf_norm_diagonal_sums(s1: float, s2: float, n: int, dim: int, lo: float, hi: float,
                           width: float) -> float:
    """:func:`rbf_norm_diagonal` from the sums ``s1 = sum X_j``, ``s2 = sum X_j^2`` (scalars only).

    Completing the square,
    ``|X - c_i|^2 = dim (s_i - m)^2 + S2 - dim m^2`` with ``m = mean(X)`` and
    ``S2 = sum X_j^2``, so ``sum_i Psi_i^2 = exp(-2 (S2 - dim m^2)/w^2)
    sum_i exp(-a (s_i - m)^2)`` with ``a = 2 dim / w^2``. The sum starts at
    the node nearest ``m`` and runs outwards by the recurrences
    ``e_{i+1} = e_i r_i``, ``r_{i+1} = r_i q`` (ratios below one: no overflow).
    The divisors ``dim``, ``n - 1`` and the node spacing are non-zero (the
    config checks ``rbf_nodes`` and the spacing), hence ``error_model="numpy"``.
    """
    m = s1 / dim
    inv = 1.0 / (width * width)
    a = 2.0 * dim * inv
    rest = max(s2 - dim * m * m, 0.0)  # >= 0 up to rounding
    if n == 1:
        u = lo - m
        return math.sqrt(math.exp(-a * u * u - 2.0 * rest * inv))
    delta = (hi - lo) / (n - 1)
    i0 = int(round((m - lo) / delta))
    i0 = min(max(i0, 0), n - 1)
    u = lo + i0 * delta - m
    e0 = math.exp(-a * u * u)
    q = math.exp(-2.0 * a * delta * delta)
    acc = e0
    e = e0
    r = math.exp(-a * (2.0 * u * delta + delta * delta))  # e_{i+1} / e_i, upwards
    for _ in range(i0 + 1, n):
        e *= r
        r *= q
        acc += e
    e = e0
    r = math.exp(-a * (-2.0 * u * delta + delta * delta))  # e_{i-1} / e_i, downwards
    for _ in range(i0):
        e *= r
        r *= q
        acc += e
    return math.sqrt(acc * math.exp(-2.0 * rest * inv))
