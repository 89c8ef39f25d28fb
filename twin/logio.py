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

from quad3dof.twin.errors import InputError
from quad3dof.twin.loop import Trajectory
from quad3dof.twin.units import DEG_PER_RAD

REQUIRED = ("t_s", "phi_deg", "theta_deg", "psi_deg", "p_dps", "q_dps", "r_dps",
            "omega1_rpm", "omega2_rpm", "omega3_rpm", "omega4_rpm")
REFERENCE = ("phi_ref_deg", "theta_ref_deg", "psi_ref_deg")
TWIN_EXTRA = ("phi_true_deg", "theta_true_deg", "psi_true_deg", "p_true_dps", "q_true_dps", "r_true_dps",
              "omega1_actual_rpm", "omega2_actual_rpm", "omega3_actual_rpm", "omega4_actual_rpm",
              "u_roll_nm", "u_pitch_nm", "u_yaw_nm", "saturated")


def _fmt(v: float) -> str:
    return f"{v:.9g}"


def trajectory_csv(traj: Trajectory) -> str:
    """The trajectory as CSV text in the rig-log schema (plus the twin's own columns)."""
    cols = [traj.t_s[:, None], traj.measured * DEG_PER_RAD, traj.omega_cmd_rpm, traj.ref * DEG_PER_RAD,
            traj.state * DEG_PER_RAD, traj.omega_rpm, traj.torque_cmd_nm, traj.saturated[:, None].astype(float)]
    table = np.hstack(cols)
    out = io.StringIO()
    out.write(",".join(REQUIRED + REFERENCE + TWIN_EXTRA) + "\n")
    for row in table:
        out.write(",".join(_fmt(v) for v in row) + "\n")
    return out.getvalue()


@dataclasses.dataclass(frozen=True)
class RigLog:
    """A log in SI units.

    Attributes:
        source: the file it came from.
        t_s: times (n,) [s], strictly increasing.
        attitude: (phi, theta, psi) (n, 3) [rad], yaw as logged (wrapped).
        rates: (p, q, r) (n, 3) [rad/s].
        omega_rpm: commanded rotor speeds (n, 4) [rpm].
        ref: set-points (n, 3) [rad] or None.
        extra: other columns by name [file units].
    """

    source: str
    t_s: np.ndarray
    attitude: np.ndarray
    rates: np.ndarray
    omega_rpm: np.ndarray
    ref: np.ndarray | None
    extra: dict

    @property
    def sample_time_s(self) -> float:
        """Median row spacing [s]."""
        return float(np.median(np.diff(self.t_s))) if len(self.t_s) > 1 else 0.0


def read_csv(path: Path | str) -> RigLog:
    """Read a CSV rig log, refusing anything malformed with InputError (file, row, column)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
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
        raise InputError(f"{path}: header", f"column {missing[0]} (required: {', '.join(REQUIRED)})", "missing")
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
    deg = np.column_stack([col["phi_deg"], col["theta_deg"], col["psi_deg"]])
    ref = np.radians(np.column_stack([col[c] for c in REFERENCE])) if all(c in col for c in REFERENCE) else None
    known = set(REQUIRED) | (set(REFERENCE) if ref is not None else set())
    return RigLog(
        source=str(path), t_s=t, attitude=np.radians(deg),
        rates=np.radians(np.column_stack([col["p_dps"], col["q_dps"], col["r_dps"]])),
        omega_rpm=np.column_stack([col[f"omega{i}_rpm"] for i in range(1, 5)]), ref=ref,
        extra={h: col[h] for h in header if h not in known})
