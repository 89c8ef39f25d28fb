"""The reduced (Gamma) model's compiled simulation against its numpy reference, on the real
rig's windows and the sample logs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quad3dof.identification import fastsim, logs, manifest, windows
from quad3dof.identification import reduced as im
from quad3dof.twin import linear

from support import SHARED, needs_shared, rig, rounding_tolerance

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


#: the compared rows: those before a trajectory's condition (`_growth`) passes this; past it a
#: replay is chaotic (a diverging, tumbling set in its clamps), its last bits decide its course
#: and no two implementations can agree on it
CONDITION_LIMIT = 1e6


def _growth(im, batch, P, c, ref):
    """(B, L, N): how many times a small change of each window's initial state has grown by each
    row, relative to the compared quantity's scale (running maximum): the simulation's
    condition, which multiplies every step's rounding (an unstable rig's grows with time)."""
    delta = 1e-9  # small enough to stay linear up to CONDITION_LIMIT (a change of 1e-3)
    mask = np.hstack([np.ones((len(batch.n), 3)), batch.free])  # locked rates stay 0
    dx = delta * np.maximum(np.abs(batch.x0), 1e-3) * mask
    moved = im.simulate_reference(dataclasses.replace(batch, x0=batch.x0 + dx), P, c)
    scale = _scale(ref, batch)
    start = (dx[None, :, None, :] / scale).max(axis=-1)
    return np.maximum.accumulate((np.abs(moved - ref) / scale).max(axis=-1) / start, axis=2)


def _scale(ref, batch):
    """(B, L, 1, 6): each compared component's largest magnitude over its window (at least 1e-3)."""
    out = np.ones(ref.shape[:2] + (1, 6))
    for i, n in enumerate(batch.n):
        out[:, i] = np.maximum(np.abs(ref[:, i, :n]).max(axis=1, keepdims=True), 1e-3)
    return out


def _assert_equal_to_rounding(im, batch, P, c, got, ref) -> tuple[float, float]:
    """Within each window (what the fit reads), up to where its condition passes CONDITION_LIMIT,
    `got` equals `ref` to their rounding: each RK4 step's last bits (numpy's SIMD tanh/tan/exp
    against libm's, numba's FMA contraction) carried to the row and grown by the condition.
    Returns the fraction of window rows compared."""
    growth, scale = _growth(im, batch, P, c, ref), _scale(ref, batch)
    err = (np.abs(got - ref) / scale).max(axis=-1)
    rows = np.arange(ref.shape[2])
    tol = rounding_tolerance(1, 1.0) * (rows + 1) * im.SUBSTEPS * np.maximum(growth, 1.0)  # (k + 1) row's steps
    inside = (rows < batch.n[None, :, None]) & (growth <= CONDITION_LIMIT)
    bad = inside & ~(err <= tol)
    assert not bad.any(), [(batch.logs[i].source, s, k, err[s, i, k], tol[s, i, k]) for s, i, k in np.argwhere(bad)[:5]]
    windows = rows < batch.n[None, :, None]
    return float(inside.sum() / np.broadcast_to(windows, inside.shape).sum())


def test_compiled_simulation_matches_the_numpy_reference():
    im, batch, P = _simulation_case()
    c = im.mjcf_constants()
    ref = im.simulate_reference(batch, P, c)
    got = im.simulate(batch, P, c, parallel=False)
    assert got.shape == ref.shape
    compared = _assert_equal_to_rounding(im, batch, P, c, got, ref)
    assert compared > 0.8, compared  # all but the chaotic tails of the diverging sets
    clamped = [np.abs(ref[-1, i, :n, 1]).max() >= im.PITCH_CLAMP or np.abs(ref[-1, i, :n, 3:]).max() >= im.RATE_CLAMP
               for i, n in enumerate(batch.n)]
    assert sum(clamped) >= len(batch.n) // 2  # the diverging set does run into the clamps
    # no lag anywhere: the other branch
    P0 = dict(P, tau_motor=np.zeros(len(P["tau_motor"])))
    ref0, got0 = im.simulate_reference(batch, P0, c), im.simulate(batch, P0, c)
    assert _assert_equal_to_rounding(im, batch, P0, c, got0, ref0) > 0.8


def test_compiled_simulation_threads_and_windows_do_not_change_the_numbers():
    im, batch, P = _simulation_case()
    c = im.mjcf_constants()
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
    c = im.mjcf_constants()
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


def test_the_reduced_models_constants_are_the_mjcfs():
    """b, d and d_cg come from models/quad3dof.xml (read here with the XML parser, not MuJoCo):
    the reduced model has no numbers of its own."""
    import xml.etree.ElementTree as ET

    from support import REPO

    root = ET.parse(REPO / "models" / "quad3dof.xml").getroot()
    numeric = {n.get("name"): float(n.get("data").split()[0]) for n in root.iter("numeric")}
    rotor_xy = [np.array(s.get("pos").split(), dtype=float)[:2] for s in root.iter("site")
                if (s.get("name") or "").startswith("rotor")]
    c = im.mjcf_constants()
    assert (c.b, c.d) == (numeric["thrust_factor_b"], numeric["drag_factor_d"])
    assert rotor_xy and all(np.hypot(*xy) == pytest.approx(c.d_cg, rel=1e-12) for xy in rotor_xy)
    with pytest.raises(ValueError, match="d_cg: expected a positive number"):
        im.Constants(1.0, 1.0, 0.0)
