"""A synthetic 3-DoF rig, independent of the twin: its own rigid-body physics, thrust curve,
motor lag, friction and AHRS, to make logs of rigs with known truth.

Nothing here imports quad3dof or reads the MJCF: the identification is judged on logs of
rigs it did not make.  The model is a rigid frame on an ideal (massless) ZYX gimbal about a
fixed pivot:

- gimbal coordinates q = (phi, theta, psi) (yaw outer, pitch, roll inner), body rates
  w = E(q) q' (eq. 9's inverse), locked axes held at their initial angle;
- Lagrange's equations E^T [J w' + w x (J w + h) + h' - tau] = Q, with J the inertia
  about the pivot (a product Ixz), h = I_r sum_i s_i Omega_i z_B the rotors' spin momentum
  (s_i = -1 for the counter-clockwise rotors 1, 3 whose spin vector points up, -z_B);
- rotor i's speed follows its steady speed with a first-order lag tau (on the speed); two ESC
  builds: an open-loop ESC maps the commanded W to Omega_ss = W0 e_i^(1/2) (W / W0)^(n/2) and
  thrust = b Omega^2, drag = d Omega^2 (a weaker rotor spins slower); a speed-regulating ESC holds
  Omega_ss = W and thrust = e_i b W0^2 (Omega / W0)^n, drag = e_i d Omega^2 (the propellers
  differ); either way the steady thrust is e_i b W0^2 (W / W0)^n;
- torques: thrust along -z_B at the arm ends (L = a (T2 - T4), M = a (T1 - T3)), drag
  reaction -s_i d Omega_i^2 about z_B, gravity r_cg x m g_b, the airframe's aerodynamic damping
  -C w about the body axes (C diagonal), and per gimbal axis Coulomb friction Fc tanh(q'/eps)
  and viscous friction Bv q';
- the AHRS: angles with white noise, body rates with white noise and a constant bias; yaw
  wrapped to [-180, 180).

Integration: classical RK4 at 1 ms (the log's rows hold the command for one row).  The
excitation is piecewise-constant differential commands chosen every 0.1-0.3 s by a coarse
PD law on the true state towards random targets, so the frame moves by tens of degrees and
stays off its stops; the logged rotor commands are what a replay needs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numba
import numpy as np

AXES = ("roll", "pitch", "yaw")
G = 9.81  # [m/s^2]
W0 = 300.0  # reference speed of the thrust curve [rad/s]
#: spin direction along +z_B (rotors 1 and 3 counter-clockwise seen from above: spin up, -z_B)
SPIN = np.array([-1.0, 1.0, -1.0, 1.0])
#: where a run must stay: |roll|, |pitch| below these [deg] (inside the window rule's stop margins, -31/+38 and -51/+41)
LIMITS_DEG = (30.0, 36.0)
SIM_DT = 0.001  # [s]


@dataclasses.dataclass(frozen=True)
class Truth:
    """One synthetic rig (SI units).

    Attributes:
        inertia: (Ixx, Iyy, Izz, Ixz) of frame and rotors about the pivot [kg m^2] (tensor entry -Ixz).
        rotor_inertia: spin inertia of one rotor [kg m^2].
        arm_m: pivot axis to rotor [m].
        thrust_b: thrust factor on the rotor speed, T = b Omega^2 [N s^2/rad^2].
        exponent: n of the steady thrust on the commanded speed [-].
        efficiency: e_i per rotor, the ESC's steady speed squared over the nominal one [-].
        drag_d: drag factor, Q = d Omega^2 [N m s^2/rad^2].
        mass_kg: moving mass; cg_m: its CG in the body frame (z down) [m].
        coulomb_nm, viscous_nms: friction per gimbal axis (roll, pitch, yaw).
        tau_s: rotor speed lag [s].
        body_damping_nms: the damping of the body rates about x_B, y_B, z_B [N m s/rad].
        noise_angle_deg, noise_rate_dps: AHRS white noise sd; bias_dps: gyro bias (3,).
        rate_hz: log rate.
        esc: "open-loop" or "speed" (see the module docstring).
    """

    inertia: tuple[float, float, float, float]
    rotor_inertia: float
    arm_m: float
    thrust_b: float
    exponent: float
    efficiency: tuple[float, float, float, float]
    drag_d: float
    mass_kg: float
    cg_m: tuple[float, float, float]
    coulomb_nm: tuple[float, float, float]
    viscous_nms: tuple[float, float, float]
    tau_s: float
    noise_angle_deg: float
    noise_rate_dps: float
    bias_dps: tuple[float, float, float]
    rate_hz: float
    esc: str = "open-loop"
    body_damping_nms: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def tensor(self) -> np.ndarray:
        ixx, iyy, izz, ixz = self.inertia
        return np.array([[ixx, 0.0, -ixz], [0.0, iyy, 0.0], [-ixz, 0.0, izz]])

    def thrust_at_ref(self) -> np.ndarray:
        """Steady thrust of each rotor at W0 [N]."""
        return np.asarray(self.efficiency) * self.thrust_b * W0 ** 2

    def steady_speed(self, w_cmd: np.ndarray) -> np.ndarray:
        """The ESC's steady rotor speed for commands (4,) [rad/s]."""
        if self.esc == "speed":
            return np.asarray(w_cmd, dtype=float)
        return W0 * np.sqrt(np.asarray(self.efficiency)) * (np.asarray(w_cmd) / W0) ** (self.exponent / 2.0)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _valid_inertia(ixx: float, iyy: float, izz: float, ixz: float) -> bool:
    """A rigid body's inertia: positive definite and the triangle inequalities."""
    t = np.array([[ixx, 0, -ixz], [0, iyy, 0], [-ixz, 0, izz]])
    w = np.linalg.eigvalsh(t)
    return bool(w.min() > 0 and w[0] + w[1] >= w[2] * 1.02)


