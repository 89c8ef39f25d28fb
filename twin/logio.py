"""The rig-log CSV schema (conventions.md): writing a trajectory, reading a log.

Columns: t_s, phi_deg, theta_deg, psi_deg, p_dps, q_dps, r_dps, omega1_rpm .. omega4_rpm,
optional phi_ref_deg, theta_ref_deg, psi_ref_deg and any other column (kept, not
required).  Angles and rates are the AHRS measurement (yaw wrapped), rotor columns the
commanded speeds sent to the ESCs.  Numbers are written with 9 significant digits, so a
round trip is exact to that precision and equal runs give equal bytes.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from pathlib import Path

import numpy as np

from quad3dof.twin import kinematics
from quad3dof.core.errors import InputError
from quad3dof.twin.loop import Trajectory
from quad3dof.twin.units import DEG_PER_RAD
from quad3dof.twin.variants import AXES

REQUIRED = ("t_s", "phi_deg", "theta_deg", "psi_deg", "p_dps", "q_dps", "r_dps",
            "omega1_rpm", "omega2_rpm", "omega3_rpm", "omega4_rpm")
REFERENCE = ("phi_ref_deg", "theta_ref_deg", "psi_ref_deg")
TWIN_EXTRA = ("phi_true_deg", "theta_true_deg", "psi_true_deg", "p_true_dps", "q_true_dps", "r_true_dps",
              "omega1_actual_rpm", "omega2_actual_rpm", "omega3_actual_rpm", "omega4_actual_rpm",
              "u_roll_nm", "u_pitch_nm", "u_yaw_nm", "saturated")


# Plausibility limits of a log's numbers (bad-input detection, README "Bad input").
ANGLE_LIMITS_DEG = (180.0, 90.0, 360.0)  # max |phi|, |theta| (ZYX Euler), |psi| (wrapped or [0, 360)) [deg]
#: a rotor command is 0 (motors off) or inside this range [rpm].  The rig's ESCs take 1300 to
#: 6000 rpm: the same speeds in rad/s (136 to 628) fall below the range, and rpm read as rad/s
#: (x 9.55: 12400 rpm and up) above it.
OMEGA_PLAUSIBLE_RPM = (700.0, 12000.0)
GAP_FACTOR = 1.5  # a row spacing above GAP_FACTOR times the median spacing is a gap (missing rows)
#: degrees vs radians (and deg/s vs rad/s): over an axis whose angle derivative and logged
#: rate agree in shape (correlation >= UNIT_MIN_CORRELATION), the least-squares factor
#: derivative = k * rate must lie within UNIT_RATIO_LIMIT of 1.  A unit mix-up makes it
#: 57.3 (or 1/57.3); the real rig logs give 0.45 to 1.05.  Angles and rates both in radians
#: under degree headers cannot be told apart from a gentle log in degrees and are not detected.
UNIT_RATIO_LIMIT = 10.0
UNIT_MIN_CORRELATION = 0.8


def unit_mismatch(t_s: np.ndarray, attitude: np.ndarray, euler_dot: np.ndarray) -> tuple[int, float] | None:
    """(axis, k) of the first axis whose angle derivative is k times its Euler rate with k
    outside [1/UNIT_RATIO_LIMIT, UNIT_RATIO_LIMIT] (a degrees/radians mix-up), else None."""
    if len(t_s) < 5:
        return None
    ang = attitude.copy()
    ang[:, 2] = np.unwrap(ang[:, 2])
    deriv = np.gradient(ang, t_s, axis=0)
    for i in range(3):
        d, r = deriv[:, i], euler_dot[:, i]
        if not (np.std(d) > 0 and np.std(r) > 0 and np.all(np.isfinite(d)) and np.all(np.isfinite(r))):
            continue
        if not np.corrcoef(d, r)[0, 1] >= UNIT_MIN_CORRELATION:
            continue
        k = float(d @ r / (r @ r))
        if not 1.0 / UNIT_RATIO_LIMIT <= k <= UNIT_RATIO_LIMIT:
            return i, k
    return None


#: rows formatted by one `%` operation: enough that the per-call cost vanishes, few enough that
#: a chunk's Python floats stay small (4096 rows x 28 columns, about 4 MB).
CSV_CHUNK_ROWS = 4096


def csv_rows(table: np.ndarray) -> str:
    """Rows of a (n, m) table as CSV lines, every value exactly as f"{v:.9g}" writes it.

    `"%.9g" % v` and `format(v, ".9g")` are the same routine (CPython's PyOS_double_to_string,
    correctly rounded, "nan", "inf", "-0", exponents as "1e-05"), so one `%` over a chunk of
    rows gives the bytes of the per-value loop without a Python call per value.
    """
    table = np.asarray(table, dtype=float)
    if table.ndim != 2:
        raise ValueError(f"csv_rows: a (n, m) table, got shape {table.shape}")
    n, m = table.shape
    if m == 0:
        return "\n" * n
    line = ",".join(["%.9g"] * m) + "\n"
    parts = []
    for i in range(0, n, CSV_CHUNK_ROWS):
        block = table[i:i + CSV_CHUNK_ROWS]
        parts.append((line * len(block)) % tuple(block.ravel().tolist()))
    return "".join(parts)


def trajectory_csv(traj: Trajectory) -> str:
    """The trajectory as CSV text in the rig-log schema (plus the twin's own columns)."""
    cols = [traj.t_s[:, None], traj.measured * DEG_PER_RAD, traj.omega_cmd_rpm, traj.ref * DEG_PER_RAD,
            traj.state * DEG_PER_RAD, traj.omega_rpm, traj.torque_cmd_nm, traj.saturated[:, None].astype(float)]
    table = np.hstack(cols)
    return ",".join(REQUIRED + REFERENCE + TWIN_EXTRA) + "\n" + csv_rows(table)


@dataclasses.dataclass(frozen=True)
class Log:
    """A rig log in SI units and physical signs (the one log type: CSV logs, manifest-described
    .mat logs and the twin's own runs all read into it).

    Attributes:
        source: the file (and the description entry it was read with).
        t_s: times (n,) [s], strictly increasing.
        attitude: (phi, theta, psi) (n, 3) [rad]; locked axes as logged.
        rates: rates (n, 3) [rad/s], gyro bias removed; see `rate_kind`.
        rate_kind: "euler_rates" (phi_dot, theta_dot, psi_dot) or "body_rates" (p, q, r).
        omega_rpm: rotor commands (n, 4) [rpm], or None when the log has none.
        free: the free axes, roll-pitch-yaw order.
        motors_on_s: when the rotor commands reach the ESCs [s] (0: from the start).
        window: (start, stop) row range to fit: after leaving a stop, before reaching one.
        rate_bias: the removed gyro bias per axis (3,) [rad/s].
        ref: set-points (n, 3) [rad] or None.
        description: the manifest entry it was read with (controller, reference, ...), or None.
        extra: a CSV log's other columns by name [file units].
    """

    source: str
    t_s: np.ndarray
    attitude: np.ndarray
    rates: np.ndarray
    rate_kind: str
    omega_rpm: np.ndarray | None
    free: tuple[str, ...]
    motors_on_s: float
    window: tuple[int, int]
    rate_bias: np.ndarray
    ref: np.ndarray | None = None
    description: dict | None = None
    extra: dict = dataclasses.field(default_factory=dict)

    @property
    def sample_time_s(self) -> float:
        """Row spacing [s]."""
        return float(self.t_s[1] - self.t_s[0]) if len(self.t_s) > 1 else 0.0

    def body_rates(self) -> np.ndarray:
        """(p, q, r) (n, 3) [rad/s], whatever the log holds."""
        return kinematics.body_rates_rows(self.attitude, self.rates) if self.rate_kind == "euler_rates" else self.rates

    def to_csv_text(self) -> str:
        """The log in the rig-log CSV schema (deg, deg/s, rpm; body rates; yaw wrapped)."""
        om = self.omega_rpm if self.omega_rpm is not None else np.full((len(self.t_s), 4), np.nan)
        yaw = (np.degrees(self.attitude[:, 2]) + 180.0) % 360.0 - 180.0
        cols = [self.t_s[:, None], np.degrees(self.attitude[:, :2]), yaw[:, None], np.degrees(self.body_rates()), om]
        header = list(REQUIRED)
        if self.ref is not None:
            cols.append(np.degrees(self.ref))
            header += list(REFERENCE)
        table = np.hstack(cols)
        lines = [",".join(header)]
        lines += [",".join(f"{v:.9g}" for v in row) for row in table]
        return "\n".join(lines) + "\n"


def read_csv(path: Path | str) -> Log:
    """Read a CSV rig log, refusing anything malformed with InputError (file, row, column)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark (spreadsheet export) is not part of t_s
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), "a readable UTF-8 CSV rig log", type(exc).__name__) from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or not any(cell.strip() for cell in rows[0]):
        raise InputError(str(path), "a header row with columns " + ", ".join(REQUIRED), "an empty file")
    header = [h.strip() for h in rows[0]]
    dupes = sorted({h for h in header if header.count(h) > 1})
    if dupes:
        raise InputError(f"{path}: header", "unique column names", ", ".join(dupes))
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise InputError(f"{path}: header", f"column {missing[0]} (required: {', '.join(REQUIRED)})",
                         "missing (the header has: " + ", ".join(header) + ")")
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    if not body:
        raise InputError(str(path), "at least one data row", "none")
    data = np.empty((len(body), len(header)))
    for i, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise InputError(f"{path}: row {i}", f"{len(header)} cells", len(row))
        for j, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise InputError(f"{path}: row {i}, column {header[j]}", "a number", cell) from None
            if not math.isfinite(v):
                raise InputError(f"{path}: row {i}, column {header[j]}", "a finite number", cell)
            data[i - 2, j] = v
    col = {h: data[:, j] for j, h in enumerate(header)}
    t = col["t_s"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 3
        raise InputError(f"{path}: row {i}, column t_s", "time strictly increasing",
                         f"{t[i - 2]} after {t[i - 3]}")
    if len(t) < 2:
        raise InputError(str(path), "at least two data rows (one row gives no sample time)", len(t))
    med = float(np.median(dt))
    if np.any(dt > GAP_FACTOR * med):
        i = int(np.argmax(dt > GAP_FACTOR * med)) + 3
        raise InputError(f"{path}: row {i}, column t_s", f"evenly spaced rows (one every {med:.6g} s, one per "
                         "controller tick)", f"a gap of {dt[i - 3]:.6g} s after t = {t[i - 3]:.6g} s (missing rows?)")
    for name, limit in zip(("phi_deg", "theta_deg", "psi_deg"), ANGLE_LIMITS_DEG):
        bad = np.flatnonzero(np.abs(col[name]) > limit)
        if bad.size:
            raise InputError(f"{path}: row {bad[0] + 2}, column {name}", f"an angle within +-{limit:g} deg",
                             float(col[name][bad[0]]))
    lo, hi = OMEGA_PLAUSIBLE_RPM
    for k in range(1, 5):
        w = col[f"omega{k}_rpm"]
        bad = np.flatnonzero((w != 0) & ((w < lo) | (w > hi)))
        if bad.size:
            v = float(w[bad[0]])
            hint = " (rad/s instead of rpm?)" if 0 < v < lo else (" (rpm given as rad/s?)" if v > hi else "")
            raise InputError(f"{path}: row {bad[0] + 2}, column omega{k}_rpm",
                             f"a rotor command of 0 or {lo:g} to {hi:g} rpm", f"{v:g}{hint}")
    deg = np.column_stack([col["phi_deg"], col["theta_deg"], col["psi_deg"]])
    pqr = np.radians(np.column_stack([col["p_dps"], col["q_dps"], col["r_dps"]]))
    mix = unit_mismatch(t, np.radians(deg), kinematics.euler_rates_rows(np.radians(deg), pqr))
    if mix is not None:
        axis, factor = mix
        ang, rate = ("phi_deg", "theta_deg", "psi_deg")[axis], ("p_dps", "q_dps", "r_dps")[axis]
        raise InputError(f"{path}: column {ang if factor < 1 else rate}",
                         f"degrees and deg/s (the derivative of {ang} matching {rate} within a factor of "
                         f"{UNIT_RATIO_LIMIT:g})", f"a derivative {factor:.3g} times the rate"
                         + (f" ({ang} in radians, or t_s not in seconds?)" if factor < 1
                            else f" ({rate} in rad/s, or t_s not in seconds?)"))
    ref = np.radians(np.column_stack([col[c] for c in REFERENCE])) if all(c in col for c in REFERENCE) else None
    known = set(REQUIRED) | (set(REFERENCE) if ref is not None else set())
    return Log(source=str(path), t_s=t, attitude=np.radians(deg), rates=pqr, rate_kind="body_rates",
               omega_rpm=np.column_stack([col[f"omega{i}_rpm"] for i in range(1, 5)]), free=AXES, motors_on_s=0.0,
               window=(0, len(t)), rate_bias=np.zeros(3), ref=ref,
               extra={h: col[h] for h in header if h not in known})
