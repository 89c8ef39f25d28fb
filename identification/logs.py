"""Rig logs in one in-memory type, read from CSV or from .mat files through a description.

A .mat log is read through its `[[log]]` description in the schema of
`shared/rig-data/manifest.toml` (variables, columns, units, signs, Euler or body rates,
wrap periods, row spacing, motors-on time): no file needs code of its own.  Units and
signs are converted once, here.  What the real logs need (rig-data README) is done here
too: leading invalid rows dropped, rates folded at +-180 deg/s unfolded with the angle
derivative as a guide, gyro bias estimated over the static second before the motors
start (a CSV log: from the angle increments) and removed, yaw unwrapped, the row spacing the
description gives (not the file's).  Which rows a replay uses is `identification.windows`'
rule.  Bad input is InputError naming the file, field or row.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import scipy.io

from quad3dof.twin import kinematics, logio
from quad3dof.twin.logio import Log
from quad3dof.core.errors import InputError, UnknownKey
from quad3dof.twin.model import AXES
from quad3dof.twin.units import RPM_PER_RAD_S

ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
RATE_UNITS = {"deg/s": math.pi / 180.0, "rad/s": 1.0}
OMEGA_UNITS = {"rad/s": RPM_PER_RAD_S, "rpm": 1.0}  # -> rpm
RATE_QUANTITIES = ("euler_rates", "body_rates")
STATIC_DEG = 0.3  # an axis whose angle spans less than this over the second before motors-on is at rest [deg]
#: the keys of the layout tables (a misspelt key is refused, not ignored)
LAYOUT_KEYS = {"angles": {"var", "columns", "axes", "unit", "sign"},
               "rates": {"var", "columns", "axes", "unit", "sign", "quantity", "wrap_period"},
               "omega": {"var", "columns", "unit", "role", "constant", "confidence", "notes"}}


def _get(mat: dict, var: str, src: str, field: str):
    parts = var.split(".")
    if parts[0] not in mat:
        have = ", ".join(sorted(k for k in mat if not k.startswith("__")))
        raise InputError(f"{src}: {field}.var", f"a variable of the file ({have})", var)
    obj = mat[parts[0]]
    for p in parts[1:]:
        if not hasattr(obj, p):
            raise InputError(f"{src}: {field}.var", "a struct field path that exists in the file", var)
        obj = getattr(obj, p)
    raw = np.asarray(obj)
    if raw.dtype.kind not in "iuf":
        raise InputError(f"{src}: {field}.var", "a real numeric array", f"{var} of type {raw.dtype}"
                         + (f" ({type(obj).__name__})" if raw.dtype.kind == "O" else ""))
    arr = raw.astype(float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.size == 0:
        raise InputError(f"{src}: {field}.var", "a non-empty 2-D numeric array", f"shape {arr.shape}")
    return arr


def _columns(arr: np.ndarray, table: dict, src: str, field: str) -> np.ndarray:
    cols = table.get("columns")
    if not isinstance(cols, list) or not cols or not all(isinstance(c, int) and not isinstance(c, bool) for c in cols):
        raise InputError(f"{src}: {field}.columns", "a list of 0-based column indices", cols)
    if max(cols) >= arr.shape[1] or min(cols) < 0:
        raise InputError(f"{src}: {field}.columns", f"indices below {arr.shape[1]} (the variable's columns)", cols)
    return arr[:, cols]


def _unit(table: dict, units: dict, src: str, field: str) -> float:
    u = table.get("unit")
    if not isinstance(u, str) or u not in units:
        raise InputError(f"{src}: {field}.unit", f"one of {', '.join(units)}", u)
    return units[u]


def _sign(table: dict, src: str, field: str) -> float:
    s = table.get("sign", 1)
    if isinstance(s, bool) or s not in (1, -1):
        raise InputError(f"{src}: {field}.sign", "1 or -1", s)
    return float(s)


def _axes(table: dict, src: str, field: str, n: int) -> list[str]:
    axes = table.get("axes", list(AXES[:n]))
    if not isinstance(axes, list) or len(axes) != n or any(a not in AXES for a in axes) or len(set(axes)) != n:
        raise InputError(f"{src}: {field}.axes", f"{n} distinct names from roll, pitch, yaw (one per column)", axes)
    return axes


def _full(values: np.ndarray, axes: list[str]) -> np.ndarray:
    out = np.zeros((len(values), 3))
    for j, a in enumerate(axes):
        out[:, AXES.index(a)] = values[:, j]
    return out


def unfold_rates(rates: np.ndarray, angles: np.ndarray, dt: float, period: float) -> np.ndarray:
    """Undo the parser's fold of rates into (-period/2, period/2].

    For each sample the candidate rate + k period (k = -1, 0, 1) closest to the angle's
    central-difference derivative is kept; samples below period/4 in magnitude are left
    alone (a fold only happens near period/2, and impacts approach it).
    """
    deriv = np.gradient(angles, dt, axis=0)
    out = rates.copy()
    near = np.abs(rates) > period / 4
    if not np.any(near):
        return out
    cands = rates[None] + period * np.array([-1.0, 0.0, 1.0])[:, None, None]
    choice = np.argmin(np.abs(cands - deriv[None]), axis=0)
    best = np.take_along_axis(cands, choice[None], axis=0)[0]
    out[near] = best[near]
    return out


def _checked_layout(entry: dict, src: str) -> tuple[str, ...]:
    """The free axes of a description whose layout tables are what `read_mat` reads (the first
    field that is not, as an InputError)."""
    free = entry.get("free")
    if not isinstance(free, list) or not free or any(a not in AXES for a in free):
        raise InputError(f"{src}: free", "a list of axes from roll, pitch, yaw", free)
    for key in ("angles", "rates"):
        if not isinstance(entry.get(key), dict):
            raise InputError(f"{src}: [{key}]", "a table describing the variable", "missing")
    for key in LAYOUT_KEYS:
        table = entry.get(key)
        unknown = sorted(set(table) - LAYOUT_KEYS[key]) if isinstance(table, dict) else []
        if unknown:
            raise UnknownKey(f"{src}: {key}.{unknown[0]}", unknown[0], LAYOUT_KEYS[key])
    for key, table in (("drop_leading_invalid", entry), ("omega.constant", entry.get("omega") or {})):
        v = table.get(key.split(".")[-1], True)
        if not isinstance(v, bool):
            raise InputError(f"{src}: {key}", "true or false", v)
    return tuple(a for a in AXES if a in free)


def _check_angle_range(ang: np.ndarray, unit, src: str) -> None:
    """Angles (n, 3) [rad] within the gimbal's limits, or an InputError that asks about the unit."""
    for i, (axis, limit) in enumerate(zip(AXES, logio.ANGLE_LIMITS_DEG)):
        peak = float(np.abs(np.degrees(ang[:, i])).max())
        if peak > limit:
            raise InputError(f"{src}: angles.unit", f"{axis} angles within +-{limit:g} deg",
                             f"{peak / math.degrees(ANGLE_UNITS[unit]):.4g} {unit} (is unit = {unit!r} right?)")