def draw(seed: int) -> Truth:
    """A random rig over the spread of labs' builds: inertia +-25 % of a 1 kg quadrotor frame
    (Table 1 of the paper) with a product Ixz, thrust exponent 1.8-3, rotors +-10 % apart, a CG
    3-vector of millimetres (mostly above the pivot, up to 2.5 cm), Coulomb and viscous friction,
    body-axis damping, a 0-100 ms lag (slow ESCs), AHRS noise and gyro bias, logs at 50 or 100 Hz."""
    rng = np.random.default_rng(np.random.SeedSequence([20261223, seed]))
    while True:
        ixx, iyy, izz = (v * rng.uniform(0.75, 1.25) for v in (0.02839, 0.03066, 0.0439))
        ixz = rng.uniform(-0.08, 0.08) * izz
        if _valid_inertia(ixx, iyy, izz, ixz):
            break
    return Truth(
        inertia=(ixx, iyy, izz, ixz), rotor_inertia=4.4398e-5 * rng.uniform(0.6, 1.6),
        arm_m=rng.uniform(0.17, 0.25), thrust_b=3.13e-5 * rng.uniform(0.3, 1.3), exponent=rng.uniform(1.8, 3.0),
        efficiency=tuple(float(v) for v in rng.uniform(0.9, 1.1, 4)), drag_d=3.2e-6 * rng.uniform(0.5, 1.6),
        mass_kg=rng.uniform(0.9, 1.4),
        cg_m=(rng.uniform(-0.006, 0.006), rng.uniform(-0.006, 0.006), rng.uniform(-0.025, 0.004)),
        coulomb_nm=tuple(float(v) for v in rng.uniform(0.0, 0.015, 3)),
        viscous_nms=tuple(float(v) for v in rng.uniform(0.0, 0.06, 3)),
        tau_s=rng.uniform(0.0, 0.1), noise_angle_deg=0.05, noise_rate_dps=0.3,
        bias_dps=tuple(float(v) for v in rng.choice([-1, 1], 3) * rng.uniform(0.05, 0.2, 3)),
        rate_hz=float(rng.choice([50.0, 100.0])), esc=str(rng.choice(["open-loop", "speed"])),
        body_damping_nms=tuple(float(v) for v in rng.uniform(0.0, 0.03, 3)))


def _e_matrix(phi: float, theta: float) -> np.ndarray:
    """w = E q' (body rates from Euler-angle rates)."""
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cp, sp * ct], [0.0, -sp, cp * ct]])


