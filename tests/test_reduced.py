"""The reduced (Gamma) model's compiled simulation against its numpy reference, on the real
rig's windows and the sample logs."""

from __future__ import annotations

import dataclasses

import numpy as np

from quad3dof.identification import fastsim, logs, manifest, windows
from quad3dof.identification import reduced as im
from quad3dof.twin import linear

from support import SHARED, needs_shared, rig

pytestmark = needs_shared

SAMPLE = SHARED / "logs" / "sample"
RIG = SHARED / "rig-data"
FREE = {"I_roll": ("roll",), "I_pitch": ("pitch",), "I_yaw": ("yaw",), "II_roll_pitch": ("roll", "pitch"),
        "III_all": ("roll", "pitch", "yaw")}


def _simulation_case():
    """Real open-loop rig logs (Euler rates, single- and multi-axis) and the sample CSVs (body
    rates, another row spacing), with parameter sets around the handbook Gamma, all extras on:
    a motor lag batch with one set at tau = 0, and one diverging set (clamps engaged)."""
    rig_logs = [lg for lg in manifest.read_all(RIG / "manifest.toml", kind="open-loop") if lg.omega_rpm is not None]
    wins = [w for w in map(windows.select, rig_logs) if w is not None]
    samples = [logs.read_csv(SAMPLE / f"{n}.csv", free=f) for n, f in FREE.items()]
    lgs = [dataclasses.replace(w.log, window=(w.start, w.stop)) for w in wins] + samples
    batch = im.Batch.pack(lgs)
    base = im.default_values(linear.rig_gamma(rig("handbook")))  # the MJCF, not the shipped rig file
    rng = np.random.default_rng(20261215)
    nb = 6
    P = {k: np.full(nb, v) for k, v in base.items()}
    for k in ("G1", "G2", "G3", "G4", "G5", "G6", "G7", "G8", "G9", "G10", "G11"):
        P[k] = P[k] * rng.uniform(0.7, 1.3, nb)
    P.update(k_roll=rng.uniform(-5, 5, nb), k_pitch=rng.uniform(-5, 5, nb), c_roll=rng.uniform(0, 1, nb),
             c_pitch=rng.uniform(0, 1, nb), c_yaw=rng.uniform(0, 1, nb), f_roll=rng.uniform(0, 2, nb),
             f_pitch=rng.uniform(0, 2, nb), f_yaw=rng.uniform(0, 2, nb), tau_motor=rng.uniform(0.005, 0.05, nb),
             o_roll=rng.uniform(-1, 1, nb), o_pitch=rng.uniform(-1, 1, nb))
    P["tau_motor"][0] = 0.0  # no lag for this one, in a batch with lag
    for k in ("G3", "G8", "G11"):  # the last one diverges
        P[k][-1] *= 20.0
    P["k_roll"][-1], P["k_pitch"][-1] = 40.0, 40.0
    assert set(P) == set(fastsim.PARAM_NAMES)
    return im, batch, P


def test_compiled_simulation_matches_the_numpy_reference():
    im, batch, P = _simulation_case()
    c = im.Constants()
    ref = im.simulate_reference(batch, P, c)
    got = im.simulate(batch, P, c, parallel=False)
    assert got.shape == ref.shape
    worst = 0.0
    for i, n in enumerate(batch.n):
        # within each window (what the fit reads): the same to rounding.  Past it, the padded
        # rows of a diverging, tumbling replay amplify the last-bit differences of numpy's
        # SIMD tanh/tan/exp and libm's, so they are not compared.
        r, g = ref[:, i, :n], got[:, i, :n]
        scale = np.maximum(np.abs(r).max(axis=1, keepdims=True), 1e-3)
        worst = max(worst, float((np.abs(g - r) / scale).max()))
    assert worst < 1e-12
    clamped = [np.abs(ref[-1, i, :n, 1]).max() >= im.PITCH_CLAMP or np.abs(ref[-1, i, :n, 3:]).max() >= im.RATE_CLAMP
               for i, n in enumerate(batch.n)]
    assert sum(clamped) >= len(batch.n) // 2  # the diverging set does run into the clamps
    # no lag anywhere: the other branch
    P0 = dict(P, tau_motor=np.zeros(len(P["tau_motor"])))
    ref0, got0 = im.simulate_reference(batch, P0, c), im.simulate(batch, P0, c)
    for i, n in enumerate(batch.n):
        r = ref0[:, i, :n]
        assert np.abs(got0[:, i, :n] - r).max() <= 1e-12 * max(np.abs(r).max(), 1e-3)


def test_compiled_simulation_threads_and_windows_do_not_change_the_numbers():
    im, batch, P = _simulation_case()
    c = im.Constants()
    serial = im.simulate(batch, P, c, parallel=False)
    assert np.array_equal(im.simulate(batch, P, c, parallel=True), serial)
    win = im.simulate(batch, P, c, window_only=True)
    for i, n in enumerate(batch.n):
        assert np.array_equal(win[:, i, :n], serial[:, i, :n])
        assert np.all(np.isnan(win[:, i, n:]))


def test_a_parameter_of_locked_axes_only_leaves_the_replay_unchanged():
    """The fit's Jacobian skips the logs a parameter cannot move (`model.acts_on`): their
    perturbed replays are the unperturbed ones bit for bit, and the others do move."""
    im, batch, P = _simulation_case()
    c = im.Constants()
    P = {k: v[:1] for k, v in P.items()}
    base = im.simulate(batch, P, c, window_only=True)[0]
    for name in P:
        if name == "tau_motor":
            continue
        moved = im.simulate(batch, dict(P, **{name: P[name] * 1.1 + 0.1}), c, window_only=True)[0]
        changed = 0
        for i, lg in enumerate(batch.logs):
            n = batch.n[i]
            same = np.array_equal(moved[i, :n], base[i, :n])
            if not im.acts_on(name, lg.free):
                assert same, (name, lg.source)
            changed += not same
        assert changed > 0, name  # (where it acts, it may still not move a log: G11 with no yaw torque)
