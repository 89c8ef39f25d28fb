"""A compiled fixed-step model of the twin's closed loop, for the tuner's search.

The same loop as `twin.loop.simulate` with a state-feedback controller, but on the
corrected Gamma model instead of MuJoCo: the variant's Gamma (from its MuJoCo inertia),
its pendulum moments, its Coulomb joint friction (saturated linear near zero rate), the first-order motor
lag (on Omega^2 for thrust and drag, as MuJoCo's filtered thrust actuators, and on Omega for
the spin), the rotors' gyroscopic terms and the reaction torque of their spin-up,
I_r dOmega_r/dt about z_B (MuJoCo's spin servos push back on the body; the paper's model
lacks it, and at the first tick of a regulation it is as large as the drag torques), the
mixer of eq. (5-8) with the ESC clip, the
zero-order hold at the controller rate, the same AHRS noise (same seed) and the same
rotor-speed disturbances, locked axes held at their angle (their body rate held at zero, an
approximation: a locked yaw's body rate is -q tan(phi)); semi-implicit Euler at the physics step, like MuJoCo's.  It has
no stops and no ring dynamics beyond their share of the inertia at zero attitude, so its
costs track the MuJoCo twin's closely but not exactly (the tuner confirms on MuJoCo).

Compiled with numba; `cost` returns ITSE (eq. 28) plus the saturation penalty on the
depth-weighted saturation time (`twin.metrics.saturation_depth_s`).
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from quad3dof.twin import linear
from quad3dof.twin.errors import InputError
from quad3dof.twin.loop import PITCH_LIMIT_DEG, RunPlan, steps_per_tick
from quad3dof.twin.metrics import SATURATION_FULL_RPM
from quad3dof.twin.mixer import Mixer
from quad3dof.twin.model import AXES, Rig
from quad3dof.twin.schedule import rotor_disturbance_rpm
from quad3dof.twin.gamma import GAMMA_NAMES
from quad3dof.twin.units import RAD_S_PER_RPM

FRICTION_SMOOTH = 1e-3  # [rad/s], below it Coulomb friction is linear in the rate
# Reassociation and fused multiply-add, but not the no-NaN/no-Inf flags: the divergence
# check must still see a non-finite state.
FASTMATH = {"reassoc", "contract", "nsz", "arcp", "afn"}


@numba.njit(inline="always")
def _clip1(v):
    """v clipped to [-1, 1]: Coulomb friction regularized like MuJoCo's frictionloss
    constraint (linear near zero rate, saturated beyond), 2.5x cheaper than tanh."""
    return 1.0 if v > 1.0 else -1.0 if v < -1.0 else v


@dataclasses.dataclass(frozen=True)
class FastPlant:
    """What the compiled loop needs of a rig and a plan, as arrays."""

    gamma: np.ndarray  # (11,)
    mgh: np.ndarray  # (2,) [N m]
    friction: np.ndarray  # (3,) [N m]
    rotor: np.ndarray  # b, d, d_cg, I_r, tau, lo_rpm, hi_rpm, hover_rpm
    mixer: np.ndarray  # (4, 3)
    x0: np.ndarray  # (6,) phi theta psi p q r
    ref: np.ndarray  # (n, 3)
    noise: np.ndarray  # (n, 6)
    rotor_dist: np.ndarray  # (n, 4) [rpm]
    dt: float
    nstep: int
    period: float
    free: np.ndarray  # (3,) 1 for a free axis, 0 for a locked one
    limits: np.ndarray  # (2,) SATURATION_FULL_RPM [rpm], the divergence pitch [rad]

    @classmethod
    def build(cls, rig: Rig, plan: RunPlan, free: tuple[str, ...] = AXES, where: str = "the scenario") -> FastPlant:
        """From a rig variant (all axes free), a run plan and the axes the run leaves free.

        Raises:
            InputError: the plan has something the compiled loop does not model (`unsupported`).
        """
        why = unsupported(plan) or unsupported_rotors(rig.rotors)
        if why is not None:
            raise InputError("model", f"twin for {where} (the fast model has no {why})", "fast")
        g = linear.rig_gamma(rig)
        hp = linear.hover_physics(rig)
        r = rig.rotors
        fr = np.array([rig.model.dof_frictionloss[a] if a >= 0 else 0.0 for a in rig.dof_adr])
        n = plan.n_ticks()
        t = np.arange(n) / plan.rate_hz
        mask = np.array([1.0 if a in free else 0.0 for a in AXES])
        return cls(gamma=np.array([getattr(g, k) for k in GAMMA_NAMES]), mgh=np.array(hp.mgh_nm), friction=fr,
                   rotor=np.array([r.b, r.d, r.d_cg, r.inertia, r.tau_s, r.omega_min_rpm, r.omega_max_rpm,
                                   r.omega_mean_rpm]),
                   mixer=Mixer(r).matrix.copy(), x0=np.concatenate([np.radians(plan.attitude0_deg),
                                                                    np.radians(plan.rates0_dps)]) * np.tile(mask, 2),
                   ref=plan.setpoint.evaluate_rad(t), noise=plan.ahrs.noise(n, np.random.default_rng(plan.seed)),
                   rotor_dist=rotor_disturbance_rpm(plan.rotor_steps, t), dt=rig.timestep_s,
                   nstep=steps_per_tick(rig.timestep_s, plan.rate_hz), period=1.0 / plan.rate_hz, free=mask,
                   limits=np.array([SATURATION_FULL_RPM, math.radians(PITCH_LIMIT_DEG)]))


def unsupported_rotors(r) -> str | None:
    """What of a rig's thrust curve the compiled loop (b Omega^2 on every rotor, drag d/b) lacks, or None."""
    quadratic = r.thrust_exponent == 2.0 and all(
        math.isclose(k, r.b * r.ref_speed_rad_s**2, rel_tol=1e-9) for k in r.thrust_at_ref_n)
    same_drag = all(math.isclose(abs(a), r.d / r.b, rel_tol=1e-6) for a in r.drag_arm_m)
    return None if quadratic and same_drag else "thrust curve other than b Omega^2 with drag d/b on every rotor"