@numba.njit(cache=True)
def _rhs(x, w_cmd, free, J, pos, mcg, b, d, ir, tau, coul, visc, sqrt_eff, n_half, speed_esc, body_c):
    """The ODE of `Plant` on x = (q, q', Omega) (see the module docstring)."""
    q0, q1 = x[0], x[1]
    dq = x[3:6]
    om_ss = w_cmd.copy() if speed_esc else W0 * sqrt_eff * (w_cmd / W0) ** n_half
    if tau > 0:
        om = x[6:].copy()
        dom = (om_ss - om) / tau
    else:
        om = om_ss
        dom = np.zeros(4)
    sp, cp, st, ct = math.sin(q0), math.cos(q0), math.sin(q1), math.cos(q1)
    E = np.array([[1.0, 0.0, -st], [0.0, cp, sp * ct], [0.0, -sp, cp * ct]])
    Ed = dq[0] * np.array([[0.0, 0.0, 0.0], [0.0, -sp, cp * ct], [0.0, -cp, -sp * ct]]) \
        + dq[1] * np.array([[0.0, 0.0, -ct], [0.0, 0.0, -sp * st], [0.0, 0.0, -cp * st]])
    w = E @ dq
    if speed_esc:
        thrust = sqrt_eff ** 2 * b * W0 ** 2 * (np.maximum(om, 0.0) / W0) ** (2.0 * n_half)
        drag = sqrt_eff ** 2 * d * om ** 2
    else:
        thrust = b * om ** 2
        drag = d * om ** 2
    tau_b = np.zeros(3)
    for i in range(4):  # pos x (0, 0, -T) = (-y T, x T, 0)
        tau_b[0] += -pos[i, 1] * thrust[i]
        tau_b[1] += pos[i, 0] * thrust[i]
        tau_b[2] += -SPIN[i] * drag[i]
    g_b = G * np.array([-st, sp * ct, cp * ct])
    tau_b += np.cross(mcg, g_b) - body_c * w
    h = np.array([0.0, 0.0, ir * (SPIN @ om)])
    dh = np.array([0.0, 0.0, ir * (SPIN @ dom)])
    rhs_b = tau_b - J @ (Ed @ dq) - np.cross(w, J @ w + h) - dh
    rhs_q = E.T @ rhs_b - coul * np.tanh(dq / EPS) - visc * dq
    M = E.T @ J @ E
    ddq = np.zeros(3)
    idx = np.flatnonzero(free)
    sol = np.linalg.solve(M[idx][:, idx], rhs_q[idx])
    for k in range(len(idx)):
        ddq[idx[k]] = sol[k]
    out = np.empty(10)
    out[:3] = dq * free
    out[3:6] = ddq
    out[6:] = dom
    return out


@numba.njit(cache=True)
def _advance(x, w_cmd, steps, dt, free, J, pos, mcg, b, d, ir, tau, coul, visc, sqrt_eff, n_half, speed_esc,
             body_c):
    """`steps` RK4 steps of dt [s] at a constant command."""
    a = (free, J, pos, mcg, b, d, ir, tau, coul, visc, sqrt_eff, n_half, speed_esc, body_c)
    for _ in range(steps):
        k1 = _rhs(x, w_cmd, *a)
        k2 = _rhs(x + 0.5 * dt * k1, w_cmd, *a)
        k3 = _rhs(x + 0.5 * dt * k2, w_cmd, *a)
        k4 = _rhs(x + dt * k3, w_cmd, *a)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


#: Coulomb friction's smoothing rate [rad/s]
EPS = 0.01


