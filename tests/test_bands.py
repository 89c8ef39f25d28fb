"""Prediction bands (identification/bands.py) against sampling theory, and the rig file's posterior."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from quad3dof.core.errors import InputError
from quad3dof.identification import bands, fit, rigfile, terms as T

from support import SHARED, needs_shared


def _posterior(scale: float = 1e-4) -> bands.Posterior:
    rng = np.random.default_rng(5)
    a = rng.normal(size=(len(T.NAMES), len(T.NAMES)))
    return bands.Posterior(T.NAMES, scale * (a @ a.T) / len(T.NAMES))


def test_draws_follow_the_posterior_and_the_seed():
    """Small enough that no draw is clipped: the draws' mean and covariance in the fitted
    coordinates are the posterior's, within sampling error (n = 300); the same seed, the same draws."""
    prior = fit.handbook_prior()
    post = _posterior(1e-6)
    p = prior.base
    z = np.array([T.to_z(T.to_vector(d)) for d in bands.draws(p, post, prior, n=300, seed=3)])
    z0 = T.to_z(T.to_vector(p))
    sd = np.sqrt(np.diag(post.covariance))
    low, high = T.bounds_z()
    free = (z0 - low > 6 * sd) & (high - z0 > 6 * sd)  # the terms whose draws the bounds never clip
    assert free.sum() >= 15
    assert np.all(np.abs(z.mean(axis=0) - z0)[free] < 4 * sd[free] / np.sqrt(300))
    np.testing.assert_allclose(np.cov(z.T)[np.ix_(free, free)], post.covariance[np.ix_(free, free)],
                               atol=0.3 * np.abs(post.covariance).max())
    again = bands.draws(p, post, prior, n=5, seed=3)
    assert again == bands.draws(p, post, prior, n=5, seed=3) and again != bands.draws(p, post, prior, n=5, seed=4)


def test_a_band_of_samples_from_the_truths_own_distribution_holds_its_level():
    """Replays and log drawn from one distribution: the central 90 % band of the ensemble `compare`
    draws (bands.DRAWS replays) holds 90 % of fresh samples, averaged over 10 000 rows (binomial
    sd 0.3 %; each row's band from 32 draws varies, its mean coverage is the level by Weibull's
    positions, up to about 1 % from interpolating the order statistics in value rather than in
    probability; numpy's default linear positions give 85 %)."""
    rng = np.random.default_rng(7)
    replays = [rng.normal(size=(10_000, 3)) for _ in range(bands.DRAWS)]
    lo, hi = bands.band(replays)
    truth = rng.normal(size=(10_000, 3))
    for j in range(3):
        assert bands.coverage(truth[:, j], lo[:, j], hi[:, j]) == pytest.approx(0.9, abs=0.015)
    replays = [rng.normal(size=(10, 3)) for _ in range(100)]
    replays[0][5] = np.nan  # one replay's NaN leaves the band; many replays' NaN makes it NaN
    lo, hi = bands.band(replays)
    assert np.isfinite(lo[5]).all()
    lo, hi = bands.band([np.full((3, 3), np.nan)] * 3 + [np.zeros((3, 3))])
    assert np.isnan(lo).all() and bands.coverage(np.zeros(3), lo[:, 0], hi[:, 0]) == 0.0


def test_a_posterior_that_is_not_the_terms_covariance_is_refused(tmp_path):
    with pytest.raises(InputError, match="posterior.terms"):
        bands.Posterior(T.NAMES[:-1], np.eye(len(T.NAMES) - 1))
    with pytest.raises(InputError, match="symmetric"):
        bands.Posterior(T.NAMES, np.triu(np.ones((len(T.NAMES),) * 2)))
    with pytest.raises(InputError, match="positive semi-definite"):
        bands.Posterior(T.NAMES, -np.eye(len(T.NAMES)))
    f = tmp_path / "rig.toml"
    f.write_text('[identification.posterior]\nterms = ["inertia_xx"]\ncovariance = [[1.0]]\n')
    with pytest.raises(InputError, match=r"rig.toml: identification.posterior.terms"):
        rigfile.read_posterior(f)
    f.write_text('[identification.posterior]\nterms = []\ncovariance = "x"\n')
    with pytest.raises(InputError, match=r"identification.posterior"):
        rigfile.read_posterior(f)
    f.write_text("[identification]\n")
    assert rigfile.read_posterior(f) is None


