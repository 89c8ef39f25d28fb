"""Controller designs: the design model of a rig and the design functions the registry names.

A `DesignModel` is the linear model a design starts from: a Gamma set (the variant's own,
`model`, or the paper's Table 10, `paper`), the per-channel (rate, angle) models with unit
input gain, and the map from acceleration commands to torques.  `design(...)` returns the
controller that runs and a report (gains, poles, sampled-loop spectral radius, margins).

Presets: `paper` uses the published numbers as printed (Table 8 with R = 1,
R_d = 1.2764 for LQIR-DG, its Q for LQR/LQIR, Table 12 for PID; the rig files' ADRC
bandwidths; the rig's command limits of 12 and 18 rad/s^2) and runs the continuous
design's gains in the sampled loop, as the authors did.  `twin` holds weights chosen on
the twin at 50 Hz and designs for the sampled loop at the configured rate.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import scipy.linalg

from quad3dof.control import authors, game, lqr
from quad3dof.control.adrc import Adrc, AdrcGains
from quad3dof.control.base import CHANNELS, ChannelModel, Controller, acceleration_to_torque, channel_models
from quad3dof.control.dobc import Dobc, DobcGains
from quad3dof.control.feedback import MimoFeedback, StateFeedback
from quad3dof.control import registry
from quad3dof.control.pid import Pid, PidGains
from quad3dof.control.registry import GAMMA_SOURCES, INPUT_UNITS, PRESETS
from quad3dof.twin import variants
from quad3dof.core.errors import InputError
from quad3dof.twin.gamma import TABLE10, Gamma
from quad3dof.twin.linear import hover_physics, rig_gamma
from quad3dof.twin.model import Rig, build
from quad3dof.core.outputs import json_ready


class InfeasibleWeights(InputError):
    """Weights whose game has no saddle point (or no stabilizing sampled design): bad input at
    the CLI, a refused candidate for the tuner."""


# Table 8 (R = 1), listed (angle, rate, int angle, int rate); the 3-state reading takes
# (entry 2, entry 1, entry 3) on (rate, angle, integral) (conventions.md).
TABLE8 = {"roll": (0.02, 65.96, 83.04, 0.0), "pitch": (435.01, 262.60, 262.60, 0.0), "yaw": (4e-4, 0.0, 0.133, 0.0)}
TABLE8_RD = 1.2764
# The authors' solver weights at the data commit (rig-data manifest, lqir-dg runs):
# log10 of Q roll (4), Q pitch (4), R_d; yaw from the 3-DoF files' Table 8 entries.
AUTHORS_WEIGHTS_LOG10 = (2.6085, 1.8193, 1.9193, -5.631, 1.7385, 2.6193, 2.6193, -5.631, 0.106)


def table8_3state(axis: str) -> tuple[float, float, float]:
    """Table 8's weights on (rate, angle, integral)."""
    q = TABLE8[axis]
    return (q[1], q[0], q[2])


@dataclasses.dataclass(frozen=True)
class StateWeights:
    """Per-channel weights on the design state, R and (for the game) R_d."""

    roll: tuple[float, ...]
    pitch: tuple[float, ...]
    yaw: tuple[float, ...]
    r: float = 1.0
    r_d: float | None = None

    def __post_init__(self) -> None:
        for axis in CHANNELS:
            q = getattr(self, axis)
            if (not isinstance(q, (tuple, list)) or len(q) not in (2, 3)
                    or not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 for v in q)):
                raise InputError(f"weights.{axis}", "2 or 3 finite state weights >= 0 (Q must be positive "
                                 "semi-definite)", q)
        if not (isinstance(self.r, (int, float)) and math.isfinite(self.r) and self.r > 0):
            raise InputError("weights.r", "a finite input weight R > 0", self.r)
        if self.r_d is not None and not (isinstance(self.r_d, (int, float)) and math.isfinite(self.r_d)
                                         and self.r_d > 0):
            raise InputError("weights.r_d", "a finite disturbance weight R_d > 0 (the game refuses R_d <= R)",
                             self.r_d)


