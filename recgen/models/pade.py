"""Pade approximation of the pure delay in the torque path (order 1-3)."""

from __future__ import annotations

import math

import control
import numpy as np
from numpy.typing import NDArray

__all__ = ["pade_delay", "pade_coefficients"]


def pade_coefficients(delay: float, order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator and denominator of the [n/n] Pade approximant of exp(-s delay).

    Coefficients in descending powers of s, denominator monic. Low order only
    (1-3), so the polynomial form is harmless here.
    """
    if order not in (1, 2, 3):
        raise ValueError("Pade order must be 1, 2 or 3")
    n = order
    # c_k = (2n-k)! n! / ((2n)! k! (n-k)!) * delay^k ; den = sum c_k s^k, num = sum (-1)^k c_k s^k
    c = [
        math.factorial(2 * n - k)
        * math.factorial(n)
        / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k))
        * delay**k
        for k in range(n + 1)
    ]
    den = np.array(c[::-1])
    num = np.array([(-1) ** k * c[k] for k in range(n + 1)][::-1])
    return num / den[0], den / den[0]


def pade_delay(delay: float, order: int) -> control.StateSpace:
    """State-space Pade delay, input delayed torque reference, output the delayed signal.

    A zero delay gives a static unit gain (no states).
    """
    if delay == 0.0:
        return control.ss([], [], [], [[1.0]])
    num, den = pade_coefficients(delay, order)
    n = order
    # Controllable canonical form of num/den (both degree n, den monic).
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    d = num[0]
    c = (num[1:] - d * den[1:]).reshape(1, n)
    return control.ss(a, b, c, [[d]])