class Plant:
    """The rig's ODE on x = (q (3), q' (3), Omega (4)); `free` masks the gimbal axes."""

    def __init__(self, truth: Truth, free: tuple[str, ...]):
        self.t = truth
        self.free = np.array([a in free for a in AXES], dtype=np.float64)
        a = truth.arm_m
        pos = np.array([[a, 0, 0], [0, -a, 0], [-a, 0, 0], [0, a, 0]], float)
        self.args = (self.free, truth.tensor, pos, truth.mass_kg * np.asarray(truth.cg_m), truth.thrust_b,
                     truth.drag_d, truth.rotor_inertia, truth.tau_s, np.asarray(truth.coulomb_nm, float),
                     np.asarray(truth.viscous_nms, float), np.sqrt(np.asarray(truth.efficiency, float)),
                     truth.exponent / 2.0, truth.esc == "speed", np.asarray(truth.body_damping_nms, float))

    def rhs(self, x: np.ndarray, w_cmd: np.ndarray) -> np.ndarray:
        return _rhs(np.asarray(x, float), np.asarray(w_cmd, float), *self.args)

    def advance(self, x: np.ndarray, w_cmd: np.ndarray, steps: int, dt: float = SIM_DT) -> np.ndarray:
        return _advance(np.asarray(x, float), np.asarray(w_cmd, float), steps, dt, *self.args)


@dataclasses.dataclass(frozen=True)
class Run:
    """A logged run: rows at the log rate."""

    name: str
    free: tuple[str, ...]
    t_s: np.ndarray
    q_true: np.ndarray  # (n, 3) [rad]
    w_true: np.ndarray  # (n, 3) body rates [rad/s]
    cmd_rpm: np.ndarray  # (n, 4)
    angles_deg: np.ndarray  # measured (n, 3), yaw wrapped
    rates_dps: np.ndarray  # measured body rates (n, 3)

    def csv_text(self) -> str:
        head = "t_s,phi_deg,theta_deg,psi_deg,p_dps,q_dps,r_dps,omega1_rpm,omega2_rpm,omega3_rpm,omega4_rpm"
        table = np.column_stack([self.t_s, self.angles_deg, self.rates_dps, self.cmd_rpm])
        return head + "\n" + "\n".join(",".join(f"{v:.9g}" for v in row) for row in table) + "\n"


#: a pulse moves a rotor's thrust by at most this fraction of its hover thrust (a lab's doublets:
#: the shared sample logs step the speed by about 17 %)
PULSE_FRACTION = 0.35


def _inverse_pair(truth: Truth, w_h: float, dT: float) -> tuple[float, float]:
    """Commands (up, down) [rad/s] about hover w_h that move one rotor pair's thrust by +-dT [N]
    (dT limited to PULSE_FRACTION of the hover thrust)."""
    k = truth.thrust_b * W0 ** 2
    t_h = k * (w_h / W0) ** truth.exponent
    dT = float(np.clip(dT, -PULSE_FRACTION * t_h, PULSE_FRACTION * t_h))
    up = W0 * (max(t_h + dT, 0.05 * t_h) / k) ** (1.0 / truth.exponent)
    down = W0 * (max(t_h - dT, 0.05 * t_h) / k) ** (1.0 / truth.exponent)
    return up, down