TWIN = {
    # LQR has no integral action: stiff angle weights keep its steady offsets (gravity at
    # +-20 deg, the added mass) at a few degrees instead of 10-20 deg.
    "lqr": StateWeights((10.0, 5000.0), (10.0, 5000.0), (1.0, 40.0)),
    "lqir": StateWeights((1.0, 200.0, 200.0), (1.0, 200.0, 200.0), (1.0, 40.0, 10.0)),
    "lqir-dg": StateWeights((1.0, 200.0, 200.0), (1.0, 200.0, 200.0), (1.0, 40.0, 10.0), r_d=2.0),
    "pid": PidGains(kp=(40.0, 40.0, 6.0), ki=(20.0, 20.0, 1.0), kd=(12.0, 12.0, 5.0), tau_d_s=0.02),
    "adrc": AdrcGains(omega_c=(4.0, 4.0, 2.0), omega_o=(20.0, 20.0, 10.0)),
    "dobc": DobcGains(PidGains(kp=(18.0, 22.0, 6.0), ki=(6.0, 15.0, 1.0), kd=(9.0, 16.0, 5.0)), omega_q=10.0),
}
# Paper preset.  Yaw: the paper gives no PID yaw gains; the twin's yaw gains are used.
# ADRC: the rig's b0 = 1, omega_c = 5, omega_o = 50 rad/s (manifest), here on radians.
def _table8_weights(n: int, r_d: float | None = None) -> StateWeights:
    """Table 8's weights on the first n of (rate, angle, integral), per channel."""
    roll, pitch, yaw = (table8_3state(a)[:n] for a in CHANNELS)
    return StateWeights(roll, pitch, yaw, r_d=r_d)


PAPER = {
    "lqr": _table8_weights(2),
    "lqir": _table8_weights(3),
    "lqir-dg": _table8_weights(3, r_d=TABLE8_RD),
    "pid": PidGains(kp=(18.0, 22.0, 6.0), ki=(6.0, 15.0, 1.0), kd=(9.0, 16.0, 5.0), tau_d_s=0.02, u_max=12.0),
    "adrc": AdrcGains(omega_c=(5.0, 5.0, 5.0), omega_o=(50.0, 50.0, 50.0), u_max=12.0),
    "dobc": DobcGains(PidGains(kp=(18.0, 22.0, 6.0), ki=(6.0, 15.0, 1.0), kd=(9.0, 16.0, 5.0), u_max=12.0)),
}
PAPER_U_MAX = {"lqr": 18.0, "lqir": 18.0, "lqir-dg": 12.0, "lqir-dg-authors": 12.0}


@dataclasses.dataclass(frozen=True)
class DesignModel:
    """The linear model behind a design.

    Attributes:
        gamma: the Gamma set.
        channels: (roll, pitch, yaw) models with unit input gain.
        source: "model" (the variant's own) or "paper" (Table 10).
    """

    gamma: Gamma
    channels: tuple[ChannelModel, ChannelModel, ChannelModel]
    source: str

    @property
    def to_torque(self) -> np.ndarray:
        """(3, 3) acceleration -> torque map (conventions.md)."""
        return acceleration_to_torque(self.gamma)


def design_model(rig: Rig, gammas: str | DesignModel = "model") -> DesignModel:
    """The design model of a rig: "model" (the variant's own Gamma, pendulum and damping;
    locked-axis variants use the same rig with all axes free), "paper" (Table 10), or a
    DesignModel the caller made (e.g. from an identified parameter file) passed through.
    """
    if isinstance(gammas, DesignModel):
        return gammas
    if gammas not in GAMMA_SOURCES:
        raise InputError("gammas", f"one of {', '.join(GAMMA_SOURCES)} or an identified parameter file", gammas)
    if gammas == "paper":
        return DesignModel(TABLE10, channel_models(TABLE10), "paper")
    full = rig if len(rig.free) == 3 else build(rig.variant if rig.variant in variants.FULL else "nominal")
    hp = hover_physics(full)
    g = rig_gamma(full)
    return DesignModel(g, channel_models(g, hp.mgh_nm, hp.damping), "model")


def check_rate(rig: Rig, rate_hz: float) -> int:
    """`registry.check_rate` on the rig's physics timestep."""
    return registry.check_rate(rig.timestep_s, rate_hz)


@dataclasses.dataclass(frozen=True)
class Design:
    """A designed controller and what it was designed from.

    Attributes:
        controller: the controller that runs.
        report: JSON-ready description (per channel: K, K_d, K_sampled, poles,
            spectral_radius; plus the settings).
        stable: the sampled loop (of the running gains on the design model) is stable.
        loops: per channel of a state-feedback design, the continuous loop (axis, A (n, n),
            B (n, 1), K (1, n)) that `margins` reads; empty for the other designs.
    """

    controller: Controller
    report: dict
    stable: bool
    loops: tuple[tuple[str, np.ndarray, np.ndarray, np.ndarray], ...] = ()