def unsupported(plan: RunPlan) -> str | None:
    """What of a plan the compiled loop does not model, or None."""
    missing = [what for what, present in (("faults", bool(plan.faults)), ("torque pulses", bool(plan.torque_pulses)),
                                          ("computation delay", bool(plan.delay_ticks)),
                                          ("initial rotor speeds", plan.omega0_rpm is not None),
                                          ("Euler-rate AHRS", plan.ahrs.rates == "euler")) if present]
    return ", ".join(missing) if missing else None


@numba.njit(cache=True, fastmath=FASTMATH)
def _run(gamma, mgh, friction, rotor, mixer, x0, ref, noise, rotor_dist, dt, nstep, period, gains, to_torque,
         penalty, free, limits):
    g1, g2, g3, g4, g5, g6, g7, g8, g9, g10, g11 = gamma
    fr0, fr1, fr2 = free
    full_rpm, pitch_limit = limits
    cmd = np.empty(4)
    b, d, dcg, ir, tau, lo, hi, hover = rotor
    to_rad = RAD_S_PER_RPM
    phi, th, psi, p, q, r = x0
    om = np.full(4, hover * to_rad)  # spin [rad/s] (gyroscopic terms)
    w2f = np.full(4, (hover * to_rad) ** 2)  # filtered Omega^2 (thrust, drag), as MuJoCo's FILTEREXACT
    o_r_prev = 0.0  # Omega_r at equal rotor speeds
    z = np.zeros(3)
    n = ref.shape[0]
    itse = 0.0
    prev = 0.0
    sat = 0.0
    alpha = 1.0 - math.exp(-dt / tau) if tau > 0 else 1.0
    hover2 = (hover * to_rad) ** 2
    for k in range(n):
        t = k * period
        # measurement
        y0 = phi + noise[k, 0]
        y1 = th + noise[k, 1]
        y2 = psi + noise[k, 2]
        y2 = (y2 + math.pi) % (2.0 * math.pi) - math.pi
        y3, y4, y5 = p + noise[k, 3], q + noise[k, 4], r + noise[k, 5]
        # cost of the true state at the tick (trapezoid in t)
        e0 = ref[k, 0] - phi
        e1 = ref[k, 1] - th
        e2 = ((ref[k, 2] - psi) + math.pi) % (2.0 * math.pi) - math.pi
        val = t * (e0 * e0 + e1 * e1 + e2 * e2 + p * p + q * q + r * r)
        if k > 0:
            itse += 0.5 * (val + prev) * period
        prev = val
        # controller: acc = -K (rate, angle - ref, integral)
        ea = y0 - ref[k, 0]
        eb = y1 - ref[k, 1]
        ec = ((y2 - ref[k, 2]) + math.pi) % (2.0 * math.pi) - math.pi
        a0 = -(gains[0, 0] * y3 + gains[0, 1] * ea + gains[0, 2] * z[0])
        a1 = -(gains[1, 0] * y4 + gains[1, 1] * eb + gains[1, 2] * z[1])
        a2 = -(gains[2, 0] * y5 + gains[2, 1] * ec + gains[2, 2] * z[2])
        z[0] += period * ea
        z[1] += period * eb
        z[2] += period * ec
        u0 = to_torque[0, 0] * a0 + to_torque[0, 1] * a1 + to_torque[0, 2] * a2
        u1 = to_torque[1, 0] * a0 + to_torque[1, 1] * a1 + to_torque[1, 2] * a2
        u2 = to_torque[2, 0] * a0 + to_torque[2, 1] * a1 + to_torque[2, 2] * a2
        depth = 0.0
        for i in range(4):
            w2 = hover2 + mixer[i, 0] * u0 + mixer[i, 1] * u1 + mixer[i, 2] * u2
            rpm = math.sqrt(w2) / to_rad if w2 > 0 else 0.0
            rpm += rotor_dist[k, i]
            if rpm < lo:
                depth = max(depth, lo - rpm)
                rpm = lo
            elif rpm > hi:
                depth = max(depth, rpm - hi)
                rpm = hi
            cmd[i] = rpm * to_rad
        sat += min(1.0, depth / full_rpm)  # as twin.metrics.saturation_depth_s
        for _ in range(nstep):
            for i in range(4):
                om[i] += alpha * (cmd[i] - om[i])
                w2f[i] += alpha * (cmd[i] * cmd[i] - w2f[i])
            w1, w2_, w3, w4 = w2f[0], w2f[1], w2f[2], w2f[3]
            o_r = om[0] - om[1] + om[2] - om[3]
            o_r_dot = (o_r - o_r_prev) / dt  # the rotors' spin-up pushes back on the body
            o_r_prev = o_r
            sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
            L = b * dcg * (w2_ - w4) + mgh[0] * sp * ct - friction[0] * _clip1(p / FRICTION_SMOOTH)
            M = b * dcg * (w1 - w3) + mgh[1] * st - friction[1] * _clip1(q / FRICTION_SMOOTH)
            N = d * (w1 - w2_ + w3 - w4) - friction[2] * _clip1(r / FRICTION_SMOOTH) + ir * o_r_dot
            pd = g1 * p * q - g2 * q * r + g3 * L + g4 * N + g5 * q * o_r
            qd = g6 * p * r - g7 * (p * p - r * r) + g8 * M - g9 * p * o_r
            rd = g10 * p * q - g1 * q * r + g4 * L + g11 * N
            p += dt * pd * fr0
            q += dt * qd * fr1
            r += dt * rd * fr2
            s = q * sp + r * cp
            phi += dt * (p + s * st / ct) * fr0  # a locked gimbal joint keeps its angle
            th += dt * (q * cp - r * sp) * fr1
            psi += dt * (s / ct) * fr2
        if not (abs(th) < pitch_limit and math.isfinite(phi + p + q + r)):
            return math.inf
    return itse + penalty * sat * period


def cost(plant: FastPlant, gains: np.ndarray, to_torque: np.ndarray, penalty: float) -> float:
    """ITSE of eq. (28) plus penalty per second of (depth-weighted) rotor saturation; inf when
    it diverges."""
    return float(_run(plant.gamma, plant.mgh, plant.friction, plant.rotor, plant.mixer, plant.x0, plant.ref,
                      plant.noise, plant.rotor_dist, plant.dt, plant.nstep, plant.period,
                      np.ascontiguousarray(gains[:, :3], dtype=float), np.ascontiguousarray(to_torque, dtype=float),
                      penalty, plant.free, plant.limits))