def simulate(truth: Truth, free: tuple[str, ...], q0_deg, duration_s: float, seed: int, name: str,
             hover_rpm: float = 2600.0) -> Run | None:
    """One run: from rest at q0 at hover for 0.1-0.3 s, then piecewise-constant pulses chosen by a
    coarse PD law on the true state towards random targets (re-drawn every 0.4-0.8 s); None when
    the run left LIMITS_DEG."""
    rng = np.random.default_rng(np.random.SeedSequence([7, seed]))
    plant = Plant(truth, free)
    dt_log = 1.0 / truth.rate_hz
    sub = int(round(dt_log / SIM_DT))
    n = int(round(duration_s * truth.rate_hz)) + 1
    w_h = hover_rpm * math.pi / 30.0
    cmd = np.full(4, w_h)
    x = np.concatenate([np.radians(q0_deg), np.zeros(3), truth.steady_speed(cmd)])
    fmask = plant.free
    target = np.radians(q0_deg)
    lead_in = rng.uniform(0.1, 0.3)  # the log opens at hover, at rest, before the first pulse
    next_pulse, next_target = lead_in, lead_in
    rows_q, rows_w, rows_c = [], [], []
    J = truth.tensor
    for k in range(n):
        t = k * dt_log
        if t >= next_target - 1e-9:
            target = np.where(fmask, np.radians([rng.uniform(-22, 22), rng.uniform(-25, 25), 0.0]), x[:3])
            target[2] = x[2]
            next_target = t + rng.uniform(0.4, 0.8)
            yaw_rate = rng.uniform(-1.5, 1.5)
        if t >= next_pulse - 1e-9:
            q, dq = x[:3], x[3:6]
            acc = 9.0 * (target - q) - 3.5 * dq + rng.normal(0, 4.0, 3)
            acc[2] = 3.0 * (yaw_rate - dq[2]) + rng.normal(0, 1.0)
            torque = np.diag(J) * acc
            dT_roll = torque[0] / (2 * truth.arm_m)
            dT_pitch = torque[1] / (2 * truth.arm_m)
            u2, d4 = _inverse_pair(truth, w_h, dT_roll if fmask[0] else rng.normal(0, 0.15))
            u1, d3 = _inverse_pair(truth, w_h, dT_pitch if fmask[1] else rng.normal(0, 0.15))
            yaw_frac = np.clip(torque[2] / max(4 * truth.drag_d * w_h ** 2, 1e-9), -0.15, 0.15) if fmask[2] \
                else rng.normal(0, 0.05)
            # yaw: the counter-clockwise pair (1, 3) faster for +N (its reaction is +z_B)
            cmd = np.array([u1 * (1 + yaw_frac / 2), u2 * (1 - yaw_frac / 2), d3 * (1 + yaw_frac / 2),
                            d4 * (1 - yaw_frac / 2)])
            cmd = np.clip(np.round(cmd * 30.0 / math.pi), 1300, 6000) * math.pi / 30.0
            next_pulse = t + rng.uniform(0.1, 0.3)
        rows_q.append(x[:3].copy())
        rows_w.append(_e_matrix(x[0], x[1]) @ x[3:6])
        rows_c.append(cmd.copy())
        x = plant.advance(x, cmd, sub)
        if not np.all(np.isfinite(x)) or abs(math.degrees(x[0])) > LIMITS_DEG[0] \
                or abs(math.degrees(x[1])) > LIMITS_DEG[1]:
            return None
    q_true, w_true, c = np.array(rows_q), np.array(rows_w), np.array(rows_c)
    noise = np.random.default_rng(np.random.SeedSequence([11, seed]))
    ang = np.degrees(q_true) + noise.normal(0, truth.noise_angle_deg, q_true.shape)
    ang[:, 2] = (ang[:, 2] + 180.0) % 360.0 - 180.0
    rates = np.degrees(w_true) + noise.normal(0, truth.noise_rate_dps, w_true.shape) + np.asarray(truth.bias_dps)
    return Run(name, tuple(a for a in AXES if a in free), np.arange(n) * dt_log, q_true, w_true,
               np.round(c * 30.0 / math.pi, 3), ang, rates)


#: the training runs of a rig (Table 9 style: each axis alone, roll-pitch, all three) and the held-out ones
TRAIN = (("roll", ("roll",)), ("pitch", ("pitch",)), ("yaw", ("yaw",)), ("roll_pitch", ("roll", "pitch")),
         ("all_a", AXES), ("all_b", AXES))
VALIDATE = (("val_a", AXES), ("val_b", AXES))