@dataclasses.dataclass(frozen=True)
class Margins:
    """Gain and phase margins of one channel's loop broken at the plant input,
    L(s) = K (sI - A)^-1 B (python-control's `margin`).

    Attributes:
        gain_margin: the gain margin [-], None where the phase never crosses -180 deg.
        phase_margin_deg: the phase margin [deg], None where the gain never crosses 1.
    """

    gain_margin: float | None
    phase_margin_deg: float | None


def _channel_input(ch: ChannelModel, gain: float) -> ChannelModel:
    return ChannelModel(a=ch.a, b=ch.b * gain)


def margins(d: Design) -> dict[str, Margins]:
    """Each state-feedback channel's margins (axis -> Margins; empty for the other designs).

    python-control is imported here: margins are a design review's figure (`quad3dof gains`),
    not a run's.
    """
    import control as ct  # python-control (never this project's folder: see tests/test_packaging.py)

    out = {}
    for axis, a, b, k in d.loops:
        gm, pm, _, _ = ct.margin(ct.ss(a, b, np.atleast_2d(k), 0))
        out[axis] = Margins(None if not math.isfinite(gm) else float(gm), None if not math.isfinite(pm) else float(pm))
    return out


def _rho(ad, bd, k) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(ad - bd @ np.atleast_2d(k)))))


def _state_feedback(name: str, w: StateWeights, dm: DesignModel, period_s: float, sampled: bool,
                    units: str, u_max: float | None) -> Design:
    rows: list[np.ndarray] = []
    report: dict[str, Any] = {}
    loops = []
    stable = True
    input_gain = {"roll": dm.gamma.G3, "pitch": dm.gamma.G8, "yaw": dm.gamma.G11}
    for axis, ch in zip(CHANNELS, dm.channels):
        q = getattr(w, axis)
        ch_u = _channel_input(ch, input_gain[axis]) if units == "torque" else ch
        integral = name != "lqr"
        if integral:
            a, b = lqr.augmented_continuous(ch_u)
            ad, bd = lqr.augmented_discrete(ch_u, period_s)
        else:
            a, b = ch_u.a, ch_u.b
            ad, bd = lqr.discrete(ch_u, period_s)
        entry: dict[str, Any] = {}
        if name == "lqir-dg":
            cont = game.lqir_dg(a, b, q, w.r, w.r_d)
            k, poles = cont.K, cont.poles
            entry.update(K_d=cont.K_d.ravel().tolist(), saddle_margin=cont.saddle_margin)
            try:
                disc = game.dlqir_dg(ad, bd, q, w.r, w.r_d)
                k_s = disc.K
                entry.update(K_d_sampled=disc.K_d.ravel().tolist(), saddle_margin_sampled=disc.saddle_margin)
            except game.InfeasibleGame as exc:
                k_s = None
                entry["sampled_design_refused"] = str(exc)
        else:
            k, _, poles = (lqr.lqir if integral else lqr.lqr)(ch_u, q, w.r)
            k_s = (lqr.dlqir(ch_u, q, w.r, period_s) if integral else lqr.dlqr(ch_u, q, w.r, period_s))[0]
        running = k_s if (sampled and k_s is not None) else k
        rho = _rho(ad, bd, running)
        stable &= rho < 1.0
        entry.update(K=np.ravel(k).tolist(), K_sampled=None if k_s is None else np.ravel(k_s).tolist(),
                     poles=[[float(p.real), float(p.imag)] for p in np.asarray(poles)],
                     spectral_radius=_rho(ad, bd, k), spectral_radius_running=rho,
                     weights=list(q))
        loops.append((axis, a, b, np.atleast_2d(k)))
        report[axis] = entry
        gains = np.ravel(running)
        rows.append(gains if integral else np.concatenate([gains, [0.0]]))
    to_torque = np.eye(3) if units == "torque" else dm.to_torque
    gains = np.array(rows)
    report.update(state_order=["rate", "angle_error", "integral_angle_error"][: 3 if name != "lqr" else 2],
                  r=w.r, r_d=w.r_d, input_units=units)
    return Design(StateFeedback(gains, to_torque, period_s, u_max), report, stable, tuple(loops))


