"""Rational functions num(x)/den(x) with exact polynomial bookkeeping (for the hybrid analysis's pole
condition, docs/algorithms.md §1): sums and products keep numerator and denominator coefficients, so the
poles of a loop are the roots of one polynomial, not of a sampled response.
"""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["_Rational"]


class _Rational:
    """num(x)/den(x), coefficients highest power first (``np.polyval`` convention)."""

    __slots__ = ("num", "den")

    def __init__(self, num: Any, den: Any = (1.0,)) -> None:
        self.num = np.atleast_1d(np.asarray(num, dtype=float))
        self.den = np.atleast_1d(np.asarray(den, dtype=float))

    @staticmethod
    def _lift(other: Any) -> "_Rational":
        return other if isinstance(other, _Rational) else _Rational([float(other)])

    def __add__(self, other: Any) -> "_Rational":
        o = self._lift(other)
        a, b = np.polymul(self.num, o.den), np.polymul(o.num, self.den)
        n = max(a.size, b.size)
        a, b = np.pad(a, (n - a.size, 0)), np.pad(b, (n - b.size, 0))
        total = a + b
        # Exact cancellations (e.g. C_1 C_4 = -Z_cm Z_cs at transparency) leave rounding residue; clear it
        # so that an identically zero numerator is recognised as such.
        total[np.abs(total) <= 1e-12 * (np.abs(a) + np.abs(b))] = 0.0
        return _Rational(total, np.polymul(self.den, o.den))

    __radd__ = __add__

    def __neg__(self) -> "_Rational":
        return _Rational(-self.num, self.den)

    def __sub__(self, other: Any) -> "_Rational":
        return self + (-self._lift(other))

    def __rsub__(self, other: Any) -> "_Rational":
        return self._lift(other) - self

    def __mul__(self, other: Any) -> "_Rational":
        o = self._lift(other)
        return _Rational(np.polymul(self.num, o.num), np.polymul(self.den, o.den))

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> "_Rational":
        o = self._lift(other)
        return _Rational(np.polymul(self.num, o.den), np.polymul(self.den, o.num))

    def __rtruediv__(self, other: Any) -> "_Rational":
        return self._lift(other) / self

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.polyval(self.num, x) / np.polyval(self.den, x)