def test_the_calibration_factor_is_the_spread_ratio_of_a_log_wider_than_its_ensemble():
    """Replays x_k = s_k g(t) and a log drawn with 2.5 times their spread: to first order the
    factor that puts 90 % of the log inside the band is 2.5 (sampling: 32 draws per row, 4 000
    rows; a few %); a log of the ensemble's own spread needs the floor, 1; a log far outside, the cap."""
    rng = np.random.default_rng(11)
    g = np.linspace(0.1, 1.0, 2_000)[:, None] * np.ones((1, 2))
    logged = [2.5 * rng.normal(size=g.shape) * g for _ in range(2)]
    replays = [[rng.normal(size=g.shape) * g for _ in range(bands.DRAWS)] for _ in range(2)]
    assert bands.calibration_scale(logged, replays) == pytest.approx(2.5, rel=0.06)
    same = [rng.normal(size=g.shape) * g for _ in range(2)]
    assert bands.calibration_scale(same, replays) == pytest.approx(1.0, abs=0.06)
    assert bands.calibration_scale([1e3 * g, 1e3 * g], replays) == bands.MAX_SCALE
    with pytest.raises(InputError, match="replays"):
        bands.calibration_scale(logged, replays[:1])
    with pytest.raises(InputError, match="replays"):
        bands.calibration_scale(logged, [[r[:10] for r in replays[0]], replays[1]])


def test_the_draws_spread_scales_with_the_band_factor():
    """The draws' departures from the mode in the fitted coordinates scale with `band_scale`
    (one seed, so the same standard normals), on the terms the bounds do not clip."""
    prior = fit.handbook_prior()
    post = _posterior(1e-8)
    z0 = T.to_z(T.to_vector(prior.base))
    one = np.array([T.to_z(T.to_vector(d)) for d in bands.draws(prior.base, post, prior, n=4, seed=1)]) - z0
    three = np.array([T.to_z(T.to_vector(d)) for d in bands.draws(
        prior.base, dataclasses.replace(post, band_scale=3.0), prior, n=4, seed=1)]) - z0
    sd = np.sqrt(np.diag(post.covariance))
    low, high = T.bounds_z()
    free = (z0 - low > 20 * sd) & (high - z0 > 20 * sd)  # never clipped by the bounds at 3x
    assert free.sum() >= 15
    np.testing.assert_allclose(three[:, free], 3.0 * one[:, free], rtol=1e-6, atol=1e-12)
    with pytest.raises(InputError, match="band_scale"):
        bands.Posterior(T.NAMES, post.covariance, band_scale=0.5)


def test_a_posterior_recorded_before_the_body_dampers_reads_with_them_held(tmp_path):
    """A rig file whose posterior lists the terms of its day (no body dampers) reads on today's
    terms: the recorded block unchanged, the missing terms with no variance (draws hold them)."""
    old = [n for n in T.NAMES if not n.startswith("body_damping_")]
    rng = np.random.default_rng(2)
    a = rng.normal(size=(len(old), len(old)))
    cov = 1e-4 * a @ a.T
    f = tmp_path / "rig.toml"
    from quad3dof.core import tomlfile

    f.write_text(tomlfile.dumps({"identification": {"posterior": {"terms": old, "covariance": cov.tolist()}}}))
    post = rigfile.read_posterior(f)
    idx = [T.INDEX[n] for n in old]
    np.testing.assert_array_equal(post.covariance[np.ix_(idx, idx)], cov)
    body = [T.INDEX[f"body_damping_{a}"] for a in "xyz"]
    assert not post.covariance[body].any() and not post.covariance[:, body].any()


@needs_shared
@pytest.mark.slow  # 33 closed-loop re-runs of a 30 s log (about 10 s)
def test_a_closed_loop_rerun_gets_a_band_from_the_posteriors_twins(capsys, tmp_path):
    """`compare --closed-loop-bands`: with the shipped rig and a posterior of a tenth of the prior's
    sds, the re-run of pitch_LQR1 gets `band_coverage_90` on its free axis; a posterior of no spread
    draws the twin itself 32 times, whose band is its own re-run and holds no logged sample (the
    twin misses the log everywhere by more than round-off)."""
    from quad3dof.cli import main
    from quad3dof.core import tomlfile
    from quad3dof.identification import compare, manifest
    from quad3dof.twin import calibration, variants

    doc = tomlfile.read(variants.IDENTIFIED_PATH, "rig file")
    sd = 0.1 * np.array([t.prior_sd for t in T.TERMS])
    doc["identification"]["posterior"] = {"terms": list(T.NAMES), "covariance": np.diag(sd ** 2).tolist()}
    rig = tmp_path / "rig.toml"
    rig.write_text(tomlfile.dumps(doc))
    m = str(SHARED / "rig-data" / "manifest.toml")
    assert main(["compare", "--manifest", m, "--kind", "closed-loop", "--match", "*pitch_LQR1*",
                 "--closed-loop-bands", "--params", str(rig), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (entry,) = out["closed_loop"]
    assert set(entry["band_coverage_90"]) == {"pitch"} and 0.0 < entry["band_coverage_90"]["pitch"] <= 1.0
    logs = manifest.read_all(m, kind="closed-loop", pattern="*pitch_LQR1*")
    none = bands.Posterior(T.NAMES, np.zeros((len(T.NAMES),) * 2))
    (band,), (cover,) = compare.closed_loop_bands(logs, calibration.load(variants.IDENTIFIED_PATH), none)
    assert cover == {"pitch": 0.0}
    assert np.array_equal(band[0], band[1], equal_nan=True)  # every draw the twin: a band of no width