def _authors(dm: DesignModel, period_s: float, u_max: float | None, pendulum: bool) -> Design:
    """The authors' computation on their double integrator: it reproduces the gains stored in
    the rig files, so both presets give those gains (with the pendulum term of the twin's
    model, pendulum=True, the 15 s horizon gives gains that put the twin on its stops)."""
    lw = np.array(AUTHORS_WEIGHTS_LOG10)
    r_d = 10.0 ** lw[8]
    rows: list[np.ndarray] = []
    report: dict[str, Any] = {}
    qs = {"roll": 10.0 ** lw[0:4], "pitch": 10.0 ** lw[4:8], "yaw": np.array(TABLE8["yaw"][:3] + (0.976,))}
    for axis, ch in zip(CHANNELS, dm.channels):
        a, b = authors.double_integrator_4state(float(ch.a[0, 1]) if pendulum else 0.0)
        d = authors.nash_rde(a, b, qs[axis], 1.0, r_d)
        rows.append(authors.to_state_feedback(d.K))
        report[axis] = {"K": d.K.ravel().tolist(), "K_d": d.K_d.ravel().tolist(), "weights": qs[axis].tolist()}
    report.update(state_order=["e", "e_dot", "int_e", "int_e_dot"], r=1.0, r_d=r_d, horizon_s=authors.AUTHORS_HORIZON_S)
    gains = np.array(rows)
    # stability of the running gains in each sampled channel.  int(rate) = angle - angle(0)
    # is not an independent state (the 4-state form is not stabilizable: a marginal mode at
    # z = 1 that no gain moves), so its gain is folded into the angle gain.
    stable = True
    for i, (axis, ch) in enumerate(zip(CHANNELS, dm.channels)):
        ad, bd = lqr.augmented_discrete(ch, period_s)
        k3 = gains[i, :3] + np.array([0.0, gains[i, 3], 0.0])
        rho = _rho(ad, bd, k3)
        report[axis]["spectral_radius_running"] = rho
        stable &= rho < 1.0
    return Design(StateFeedback(gains, dm.to_torque, period_s, u_max), report, stable)


def mimo_model(dm: DesignModel) -> tuple[np.ndarray, np.ndarray]:
    """The coupled model on (p, phi, z_phi, q, theta, z_theta, r, psi, z_psi), torque inputs.

    Rate rows: the inverse inertia (G3, G4, G8, G11) times the torques and the pendulum
    and damping terms of each channel model mapped back to torques, so that roll and yaw
    couple through G4 exactly as in eq. (18).
    """
    ginv = dm.gamma.input_matrix
    inv_diag = np.array([dm.gamma.G3, dm.gamma.G8, dm.gamma.G11])
    a = np.zeros((9, 9))
    b = np.zeros((9, 3))
    for i, ch in enumerate(dm.channels):
        # channel terms are per unit of the channel's own inverse inertia: back to torques
        damp_t, grav_t = ch.a[0, 0] / inv_diag[i], ch.a[0, 1] / inv_diag[i]
        for j in range(3):
            a[3 * j, 3 * i] += ginv[j, i] * damp_t
            a[3 * j, 3 * i + 1] += ginv[j, i] * grav_t
        a[3 * i + 1, 3 * i] = 1.0
        a[3 * i + 2, 3 * i + 1] = 1.0
        b[3 * i] = ginv[i]
    return a, b


