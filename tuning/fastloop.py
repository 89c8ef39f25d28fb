"""A compiled fixed-step model of the twin's closed loop, for the tuner's search.

The same loop as `twin.loop.simulate` with a state-feedback controller, but on the
corrected Gamma model instead of MuJoCo.  The plant, all read from the variant's MuJoCo model:

- the Gamma of its inertia about the pivot (rings included, their share at zero attitude);
- the rotors as the twin's (`twin.rotors`): each speed Omega_i follows its command through the
  motor lag (MuJoCo's implicit velocity servo), thrust_i = k_i (Omega_i / W0)^n with each rotor's
  own k_i and a yaw drag torque drag_i (Omega_i / W0)^n_d (signed by the spin), both from the
  speed at the start of the physics step as MuJoCo's actuators; the same speeds for
  the gyroscopic terms and the reaction torque of the spin-up, I_r dOmega_r/dt about z_B
  (MuJoCo's spin servos push back on the body; the paper's model lacks it, and at the first
  tick of a regulation it is as large as the drag torques);
- gravity from the frame's CG 3-vector and the pitch ring's own CG (`gravity_torque`);
- each gimbal joint's Coulomb friction (saturated linear near zero rate) and viscous damping,
  on the joint's own rate (the Euler rate, as MuJoCo's frictionloss and damping), applied as
  the body torque with those generalized forces; the body dampers' -c (p, q, r) (the MJCF's
  `body_damping_*` actuators);

and the loop: the mixer of eq. (5-8) with the ESC clip, the zero-order hold at the controller
rate, the same AHRS noise (same seed) and the same rotor-speed disturbances, locked axes held
at their angle (their body rate held at zero, an approximation: a locked yaw's body rate is
-q tan(phi)); semi-implicit Euler at the physics step, like MuJoCo's.  It has no stops and no
ring dynamics beyond their share of the inertia at zero attitude, so its costs track the MuJoCo
twin's closely but not exactly (the tuner confirms on MuJoCo).

Compiled with numba; `cost` returns ITSE (eq. 28) plus the saturation penalty on the
depth-weighted saturation time (`twin.metrics.saturation_depth_s`); `trajectory` returns the
states and rotor commands of the same run.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from quad3dof.twin import linear, model
from quad3dof.core.errors import InputError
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
    gravity: np.ndarray  # (5,) the frame's m g c (3), the pitch ring's m g (c_x, c_z) (2) [N m]
    friction: np.ndarray  # (3,) Coulomb [N m]
    damping: np.ndarray  # (6,) viscous on the joint (Euler) rates (3; 0 locked), on the body rates (3) [N m s/rad]
    rotor: np.ndarray  # d_cg, I_r, tau, lo_rpm, hi_rpm, hover_rpm, W0 [rad/s], n, n_d
    thrust: np.ndarray  # (4,) each rotor's thrust at W0 [N]
    drag: np.ndarray  # (4,) each rotor's yaw drag torque at W0, signed by its spin [N m]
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
        why = unsupported(plan)
        if why is not None:
            raise InputError("model", f"twin for {where} (the fast model has no {why})", "fast")
        g = linear.rig_gamma(rig)
        gm = linear.gravity_moments(rig)
        r = rig.rotors
        n = plan.n_ticks()
        t = np.arange(n) / plan.rate_hz
        mask = np.array([1.0 if a in free else 0.0 for a in AXES])
        fr = np.array([rig.model.dof_frictionloss[a] if a >= 0 else 0.0 for a in rig.dof_adr]) * mask
        damping = np.concatenate([np.array([rig.model.dof_damping[a] if a >= 0 else 0.0 for a in rig.dof_adr]) * mask,
                                  model.body_damping_nms(rig.model)])
        return cls(gamma=np.array([getattr(g, k) for k in GAMMA_NAMES]),
                   gravity=np.array([*gm.frame_nm, *gm.pitch_ring_nm]), friction=fr, damping=damping,
                   rotor=np.array([r.d_cg, r.inertia, r.tau_s, r.omega_min_rpm, r.omega_max_rpm, r.omega_mean_rpm,
                                   r.ref_speed_rad_s, r.thrust_exponent, r.drag_exponent]),
                   thrust=np.array(r.thrust_at_ref_n, dtype=float), drag=np.array(r.drag_at_ref_nm, dtype=float),
                   mixer=Mixer(r).matrix.copy(), x0=np.concatenate([np.radians(plan.attitude0_deg),
                                                                    np.radians(plan.rates0_dps)]) * np.tile(mask, 2),
                   ref=plan.setpoint.evaluate_rad(t), noise=plan.ahrs.noise(n, np.random.default_rng(plan.seed)),
                   rotor_dist=rotor_disturbance_rpm(plan.rotor_steps, t), dt=rig.timestep_s,
                   nstep=steps_per_tick(rig.timestep_s, plan.rate_hz), period=1.0 / plan.rate_hz, free=mask,
                   limits=np.array([SATURATION_FULL_RPM, math.radians(PITCH_LIMIT_DEG)]))


def unsupported(plan: RunPlan) -> str | None:
    """What of a plan the compiled loop does not model, or None."""
    missing = [what for what, present in (("faults", bool(plan.faults)), ("torque pulses", bool(plan.torque_pulses)),
                                          ("computation delay", bool(plan.delay_ticks)),
                                          ("initial rotor speeds", plan.omega0_rpm is not None),
                                          ("Euler-rate AHRS", plan.ahrs.rates == "euler")) if present]
    return ", ".join(missing) if missing else None


@numba.njit(inline="always")
def gravity_torque(gravity, sp, cp, st, ct):
    """Body torque (L, M, N) of gravity [N m] at roll phi, pitch theta (their sines and cosines).

    The frame: c x m g_b with g_b = g (-sin theta, sin phi cos theta, cos phi cos theta) the
    gravity in the body frame (z down), `gravity[:3]` = m g c.  The pitch ring: its torque
    about the pitch axis, -m g (c_z sin theta + c_x cos theta) with `gravity[3:]` = m g (c_x,
    c_z), applied along that axis, (0, cos phi, -sin phi) in the body frame (the body torque
    whose generalized forces are that torque on pitch and nothing on roll and yaw).
    """
    gx, gy, gz = -st, sp * ct, cp * ct
    mx, my, mz, rx, rz = gravity[0], gravity[1], gravity[2], gravity[3], gravity[4]
    ring = -(rz * st + rx * ct)
    return my * gz - mz * gy, mz * gx - mx * gz + ring * cp, mx * gy - my * gx - ring * sp


@numba.njit(cache=True, fastmath=FASTMATH)
def _run(gamma, gravity, friction, damping, rotor, thrust, drag, mixer, x0, ref, noise, rotor_dist, dt, nstep,
         period, gains, to_torque, penalty, free, limits, rec):
    g1, g2, g3, g4, g5, g6, g7, g8, g9, g10, g11 = gamma
    fr0, fr1, fr2 = free
    c0, c1, c2, b0, b1, b2 = damping
    f0, f1, f2 = friction
    full_rpm, pitch_limit = limits
    cmd = np.empty(4)
    ctl = np.empty(4)  # the thrust actuators' ctrl, (W / W0)^n
    ctd = np.empty(4)  # the drag actuators' ctrl, (W / W0)^n_d
    dcg, ir, tau, lo, hi, hover, w0, expo, expo_d = rotor
    k1, k2, k3, k4 = thrust
    a1, a2, a3, a4 = drag
    to_rad = RAD_S_PER_RPM
    phi, th, psi, p, q, r = x0
    om = np.full(4, hover * to_rad)  # spin [rad/s] (gyroscopic terms)
    o_r_prev = 0.0  # Omega_r at equal rotor speeds
    z = np.zeros(3)
    n = ref.shape[0]
    itse = 0.0
    prev = 0.0
    sat = 0.0
    keep = math.exp(-dt / tau) if tau > 0 else 0.0  # as twin.rotors.keep_factor
    hover2 = (hover * to_rad) ** 2
    square = expo == 2.0  # b Omega^2 rotors
    square_d = expo_d == 2.0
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
        u_a = -(gains[0, 0] * y3 + gains[0, 1] * ea + gains[0, 2] * z[0])
        u_b = -(gains[1, 0] * y4 + gains[1, 1] * eb + gains[1, 2] * z[1])
        u_c = -(gains[2, 0] * y5 + gains[2, 1] * ec + gains[2, 2] * z[2])
        z[0] += period * ea
        z[1] += period * eb
        z[2] += period * ec
        u0 = to_torque[0, 0] * u_a + to_torque[0, 1] * u_b + to_torque[0, 2] * u_c
        u1 = to_torque[1, 0] * u_a + to_torque[1, 1] * u_b + to_torque[1, 2] * u_c
        u2 = to_torque[2, 0] * u_a + to_torque[2, 1] * u_b + to_torque[2, 2] * u_c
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
        if rec.shape[0]:  # trajectory()
            rec[k, 0], rec[k, 1], rec[k, 2], rec[k, 3], rec[k, 4], rec[k, 5] = phi, th, psi, p, q, r
            for i in range(4):
                rec[k, 6 + i] = cmd[i] / to_rad
        if tau <= 0.0:  # no lag: the speed is the command
            for i in range(4):
                om[i] = cmd[i]
        for _ in range(nstep):
            # thrust and drag from the speed at the start of this step, which then follows the
            # command through MuJoCo's implicit velocity servo (`twin.rotors`)
            for i in range(4):
                c_w = om[i] / w0
                ctl[i] = c_w * c_w if square else c_w ** expo  # (a square: 9 % of the run time in pow)
                ctd[i] = c_w * c_w if square_d else c_w ** expo_d
            t1, t2, t3, t4 = k1 * ctl[0], k2 * ctl[1], k3 * ctl[2], k4 * ctl[3]
            n_drag = a1 * ctd[0] + a2 * ctd[1] + a3 * ctd[2] + a4 * ctd[3]
            for i in range(4):
                om[i] = keep * om[i] + (1.0 - keep) * cmd[i]
            o_r = om[0] - om[1] + om[2] - om[3]
            o_r_dot = (o_r - o_r_prev) / dt  # the rotors' spin-up pushes back on the body
            o_r_prev = o_r
            sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
            gl, gm, gn = gravity_torque(gravity, sp, cp, st, ct)
            # joint friction, Coulomb and viscous, on each joint's rate (the Euler rates of eq. 9,
            # e = E w), as the body torque E' Q of the generalized forces Q
            ict = 1.0 / ct
            tt = st * ict
            s = q * sp + r * cp
            d_phi, d_th, d_psi = p + s * tt, q * cp - r * sp, s * ict
            q_phi = -(c0 * d_phi + f0 * _clip1(d_phi / FRICTION_SMOOTH))
            q_th = -(c1 * d_th + f1 * _clip1(d_th / FRICTION_SMOOTH))
            q_psi = -(c2 * d_psi + f2 * _clip1(d_psi / FRICTION_SMOOTH))
            w = tt * q_phi + ict * q_psi
            L = dcg * (t2 - t4) + gl + q_phi - b0 * p  # the body dampers on the body rates
            M = dcg * (t1 - t3) + gm + cp * q_th + sp * w - b1 * q
            N = n_drag + gn + ir * o_r_dot + cp * w - sp * q_th - b2 * r
            pd = g1 * p * q - g2 * q * r + g3 * L + g4 * N + g5 * q * o_r
            qd = g6 * p * r - g7 * (p * p - r * r) + g8 * M - g9 * p * o_r
            rd = g10 * p * q - g1 * q * r + g4 * L + g11 * N
            p += dt * pd * fr0
            q += dt * qd * fr1
            r += dt * rd * fr2
            s = q * sp + r * cp
            phi += dt * (p + s * tt) * fr0  # a locked gimbal joint keeps its angle
            th += dt * (q * cp - r * sp) * fr1
            psi += dt * (s * ict) * fr2
        if not (abs(th) < pitch_limit and math.isfinite(phi + p + q + r)):
            return math.inf
    return itse + penalty * sat * period


def cost(plant: FastPlant, gains: np.ndarray, to_torque: np.ndarray, penalty: float) -> float:
    """ITSE of eq. (28) plus penalty per second of (depth-weighted) rotor saturation; inf when
    it diverges."""
    return _call(plant, gains, to_torque, penalty, np.empty((0, 10)))


def _call(plant: FastPlant, gains: np.ndarray, to_torque: np.ndarray, penalty: float, rec: np.ndarray) -> float:
    return float(_run(plant.gamma, plant.gravity, plant.friction, plant.damping, plant.rotor, plant.thrust,
                      plant.drag, plant.mixer, plant.x0, plant.ref, plant.noise, plant.rotor_dist, plant.dt,
                      plant.nstep, plant.period, np.ascontiguousarray(gains[:, :3], dtype=float),
                      np.ascontiguousarray(to_torque, dtype=float), penalty, plant.free, plant.limits, rec))


def trajectory(plant: FastPlant, gains: np.ndarray, to_torque: np.ndarray) -> np.ndarray:
    """The run of `cost`, tick by tick: (n, 10) of phi, theta, psi [rad], p, q, r [rad/s] at each
    tick and the rotor commands (after the clip) of that tick [rpm]; NaN from a divergence on."""
    rec = np.full((plant.ref.shape[0], 10), np.nan)
    _call(plant, gains, to_torque, 0.0, rec)
    return rec
