"""Paper Table 9's identification scenarios run on the MuJoCo twin (locked-axis variants).

Each scenario holds constant rotor commands from an initial attitude; the twin's true
trajectory becomes a Log (body rates, commanded rpm) that `identify` fits exactly like a
rig log.  On the `ideal` variant without noise the fit must return the model's analytic
Gamma.
"""

from __future__ import annotations

import numpy as np

from quad3dof.identification.logs import Log
from quad3dof.twin import loop, model
from quad3dof.twin.ahrs import AhrsConfig

#: Table 9: (name, free axes, initial (roll, pitch, yaw) [deg], rotor commands [rpm]).
TABLE9 = (
    ("I-roll", ("roll",), (38.0, 0.0, 0.0), (2000.0, 2000.0, 2000.0, 3400.0)),
    ("I-pitch", ("pitch",), (0.0, -15.0, 0.0), (3700.0, 2000.0, 2000.0, 2000.0)),
    ("I-yaw", ("yaw",), (0.0, 0.0, -75.0), (2000.0, 3300.0, 2000.0, 3300.0)),
    ("II-roll-pitch", ("roll", "pitch"), (8.0, -5.0, 0.0), (1700.0, 3800.0, 2400.0, 1700.0)),
    ("III-all", ("roll", "pitch", "yaw"), (8.0, -3.0, -146.0), (1700.0, 3800.0, 2400.0, 1700.0)),
)
DURATION_S = 1.0  # [s]; each run's window ends before roll or pitch pass WINDOW_LIMIT_DEG
WINDOW_LIMIT_DEG = 60.0  # far from the ZYX gimbal lock at 90 deg pitch
RATE_HZ = 100.0


def run_table9(variant: str = "ideal", duration_s: float = DURATION_S, rate_hz: float = RATE_HZ) -> list[Log]:
    """The five Table 9 runs on a variant (locked axes per scenario), as logs."""
    out = []
    for name, free, x0, cmd in TABLE9:
        rig = model.build(variant, free=free)
        roll0, pitch0, yaw0 = (v if a in free else 0.0 for v, a in zip(x0, model.AXES))
        plan = loop.RunPlan(duration_s=duration_s, rate_hz=rate_hz, attitude0_deg=(roll0, pitch0, yaw0), omega0_rpm=cmd,
                            ahrs=AhrsConfig.noiseless(), record_poses=False)
        n = plan.n_ticks()
        try:
            traj = loop.simulate(rig, plan, loop.Playback(np.tile(cmd, (n, 1))))
        except loop.DivergedRun as exc:  # gimbal lock after the window: keep what came before
            traj = exc.trajectory
        att = traj.state[:, :3].copy()
        over = np.flatnonzero(np.abs(np.degrees(att[:, :2])).max(axis=1) > WINDOW_LIMIT_DEG)
        n = int(over[0]) if over.size else len(att)
        out.append(Log(source=f"twin:{variant}:{name}", t_s=traj.t_s, attitude=att, rates=traj.state[:, 3:].copy(),
                       rate_kind="body_rates", omega_rpm=traj.omega_cmd_rpm.copy(), free=free, motors_on_s=0.0,
                       window=(0, n), rate_bias=np.zeros(3)))
    return out


__all__ = ["TABLE9", "run_table9"]
