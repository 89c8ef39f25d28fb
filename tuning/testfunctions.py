"""Standard multi-minima test functions of the TCACS paper, with their known minima.

Each entry: (function of one point, bounds, known minimum f*).  Used by the TCACS tests
and bench/tcacs.py.
"""

from __future__ import annotations

import math

import numpy as np


def branin(x):
    a, b, c, r, s, t = 1.0, 5.1 / (4 * math.pi**2), 5 / math.pi, 6.0, 10.0, 1 / (8 * math.pi)
    return a * (x[1] - b * x[0] ** 2 + c * x[0] - r) ** 2 + s * (1 - t) * math.cos(x[0]) + s


def goldstein_price(x):
    x1, x2 = x
    a = 1 + (x1 + x2 + 1) ** 2 * (19 - 14 * x1 + 3 * x1**2 - 14 * x2 + 6 * x1 * x2 + 3 * x2**2)
    b = 30 + (2 * x1 - 3 * x2) ** 2 * (18 - 32 * x1 + 12 * x1**2 + 48 * x2 - 36 * x1 * x2 + 27 * x2**2)
    return a * b


def easom(x):
    return -math.cos(x[0]) * math.cos(x[1]) * math.exp(-((x[0] - math.pi) ** 2 + (x[1] - math.pi) ** 2))


def martin_gaddy(x):
    return (x[0] - x[1]) ** 2 + ((x[0] + x[1] - 10) / 3) ** 2


def de_jong(x):
    return float(np.sum(np.asarray(x) ** 2))


def rosenbrock(x):
    x = np.asarray(x)
    return float(np.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))


def zakharov(x):
    x = np.asarray(x)
    s = np.sum(0.5 * np.arange(1, len(x) + 1) * x)
    return float(np.sum(x**2) + s**2 + s**4)


_H3A = np.array([[3.0, 10, 30], [0.1, 10, 35], [3.0, 10, 30], [0.1, 10, 35]])
_H3P = np.array([[0.3689, 0.1170, 0.2673], [0.4699, 0.4387, 0.7470], [0.1091, 0.8732, 0.5547],
                 [0.03815, 0.5743, 0.8828]])
_HC = np.array([1.0, 1.2, 3.0, 3.2])
_H6A = np.array([[10, 3, 17, 3.5, 1.7, 8], [0.05, 10, 17, 0.1, 8, 14], [3, 3.5, 1.7, 10, 17, 8],
                 [17, 8, 0.05, 10, 0.1, 14]])
_H6P = 1e-4 * np.array([[1312, 1696, 5569, 124, 8283, 5886], [2329, 4135, 8307, 3736, 1004, 9991],
                        [2348, 1451, 3522, 2883, 3047, 6650], [4047, 8828, 8732, 5743, 1091, 381]])


def hartmann3(x):
    return -float(np.sum(_HC * np.exp(-np.sum(_H3A * (np.asarray(x) - _H3P) ** 2, axis=1))))


def hartmann6(x):
    return -float(np.sum(_HC * np.exp(-np.sum(_H6A * (np.asarray(x) - _H6P) ** 2, axis=1))))


_SA = np.array([[4, 4, 4, 4], [1, 1, 1, 1], [8, 8, 8, 8], [6, 6, 6, 6], [3, 7, 3, 7], [2, 9, 2, 9],
                [5, 5, 3, 3], [8, 1, 8, 1], [6, 2, 6, 2], [7, 3.6, 7, 3.6]], dtype=float)
_SC = np.array([0.1, 0.2, 0.2, 0.4, 0.4, 0.6, 0.3, 0.7, 0.5, 0.5])


def shekel(m):
    def f(x):
        return -float(np.sum(1.0 / (np.sum((np.asarray(x) - _SA[:m]) ** 2, axis=1) + _SC[:m])))
    return f


def shubert(x):
    j = np.arange(1, 6)
    return float(np.prod([np.sum(j * np.cos((j + 1) * xi + j)) for xi in x]))


FUNCTIONS = {
    "branin": (branin, [(-5, 10), (0, 15)], 0.397887),
    "goldstein_price": (goldstein_price, [(-2, 2), (-2, 2)], 3.0),
    "easom": (easom, [(-100, 100), (-100, 100)], -1.0),
    "shubert": (shubert, [(-10, 10), (-10, 10)], -186.7309),
    "martin_gaddy": (martin_gaddy, [(0, 10), (0, 10)], 0.0),
    "de_jong": (de_jong, [(-5.12, 5.12)] * 3, 0.0),
    "hartmann3": (hartmann3, [(0, 1)] * 3, -3.86278),
    "hartmann6": (hartmann6, [(0, 1)] * 6, -3.32237),
    "shekel5": (shekel(5), [(0, 10)] * 4, -10.1532),
    "shekel7": (shekel(7), [(0, 10)] * 4, -10.4029),
    "shekel10": (shekel(10), [(0, 10)] * 4, -10.5364),
    "rosenbrock2": (rosenbrock, [(-5, 10)] * 2, 0.0),
    "rosenbrock5": (rosenbrock, [(-5, 10)] * 5, 0.0),
    "zakharov2": (zakharov, [(-5, 10)] * 2, 0.0),
    "zakharov5": (zakharov, [(-5, 10)] * 5, 0.0),
}


def success(f: float, f_star: float) -> bool:
    """|f - f*| < 1e-4 |f*| + 1e-4 (tcacs.md)."""
    return abs(f - f_star) < 1e-4 * abs(f_star) + 1e-4