def _mimo(w: StateWeights, dm: DesignModel, period_s: float, sampled: bool) -> Design:
    """The coupled game.  The published weights are acceleration weights: with
    a = G u, R_u = G' R G and R_d,u = G' R_d G keep their meaning for torque inputs."""
    a, b = mimo_model(dm)
    q = scipy.linalg.block_diag(*(np.diag(getattr(w, axis)) for axis in CHANNELS))
    ginv = dm.gamma.input_matrix
    r_u = ginv.T @ (w.r * np.eye(3)) @ ginv
    if w.r_d is None:  # the per-channel game refuses it too (R_d must be positive definite)
        raise ValueError("R_d must be positive definite, got None (the game needs a disturbance weight)")
    rd_u = ginv.T @ (w.r_d * np.eye(3)) @ ginv
    cont = game.lqir_dg(a, b, q, r_u, rd_u)
    big = np.zeros((12, 12))
    big[:9, :9], big[:9, 9:] = a, b
    ex = scipy.linalg.expm(big * period_s)
    ad, bd = ex[:9, :9], ex[:9, 9:]
    for i in range(3):  # integrators as implemented: z[k+1] = z[k] + T e[k]
        ad[3 * i + 2] = 0.0
        ad[3 * i + 2, 3 * i + 1] = period_s
        ad[3 * i + 2, 3 * i + 2] = 1.0
        bd[3 * i + 2] = 0.0
    disc = game.dlqir_dg(ad, bd, q, r_u, rd_u)
    running = disc.K if sampled else cont.K
    rho = _rho(ad, bd, running)
    # the per-channel design of the same weights, in torques, for comparison
    per = _state_feedback("lqir-dg", w, dm, period_s, sampled, "acceleration", None)
    k_per = np.zeros((3, 9))
    assert isinstance(per.controller, StateFeedback)  # what _state_feedback designs
    for i in range(3):
        k_per[:, 3 * i:3 * i + 3] = dm.to_torque[:, [i]] @ per.controller.gains[[i], :3]
    report = {"K": cont.K.tolist(), "K_d": cont.K_d.tolist(), "K_sampled": disc.K.tolist(),
              "poles": [[float(p.real), float(p.imag)] for p in cont.poles], "spectral_radius": _rho(ad, bd, cont.K),
              "spectral_radius_running": rho, "saddle_margin": cont.saddle_margin,
              "state_order": ["p", "phi", "z_phi", "q", "theta", "z_theta", "r", "psi", "z_psi"],
              "max_relative_difference_from_per_channel": float(np.abs(running - k_per).max() / np.abs(k_per).max()),
              "r": w.r, "r_d": w.r_d, "input_units": "torque (acceleration weights mapped by G)"}
    return Design(MimoFeedback(running, period_s), report, rho < 1.0)


def _linear_check(ctl: Controller, dm: DesignModel, period_s: float) -> float:
    """Spectral radius of a black-box controller on the linear sampled channels, estimated
    from the decay of a small initial angle over 40 s (envelope ratio per tick)."""
    ads = [lqr.discrete(ch, period_s) for ch in dm.channels]
    x = np.zeros((3, 2))
    x[:, 1] = 1e-3
    ctl.reset()
    n = int(round(40.0 / period_s))
    inv = np.linalg.inv(dm.to_torque)
    norms = np.empty(n)
    for k in range(n):
        y = np.concatenate([x[:, 1], x[:, 0]])
        acc = inv @ ctl.step(y, np.zeros(3))
        for i, (ad, bd) in enumerate(ads):
            x[i] = ad @ x[i] + bd[:, 0] * acc[i]
        norms[k] = np.abs(x).max()
        if not np.isfinite(norms[k]) or norms[k] > 1e6:
            return float("inf")
        if norms[k] < 1e-15:  # decayed to nothing: estimate from what it took
            n = k + 1
            break
    m = n // 2
    return float((norms[n - 1] / norms[m]) ** (1.0 / max(1, n - 1 - m)))


@dataclasses.dataclass(frozen=True)
class DesignOptions:
    """What a design function needs besides the model, the period and the preset.

    Attributes:
        r_d: override of the game's R_d (LQIR-DG only; None: the preset's).
        units: read the weights as "acceleration" (the authors' reading) or "torque" weights.
        weights: weights or gains replacing the preset's (StateWeights, PidGains, AdrcGains or
            DobcGains, e.g. from a tuned gains file); designed like the `twin` preset.
        free: the axes the rig leaves free (the DOBC observes only those).
    """

    r_d: float | None = None
    units: str = "acceleration"
    weights: object = None
    free: tuple[str, ...] = ("roll", "pitch", "yaw")


def _table(preset: str, options: DesignOptions, name: str) -> dict:
    table = dict(PAPER if preset == "paper" else TWIN)
    if options.weights is not None:
        table[name] = options.weights
        if name == "lqir-dg-mimo":
            table["lqir-dg"] = options.weights
    return table


def _with_rd(w: StateWeights, options: DesignOptions) -> StateWeights:
    return w if options.r_d is None else dataclasses.replace(w, r_d=float(options.r_d))


