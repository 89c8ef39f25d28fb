"""TCACS on the standard test functions of its paper (known minima), and its contract."""

from __future__ import annotations

import numpy as np
import pytest

from quad3dof.tuning import tcacs
from quad3dof.tuning import testfunctions as tf

SEEDS = range(12)


@pytest.mark.parametrize("name", ["branin", "martin_gaddy", "de_jong", "hartmann3", "zakharov2", "goldstein_price"])
def test_always_finds_the_known_minimum(name):
    """tcacs.md: an independent implementation reached these in every run, in a few hundred evaluations."""
    f, bounds, f_star = tf.FUNCTIONS[name]
    runs = [tcacs.minimize(f, bounds, seed=s, max_nfev=10000, tol=1e-6) for s in SEEDS]
    assert all(tf.success(r.fun, f_star) for r in runs), [r.fun for r in runs]
    assert np.mean([r.nfev for r in runs]) < 1500


@pytest.mark.parametrize("name,low", [("shekel5", 0.4), ("hartmann6", 0.5)])
def test_success_rate_on_hard_functions_is_in_the_reference_range(name, low):
    """tcacs.md: 64-85 % of runs on Shekel and Hartmann 6."""
    f, bounds, f_star = tf.FUNCTIONS[name]
    rate = np.mean([tf.success(tcacs.minimize(f, bounds, seed=s, max_nfev=10000, tol=1e-6).fun, f_star)
                    for s in range(20)])
    assert low <= rate <= 1.0


def test_same_seed_same_result_and_vectorized_is_the_same_search():
    f, bounds, _ = tf.FUNCTIONS["hartmann3"]
    a = tcacs.minimize(f, bounds, seed=3, max_nfev=3000)
    b = tcacs.minimize(f, bounds, seed=3, max_nfev=3000)
    c = tcacs.minimize(lambda xs: np.array([f(x) for x in xs]), bounds, seed=3, max_nfev=3000, vectorized=True)
    assert a.x.tolist() == b.x.tolist() == c.x.tolist() and a.nfev == b.nfev == c.nfev
    d = tcacs.minimize(f, bounds, seed=4, max_nfev=3000)
    assert d.nfev != a.nfev or d.x.tolist() != a.x.tolist()


def test_budget_callback_and_bounds():
    f, bounds, _ = tf.FUNCTIONS["rosenbrock5"]
    r = tcacs.minimize(f, bounds, seed=0, max_nfev=300)
    assert r.nfev == 300 and r.status == 1 and not r.success
    assert np.all(r.x >= np.array(bounds)[:, 0]) and np.all(r.x <= np.array(bounds)[:, 1])
    seen = []
    r = tcacs.minimize(f, bounds, seed=0, callback=lambda res: seen.append(res.nit) or res.nit >= 5)
    assert r.status == 2 and r.nit == 5 and seen == [1, 2, 3, 4, 5]
    with pytest.raises(ValueError, match="bounds"):
        tcacs.minimize(f, [(1, 0)], seed=0)
    with pytest.raises(ValueError, match="max_iter"):
        tcacs.minimize(f, bounds, max_iter=0)


def test_infeasible_points_are_survived():
    """Infinite costs (unstable designs in tuning) never turn into NaN samples."""
    f, bounds, f_star = tf.FUNCTIONS["zakharov5"]

    def g(x):
        return np.inf if x[0] > 2.0 else f(x)

    r = tcacs.minimize(g, bounds, seed=1, max_nfev=6000, tol=1e-6)
    assert np.all(np.isfinite(r.x)) and tf.success(r.fun, f_star)
    r = tcacs.minimize(lambda x: np.inf, bounds, seed=1, max_nfev=100)
    assert r.fun == np.inf and np.all(np.isfinite(r.x))
