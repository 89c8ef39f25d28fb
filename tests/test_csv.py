"""The trajectory CSV: the chunked writer gives the bytes of a per-value f"{v:.9g}" loop."""

from __future__ import annotations

import dataclasses
import io
import struct

import numpy as np

from quad3dof.twin import logio, loop
from quad3dof.twin.ahrs import AhrsConfig

from support import rig

#: values whose text is easy to get wrong: signed zeros and NaNs, infinities, integers (no
#: ".0"), 9-digit ties, subnormals, the largest and smallest doubles, exponent edges of %g.
EDGE_VALUES = (0.0, -0.0, 1.0, -1.0, 2.0, 1e16, 123456789.0, 1234567885.0, 1234567895.0, 0.1, 1 / 3,
               -2 / 3, 1e-4, 9.9999999995e-5, 1e-5, 999999999.0, 999999999.5, 1e9, 1e-300, -1e300,
               5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, -1.7976931348623157e308,
               np.inf, -np.inf, np.nan, -np.nan, struct.unpack("<d", struct.pack("<Q", 0xFFF8000000000001))[0],
               3000.0000000001, 2999.9999999999, 0.5, 2.5e-7, 1e21, 1.5e-310)


def _reference_csv(traj: loop.Trajectory) -> str:
    """The writer as it was: one f"{v:.9g}" per value, over numpy rows."""
    cols = [traj.t_s[:, None], traj.measured * logio.DEG_PER_RAD, traj.omega_cmd_rpm, traj.ref * logio.DEG_PER_RAD,
            traj.state * logio.DEG_PER_RAD, traj.omega_rpm, traj.torque_cmd_nm, traj.saturated[:, None].astype(float)]
    out = io.StringIO()
    out.write(",".join(logio.REQUIRED + logio.REFERENCE + logio.TWIN_EXTRA) + "\n")
    for row in np.hstack(cols):
        out.write(",".join(f"{v:.9g}" for v in row) + "\n")
    return out.getvalue()


def _short_run() -> loop.Trajectory:
    r = rig("nominal")
    plan = loop.RunPlan(duration_s=0.4, rate_hz=50.0, attitude0_deg=(3.0, -2.0, 5.0), ahrs=AhrsConfig(), seed=5,
                        record_poses=False)
    return loop.simulate(r, plan, loop.Playback([[2000.0, 2100.0, 2200.0, 2300.0]]))


def test_csv_of_a_run_with_edge_values_has_the_bytes_of_the_per_value_loop():
    traj = _short_run()
    rng = np.random.default_rng(7)
    n = len(traj.t_s)
    edge = np.array(EDGE_VALUES, dtype=float)
    # edge values in every numeric column, and random doubles over the whole exponent range
    measured = traj.measured.copy()
    measured[:, :] = rng.choice(edge, size=measured.shape)
    state = np.ldexp(rng.standard_normal(traj.state.shape), rng.integers(-1074, 1024, traj.state.shape))
    omega = traj.omega_cmd_rpm.copy()
    omega.flat[: len(edge)] = edge
    torque = rng.standard_normal(traj.torque_cmd_nm.shape) * 10.0 ** rng.integers(-12, 12, traj.torque_cmd_nm.shape)
    saturated = np.arange(n) % 3 == 0
    odd = dataclasses.replace(traj, measured=measured, state=state, omega_cmd_rpm=omega, torque_cmd_nm=torque,
                              saturated=saturated, t_s=traj.t_s * 1.0000001)
    with np.errstate(over="ignore"):  # 1.8e308 deg/rad overflows to inf, in both writers alike
        for t in (traj, odd):
            assert logio.trajectory_csv(t) == _reference_csv(t)
        fields = set(logio.trajectory_csv(odd).replace("\n", ",").split(","))
    assert {"-0", "0", "1", "nan", "inf", "-inf", "4.94065646e-324", "1.23456788e+09", "1e-05"} <= fields
    assert "-nan" not in fields  # C printf writes a NaN with the sign bit as -nan; Python does not


def test_csv_rows_matches_format_per_value_for_every_edge_value_and_across_chunks():
    edge = np.array(EDGE_VALUES, dtype=float)
    table = np.resize(edge, (logio.CSV_CHUNK_ROWS + 3, 5))  # more rows than one chunk
    ref = "".join(",".join(f"{v:.9g}" for v in row) + "\n" for row in table)
    assert logio.csv_rows(table) == ref
    assert logio.csv_rows(np.empty((0, 4))) == ""
    for v in edge:
        assert logio.csv_rows(np.array([[v]])) == f"{v:.9g}\n" == f"{float(v):.9g}\n"