def state_feedback(name: str, dm: DesignModel, period_s: float, preset: str, options: DesignOptions) -> Design:
    """LQR, LQIR and LQIR-DG per channel (the registry's design function for them)."""
    w = _with_rd(_table(preset, options, name)[name], options)
    return _state_feedback(name, w, dm, period_s, sampled=preset == "twin" or options.weights is not None,
                           units=options.units, u_max=PAPER_U_MAX.get(name) if preset == "paper" else None)


def mimo(name: str, dm: DesignModel, period_s: float, preset: str, options: DesignOptions) -> Design:
    """The coupled 9-state LQIR-DG (weights of `lqir-dg`)."""
    w = _with_rd(_table(preset, options, name)["lqir-dg"], options)
    return _mimo(w, dm, period_s, sampled=preset == "twin")


def authors_nash(name: str, dm: DesignModel, period_s: float, preset: str, options: DesignOptions) -> Design:
    """The authors' Nash Riccati ODEs (the rig files' weights under both presets)."""
    del name
    return _authors(dm, period_s, PAPER_U_MAX["lqir-dg-authors"] if preset == "paper" else None, pendulum=False)


def observer_loop(name: str, dm: DesignModel, period_s: float, preset: str, options: DesignOptions) -> Design:
    """PID, ADRC and DOBC: gains as given, their sampled loop checked on the linear channels."""
    g = _table(preset, options, name)[name]
    if name == "dobc":
        roll, pitch, yaw = (a in options.free for a in CHANNELS)
        ctl: Pid | Adrc | Dobc = Dobc(g, dm.to_torque, period_s, observed=(roll, pitch, yaw))
    else:
        ctl = {"pid": Pid, "adrc": Adrc}[name](g, dm.to_torque, period_s)
    rho = _linear_check(ctl, dm, period_s)
    return Design(ctl, {"gains": dataclasses.asdict(g), "spectral_radius_running": rho}, rho < 1.0)


def design(name: str, rig: Rig, rate_hz: float, preset: str = "twin", gammas: str | DesignModel = "model",
           r_d: float | None = None, units: str = "acceleration", weights=None) -> Design:
    """Design the named controller (the registry's design function for it).

    Args:
        name: a registered controller (`control.registry.NAMES`).
        rig: the variant it will run on (its design model, unless gammas says otherwise).
        rate_hz: controller rate [Hz].
        preset: "twin" or "paper".
        gammas: "model", "paper" or a DesignModel (e.g. from an identified parameter file).
        r_d: override of the game's R_d (LQIR-DG only).
        units: read the weights as acceleration (the authors' reading) or torque weights.
        weights: weights or gains replacing the preset's (see DesignOptions).

    Raises:
        InputError: unknown name ("controller"), preset, gammas or units, a bad rate_hz or r_d;
            InfeasibleWeights for weights whose game has no saddle point.
    """
    entry = registry.get(name)
    if preset not in PRESETS:
        raise InputError("preset", f"one of {', '.join(PRESETS)}", preset)
    if units not in INPUT_UNITS:
        raise InputError("units", f"one of {', '.join(INPUT_UNITS)}", units)
    registry.check_design_rate(rate_hz)
    if r_d is not None and name not in ("lqir-dg", "lqir-dg-mimo"):
        raise InputError("r_d", "only with the controller lqir-dg or lqir-dg-mimo", r_d)
    if r_d is not None and not (isinstance(r_d, (int, float)) and math.isfinite(r_d) and r_d > 0):
        raise InputError("r_d", "a finite disturbance weight R_d > R (R = 1)", r_d)
    dm = design_model(rig, gammas)
    try:
        d = entry.design_function()(name, dm, 1.0 / rate_hz, preset, DesignOptions(r_d, units, weights, rig.free))
    except game.InfeasibleGame as exc:
        raise InfeasibleWeights("r_d" if r_d is not None else f"{name} {preset} weights", "a feasible game",
                                str(exc)) from None
    d.report.update(controller=name, preset=preset, gammas=dm.source, rate_hz=rate_hz, stable=d.stable)
    return dataclasses.replace(d, report=json_ready(d.report))


def make(name: str, rig: Rig, rate_hz: float, gammas: str | DesignModel = "model", preset: str = "twin") -> Controller:
    """The controller of `design` (for callers that need only the controller)."""
    return design(name, rig, rate_hz, preset=preset, gammas=gammas).controller