def _row_spacings(entry: dict, src: str) -> tuple[float, float]:
    """The description's nominal and effective row spacing [s] (the effective one: the nominal's)."""
    nominal = entry.get("sample_time_s", 0.02)
    if isinstance(nominal, bool) or not isinstance(nominal, (int, float)) or not nominal > 0:
        raise InputError(f"{src}: sample_time_s", "a row spacing > 0 [s]", nominal)
    dt = entry.get("effective_sample_time_s", nominal)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
        raise InputError(f"{src}: effective_sample_time_s", "a row spacing > 0 [s]", dt)
    return nominal, dt


def _omega(mat, om_t: dict, src: str, rows: int) -> np.ndarray:
    """The rotor commands (rows, 4) [rpm] an `[omega]` table describes (a constant one repeated)."""
    om = _columns(_get(mat, str(om_t.get("var")), src, "omega"), om_t, src, "omega")
    if om.shape[1] != 4:
        raise InputError(f"{src}: omega.columns", "4 columns (rotors 1-4)", om.shape[1])
    if len(om) == 1 or (om_t.get("constant") and len(om) != rows):
        om = np.tile(om[:1], (rows, 1))
    if len(om) != rows:
        raise InputError(f"{src}: omega.var", f"as many rows as the angles ({rows})", len(om))
    omega = om * _unit(om_t, OMEGA_UNITS, src, "omega")
    lo, hi = logio.OMEGA_PLAUSIBLE_RPM
    bad = np.flatnonzero(np.any((omega != 0) & ((omega < lo) | (omega > hi)), axis=1))
    if bad.size:
        v = float(omega[bad[0]][(omega[bad[0]] != 0) & ((omega[bad[0]] < lo) | (omega[bad[0]] > hi))][0])
        hint = f" (is omega.unit = {om_t.get('unit')!r} right?)" if v > 0 else ""
        raise InputError(f"{src}: omega, row {bad[0]}", f"rotor commands of 0 or {lo:g} to {hi:g} rpm",
                         f"{v:.6g} rpm{hint}")
    return omega