def runs(truth: Truth, seed: int, duration_s: float = 2.0,
         plan: tuple[tuple[str, tuple[str, ...]], ...] = TRAIN + VALIDATE) -> list[Run]:
    """The runs of a rig: each from a random attitude at rest; a run that leaves the limits is
    drawn again (another start and pulse sequence)."""
    out = []
    for j, (name, free) in enumerate(plan):
        for attempt in range(ATTEMPTS):
            rng = np.random.default_rng(np.random.SeedSequence([seed, j, attempt]))
            q0 = [rng.uniform(-10, 10) if "roll" in free else rng.uniform(-3, 3),
                  rng.uniform(-10, 10) if "pitch" in free else rng.uniform(-3, 3), rng.uniform(-170, 170)]
            # a rig that keeps leaving the limits gets shorter runs (down to 60 % of the duration)
            length = duration_s * max(0.6, 1.0 - 0.1 * (attempt // 20))
            run = simulate(truth, free, q0, length, seed * 1000 + j * 100 + attempt, name,
                           hover_rpm=float(rng.uniform(2000.0, 3000.0)))
            if run is not None and _moves(run):
                out.append(run)
                break
        else:
            raise RuntimeError(f"rig {seed}: no run {name} within the limits in {ATTEMPTS} attempts")
    return out


#: runs drawn per planned run before a rig is given up
ATTEMPTS = 100


def _moves(run: Run) -> bool:
    """Every free roll/pitch axis moves 10 deg or more (yaw: 20)."""
    span = np.degrees(np.ptp(run.q_true, axis=0))
    need = {"roll": 10.0, "pitch": 10.0, "yaw": 20.0}
    return all(span[AXES.index(a)] >= need[a] for a in run.free)


def write(folder: Path, truth: Truth, rig_runs: list[Run]) -> tuple[Path, list[Path]]:
    """The runs as rig-log CSVs, a manifest of the training runs (train.toml) and truth.json;
    returns (the manifest, the held-out CSVs)."""
    folder.mkdir(parents=True, exist_ok=True)
    train, held = [], []
    for r in rig_runs:
        path = folder / f"{r.name}.csv"
        path.write_text(r.csv_text())
        (held if r.name.startswith("val") else train).append((path, r))
    lines = []
    for path, r in train:
        lines += ["[[log]]", f'file = "{path.name}"', "free = [" + ", ".join(f'"{a}"' for a in r.free) + "]", ""]
    manifest = folder / "train.toml"
    manifest.write_text("\n".join(lines))
    (folder / "truth.json").write_text(json.dumps(truth.as_dict(), indent=1))
    return manifest, [p for p, _ in held]


def twin_terms(truth: Truth, pitch_inertia: float, arm_m: float, frame_mass_kg: float,
               ring_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> dict[str, float]:
    """The rig's terms as the twin expresses them, on the twin's anchored scale.

    The twin anchors its pitch inertia (frame with rotors, `pitch_inertia`) and its arm length
    and frame mass are fixed, so the equivalent twin has every inertia and torque scaled by
    s = (pitch_inertia + the pitch ring's Iyy) / Iyy (the twin's rings turn with pitch and yaw; an
    ideal gimbal's do not, so the twin's frame takes their share out: `ring_inertia` = (pitch ring
    Iyy, pitch ring Izz, yaw ring Izz) [kg m^2]).  Lag: the rig's is on rotor speed, the twin's on
    thrust and drag (equal for small steps).  Drag: with an open-loop ESC it goes as W^n (the speed
    goes as W^(n/2)), with a speed-regulating one as W^2.  Coulomb friction: tanh-smoothed here, MuJoCo's frictionloss there.
    """
    ixx, iyy, izz, ixz = truth.inertia
    pr_yy, pr_zz, yr_zz = ring_inertia
    s = (pitch_inertia + pr_yy) / iyy
    thrust = s * truth.thrust_at_ref() * truth.arm_m / arm_m
    out = {"inertia_xx": s * ixx, "inertia_zz": s * izz - pr_zz - yr_zz, "inertia_xz": s * ixz,
           "rotor_inertia": s * truth.rotor_inertia, "thrust_exponent": truth.exponent,
           "yaw_drag_arm_ccw": truth.drag_d / truth.thrust_b * arm_m / truth.arm_m,
           "yaw_drag_arm_cw": truth.drag_d / truth.thrust_b * arm_m / truth.arm_m, "pitch_ring_cg_z": 0.0,
           "drag_exponent": 2.0 if truth.esc == "speed" else truth.exponent,
           "motor_tau": truth.tau_s}
    out.update({f"thrust_at_ref_{i + 1}": float(v) for i, v in enumerate(thrust)})
    out.update({f"cg_{a}": s * truth.mass_kg * c / frame_mass_kg for a, c in zip("xyz", truth.cg_m)})
    out.update({f"friction_{a}": s * v for a, v in zip(AXES, truth.coulomb_nm)})
    out.update({f"damping_{a}": s * v for a, v in zip(AXES, truth.viscous_nms)})
    out.update({f"body_damping_{a}": s * v for a, v in zip("xyz", truth.body_damping_nms)})
    return out
