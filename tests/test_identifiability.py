"""What the logs cannot tell (identification/identifiability.py), on Jacobians whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from quad3dof.identification import identifiability as idf

NAMES = ["thrust_at_ref_1", "cg_x", "friction_roll", "damping_roll"]


def _jac(data: np.ndarray, prior_sd=(1.0, 1.0, 1.0, 1.0)) -> tuple[np.ndarray, int]:
    """Data rows, then one prior row per term (residual (z - z0) / prior_sd)."""
    return np.vstack([data, np.diag(1.0 / np.asarray(prior_sd))]), len(data)


def test_two_terms_the_data_see_only_as_a_sum_are_one_unpinned_direction():
    """Columns 0 and 1 enter the data only as their sum: their difference is left to the prior
    (information 0), and the pair's experiment is the rotor-pair step."""
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 1)) * 30.0
    data = np.hstack([x, x, rng.normal(size=(200, 2)) * 30.0])
    jac, n = _jac(data)
    found = idf.unpinned(jac, n, NAMES)
    assert len(found) == 1
    u = found[0]
    assert {t for t, _ in u.terms} == {"thrust_at_ref_1", "cg_x"} and u.information == pytest.approx(0.0, abs=1e-6)
    # in prior units the unpinned direction is the difference of the two terms' prior-scaled changes
    w = dict(u.terms)
    assert w["thrust_at_ref_1"] * w["cg_x"] < 0 and abs(abs(w["thrust_at_ref_1"]) - abs(w["cg_x"])) < 1e-6
    assert "rotor pair" in u.experiment and "thrust imbalance" in u.text()
    # with unequal priors the weak direction is mostly the tighter-prior term's; the pair is still
    # reported, as the two terms the logs trade off
    jac, n = _jac(data, prior_sd=(0.08, 0.02, 0.02, 0.1))
    assert [{t for t, _ in u.terms} for u in idf.unpinned(jac, n, NAMES)] == [{"thrust_at_ref_1", "cg_x"}]


def test_well_informed_independent_terms_are_not_reported():
    rng = np.random.default_rng(2)
    jac, n = _jac(rng.normal(size=(300, 4)) * 50.0)
    assert idf.unpinned(jac, n, NAMES) == ()


def test_a_strongly_correlated_pair_that_is_still_informed_is_reported_with_its_correlation():
    """Friction and damping seen almost only together (correlated columns) but both well informed:
    no weak direction, a correlation past 0.9, and the two-rates experiment."""
    rng = np.random.default_rng(3)
    base = rng.normal(size=(400, 1))
    data = np.hstack([rng.normal(size=(400, 2)) * 50.0, base * 50.0, (base + 0.05 * rng.normal(size=(400, 1))) * 50.0])
    jac, n = _jac(data)
    found = idf.unpinned(jac, n, NAMES)
    assert len(found) == 1 and found[0].information is None
    assert found[0].correlation == pytest.approx(-1.0, abs=0.1)  # the posterior trades them against each other
    assert "two or more rates" in found[0].experiment


def test_each_experiment_rule_and_the_generic_one():
    assert "rotor pair" in idf.experiment(["thrust_at_ref_2", "cg_y"])
    assert "CCW pair" in idf.experiment(["inertia_zz", "yaw_drag_arm_cw"])
    assert "wide range" in idf.experiment(["drag_exponent", "yaw_drag_arm_ccw"])
    assert "100 Hz" in idf.experiment(["motor_tau", "inertia_xx"])
    assert "free roll alone" in idf.experiment(["cg_z", "pitch_ring_cg_z"])
    assert "tilted" in idf.experiment(["body_damping_x", "damping_roll"])
    assert idf.experiment(["inertia_xx", "cg_z"]) == "free roll and pitch one axis at a time, with rotor steps of two sizes"