def _resting_bias(t: np.ndarray, ang: np.ndarray, rate: np.ndarray, motors_on_s: float) -> np.ndarray:
    """The gyro bias (3,) [rate unit]: the mean rate over the second before motors-on on each axis
    whose angle did not move then (resting), else 0."""
    static = (t >= motors_on_s - 1.0) & (t < motors_on_s)
    resting = np.count_nonzero(static) >= 10
    still = np.ptp(np.degrees(ang[static]), axis=0) < STATIC_DEG if resting else np.zeros(3, bool)
    return np.where(still, rate[static].mean(axis=0) if np.any(static) else 0.0, 0.0)


def read_mat(entry: dict, base_dir: Path | str, where: str | None = None) -> Log:
    """Read a .mat log through its description (a `[[log]]` table of the manifest schema).

    Args:
        entry: the description: file, free, sample_time_s, motors_on_s, leading rows,
            [angles], [rates], optional [omega] and [reference].
        base_dir: folder the description's `file` is relative to.
        where: how to name the entry in messages (default: its file).
    """
    file = entry.get("file")
    if not isinstance(file, str):
        raise InputError(f"{where or 'log description'}: file", "a path to a .mat file", file)
    path = Path(base_dir) / file
    src = where or str(path)
    try:
        mat = scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except FileNotFoundError:
        raise InputError(f"{src}: file", "an existing .mat file", str(path)) from None
    except Exception as exc:  # noqa: BLE001 - a damaged file raises anything (IndexError, MatReadError, ...)
        raise InputError(str(path), "a readable MATLAB .mat file (v5/v7)",
                         f"{type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'truncated or damaged'}") from None
    free_t = _checked_layout(entry, src)
    ang_t, rate_t = entry["angles"], entry["rates"]
    ang = _columns(_get(mat, str(ang_t.get("var")), src, "angles"), ang_t, src, "angles")
    rate = _columns(_get(mat, str(rate_t.get("var")), src, "rates"), rate_t, src, "rates")
    if len(ang) != len(rate):
        raise InputError(f"{src}: rates.var", f"as many rows as the angles ({len(ang)})", len(rate))
    ang = ang * _unit(ang_t, ANGLE_UNITS, src, "angles") * _sign(ang_t, src, "angles")
    rate_scale = _unit(rate_t, RATE_UNITS, src, "rates")
    rate = rate * rate_scale * _sign(rate_t, src, "rates")
    quantity = rate_t.get("quantity", "euler_rates")
    if quantity not in RATE_QUANTITIES:
        raise InputError(f"{src}: rates.quantity", f"one of {', '.join(RATE_QUANTITIES)}", quantity)
    ang = _full(ang, _axes(ang_t, src, "angles", ang.shape[1]))
    rate = _full(rate, _axes(rate_t, src, "rates", rate.shape[1]))
    omega = _omega(mat, entry["omega"], src, len(ang)) if isinstance(entry.get("omega"), dict) else None
    for name, arr in (("angles", ang), ("rates", rate), ("omega", omega)):
        if arr is not None and not np.all(np.isfinite(arr)):
            row = int(np.argmax(~np.isfinite(arr).all(axis=1)))
            raise InputError(f"{src}: {name}, row {row}", "finite numbers", "NaN or Inf")
    _check_angle_range(ang, ang_t.get("unit"), src)
    nominal, dt = _row_spacings(entry, src)
    drop = entry.get("leading_invalid_rows", 0) if entry.get("drop_leading_invalid", True) else 0
    if isinstance(drop, bool) or not isinstance(drop, int) or drop < 0 or drop >= len(ang) - 2:
        raise InputError(f"{src}: leading_invalid_rows", f"0 to {len(ang) - 3}", drop)
    rows = np.arange(len(ang))[drop:]
    t = rows * float(dt)
    ang, rate = ang[drop:], rate[drop:]
    omega = None if omega is None else omega[drop:]
    ang[:, 2] = np.unwrap(ang[:, 2])
    period = rate_t.get("wrap_period")
    if period is not None:
        if not isinstance(period, (int, float)) or not period > 0:
            raise InputError(f"{src}: rates.wrap_period", "a positive period in the rates' unit", period)
        rate = unfold_rates(rate, ang, float(dt), float(period) * rate_scale)
    motors_on = entry.get("motors_on_s", 0.0)
    if isinstance(motors_on, bool) or not isinstance(motors_on, (int, float)) or motors_on < 0:
        raise InputError(f"{src}: motors_on_s", "a time >= 0 [s]", motors_on)
    if motors_on > (len(ang) + drop - 1) * float(nominal):
        raise InputError(f"{src}: motors_on_s", f"a time within the log (0 to {(len(ang) + drop - 1) * nominal:g} s "
                         f"at sample_time_s = {nominal:g})", motors_on)
    motors_on_t = float(motors_on) / float(nominal) * float(dt)  # model-clock events happen at a row
    bias = _resting_bias(t, ang, rate, motors_on_t)
    rate = rate - bias
    mix = logio.unit_mismatch(t, ang, rate if quantity == "euler_rates" else kinematics.euler_rates_rows(ang, rate))
    if mix is not None:
        i, k = mix
        raise InputError(f"{src}: angles.unit / rates.unit", f"a {AXES[i]} angle derivative and rate that agree "
                         f"within a factor of {logio.UNIT_RATIO_LIMIT:g}", f"a derivative {k:.3g} times the rate "
                         f"(angles.unit = {ang_t.get('unit')!r}, rates.unit = {rate_t.get('unit')!r}: is one wrong?)")
    window = (0, len(t))  # the whole log; a manifest's window_s narrows it (identification.windows)
    ref = None
    return Log(source=src, t_s=t, attitude=ang, rates=rate, rate_kind=quantity, omega_rpm=omega, free=free_t,
               motors_on_s=motors_on_t, window=window, rate_bias=bias, ref=ref, description=dict(entry))


