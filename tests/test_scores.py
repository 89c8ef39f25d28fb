"""The moving-axes rule of reference-fit.md: an axis that moves at least MOVING_DEG in its window is
scored by its NRMSE fit, the others by RMSE; the means are checked against sums done by hand."""

from __future__ import annotations

import math

import pytest

from quad3dof.identification.fit import LogScore
from quad3dof.identification.scores import MOVING_DEG, MovingScore, moving_score
from quad3dof.core.errors import InputError


def _score(path: str, fit: dict, rmse: dict, travel: dict) -> LogScore:
    return LogScore(path, (0.0, 1.0), fit, rmse, dict.fromkeys(fit, 0.0), travel)


def test_moving_axes_are_scored_by_fit_and_the_others_by_rmse():
    scored = [_score("a", {"roll": 70.0, "pitch": -300.0, "yaw": 10.0}, {"roll": 3.0, "pitch": 0.5, "yaw": 1.5},
                     {"roll": 29.5, "pitch": 2.0, "yaw": MOVING_DEG}),
              _score("b", {"pitch": 80.0}, {"pitch": 2.0}, {"pitch": 42.0})]
    m = moving_score(scored)
    assert MOVING_DEG == 10.0  # reference-fit.md: "axes that move less than about 10 deg"
    assert m.moving == (("a", "roll"), ("a", "yaw"), ("b", "pitch"))  # exactly 10 deg counts as moving
    assert m.fit_percent == pytest.approx((70.0 + 10.0 + 80.0) / 3)
    assert m.still == (("a", "pitch"),) and m.rmse_deg == 0.5
    assert m.text() == ("axes moving >= 10 deg: mean fit 53.3 % over 3; the 1 that move less: "
                        "mean RMSE 0.50 deg")
    at_15 = moving_score(scored, 15.0)
    assert at_15.fit_percent == pytest.approx(75.0) and at_15.rmse_deg == pytest.approx(1.0)


def test_a_failed_replay_is_not_dropped_and_bad_input_names_its_field():
    m = moving_score([_score("a", {"roll": math.nan, "pitch": 50.0}, {"roll": math.nan, "pitch": 1.0},
                             {"roll": 20.0, "pitch": 20.0})])
    assert math.isnan(m.fit_percent) and len(m.moving) == 2
    assert moving_score([]).text() == "no axis moves 10 deg"
    with pytest.raises(InputError) as e:
        moving_score([_score("a", {"roll": 1.0}, {"roll": 1.0}, {})])
    assert e.value.where == "travel_deg"
    with pytest.raises(InputError) as e:
        MovingScore(0.0, 1.0, (), 1.0, ())
    assert e.value.where == "moving_deg"


def test_family_means_keep_a_failed_window():
    from types import SimpleNamespace

    ws = [SimpleNamespace(family="roll"), SimpleNamespace(family="roll"), SimpleNamespace(family="yaw")]
    scored = [_score("a", {"roll": 60.0}, {"roll": 1.0}, {"roll": 20.0}),
              _score("b", {"roll": math.nan}, {"roll": math.nan}, {"roll": 20.0}),
              _score("c", {"yaw": 40.0}, {"yaw": 1.0}, {"yaw": 5.0})]
    from quad3dof.identification.scores import family_means

    means = family_means(ws, scored)
    assert math.isnan(means["roll"]["roll"]) and means["yaw"]["yaw"] == 40.0