def read_csv(path: Path | str, free: tuple[str, ...] = AXES, window_s: tuple[float, float] | None = None) -> Log:
    """A CSV rig log (conventions.md schema: body rates, commanded rpm); all axes free by
    default, yaw unwrapped, the gyro bias estimated from the angle increments
    (`bias_from_increments`: a CSV log has no static second before its motors start) and removed."""
    raw = logio.read_csv(path)
    att = raw.attitude.copy()
    att[:, 2] = np.unwrap(att[:, 2])
    window = raw.window if window_s is None else _window_rows(raw.t_s, window_s, str(path))
    bias = bias_from_increments(raw.t_s, att, raw.rates, raw.rate_kind)
    return dataclasses.replace(raw, attitude=att, free=free, window=window, rates=raw.rates - bias, rate_bias=bias)


def bias_from_increments(t_s: np.ndarray, attitude: np.ndarray, rates: np.ndarray, kind: str) -> np.ndarray:
    """The constant gyro bias b (3,) [rad/s, in the rates' own axes] with which the integrated
    rates reproduce the log's angle increments: the integral of the Euler rates of (rates - b)
    over the log equals attitude[-1] - attitude[0] (rig README: integrated, the rates reproduce
    the increments).  Over a 2 s log at the AHRS's noise this pins b to about 0.05 deg/s."""
    if len(t_s) < 3:
        return np.zeros(3)
    if kind == "euler_rates":
        m = np.broadcast_to(np.eye(3), (len(t_s), 3, 3))
        euler = rates
    else:  # the Euler rates are linear in the body rates: euler = m @ pqr
        m = np.stack([kinematics.euler_rates_rows(attitude, np.tile(e, (len(t_s), 1))) for e in np.eye(3)], axis=2)
        euler = kinematics.euler_rates_rows(attitude, rates)
    lhs = np.trapezoid(m, t_s, axis=0)
    rhs = np.trapezoid(euler, t_s, axis=0) - (attitude[-1] - attitude[0])
    try:
        return np.linalg.solve(lhs, rhs)
    except np.linalg.LinAlgError:
        return np.zeros(3)


def _window_rows(t_s: np.ndarray, window_s, src: str) -> tuple[int, int]:
    if (not isinstance(window_s, (list, tuple)) or len(window_s) != 2
            or not all(isinstance(v, (int, float)) for v in window_s) or not window_s[0] < window_s[1]):
        raise InputError(f"{src}: window_s", "[t0, t1] with t0 < t1 [s]", window_s)
    a, b = int(np.searchsorted(t_s, window_s[0])), int(np.searchsorted(t_s, window_s[1]))
    if b - a < 3:
        raise InputError(f"{src}: window_s", f"a window with at least 3 rows inside [{t_s[0]}, {t_s[-1]}] s", window_s)
    return a, b


def with_window(log: Log, window_s) -> Log:
    """The log with an explicit fit window [t0, t1] [s]."""
    return dataclasses.replace(log, window=_window_rows(log.t_s, window_s, log.source))
