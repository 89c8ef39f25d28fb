"""The fault matrix: faults x severities x controllers on the nominal twin.

Every cell is the regulation scenario (hold zero from 10 deg roll, -8 deg pitch, 20 deg
yaw, AHRS noise, seed 1) with one fault that starts at FAULT_START_S, after the
transient.  The error at a tick is the largest |attitude error| over roll, pitch and yaw
[deg] (yaw wrapped).  From the fault start to the end of the run:

- lost: the run diverged, or the error exceeded LOST_DEG; declared at the first such tick
  (reported as seconds after the fault start);
- held: the error stayed below HELD_DEG and was back below RECOVERED_DEG by the end;
- degraded: anything else.

Recovery time: from the fault end until the error stays below RECOVERED_DEG to the end of
the run (None: not back by the end).  Peak and RMS of the error are over the same span.
Cells run in any number of processes; each cell's seed is the base seed, so the table does
not depend on --jobs, and the files hold no timing (same seed, same bytes).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import math

import numpy as np

from quad3dof.control import designs
from quad3dof.control.base import TorqueCommander
from quad3dof.scenarios import batch, loader
from quad3dof.twin import faults as faultlib
from quad3dof.twin import loop, metrics, model
from quad3dof.core.errors import InputError
from quad3dof.twin.mixer import Mixer

FAULT_START_S = 10.0
DEFAULT_DURATION_S = 25.0
LOST_DEG = 30.0
HELD_DEG = 5.0
RECOVERED_DEG = 1.0
MAX_DURATION_S = 3600.0  # a longer cell is a typo (and its arrays would not fit in memory)
LEVELS = ("low", "medium", "high")
MAIN_CONTROLLERS = ("lqir-dg", "lqir", "lqr", "pid", "adrc", "dobc")
BASE_SCENARIO = "regulation"

#: per kind: the target, and (severity, duration_s) of the low, medium and high levels.  The rotor
#: levels are set against the identified rig's trim on the regulation scenario while the faults act
#: (`nominal`, hover 3500 rpm, 10-15 s): rotor 1's command there is 3858-4098 rpm over the six
#: controllers (lqr lowest, lqir highest), so rotor 1 stuck at 3800 rpm is just under every trim, at
#: hover and at 3000 rpm far under it; the largest command offset from hover is 372 rpm for lqr and
#: 433-627 rpm for the others, so an ESC range of hover +- 350 / 330 / 300 rpm binds for every one
#: (a wider range leaves lqr's and pid's runs alone: the fault would have no effect).
#: tests/test_faults.py::test_the_rotor_levels_follow_the_rigs_trim holds them to the trims.
MATRIX: dict[str, tuple[dict, tuple[tuple[float, float], ...]]] = {
    "rotor-thrust-loss": ({"rotor": 1}, ((0.1, 5.0), (0.3, 5.0), (1.0, 5.0))),
    "rotor-stuck": ({"rotor": 1}, ((3800.0, 5.0), (3500.0, 5.0), (3000.0, 5.0))),
    "rotor-saturation": ({}, ((350.0, 5.0), (330.0, 5.0), (300.0, 5.0))),
    "latency": ({}, ((1, 5.0), (3, 5.0), (8, 5.0))),
    "jitter": ({}, ((1, 5.0), (3, 5.0), (8, 5.0))),
    "ahrs-noise-burst": ({}, ((0.5, 5.0), (2.0, 5.0), (5.0, 5.0))),
    "ahrs-frozen": ({}, ((1.0, 0.2), (1.0, 1.0), (1.0, 3.0))),
    "ahrs-dropout": ({}, ((0.3, 5.0), (0.6, 5.0), (0.9, 5.0))),
    "ahrs-corrupt": ({}, ((0.3, 5.0), (0.6, 5.0), (0.9, 5.0))),
    "ahrs-slow": ({}, ((2, 5.0), (5, 5.0), (10, 5.0))),
    "gyro-bias": ({}, ((2.0, 5.0), (10.0, 5.0), (30.0, 5.0))),
    "gyro-scale": ({}, ((0.2, 5.0), (0.5, 5.0), (1.0, 5.0))),
    "ahrs-nan": ({}, ((0.1, 5.0), (0.5, 5.0), (1.0, 5.0))),
    "torque-pulse": ({"axis": "roll"}, ((0.1, 1.0), (0.3, 1.0), (1.0, 1.0))),
    "friction-change": ({}, ((3.0, 5.0), (10.0, 5.0), (30.0, 5.0))),
    "added-mass": ({"rotor": 1}, ((0.05, 5.0), (0.1, 5.0), (0.2, 5.0))),
}


@dataclasses.dataclass(frozen=True)
class Cell:
    """One run of the matrix; kind "none" is the fault-free baseline of a controller."""

    controller: str
    kind: str
    level: str
    severity: float
    fault_duration_s: float
    duration_s: float
    seed: int
    rotor: int | None = None
    axis: str | None = None

    def fault(self) -> faultlib.Fault | None:
        if self.kind == "none":
            return None
        return faultlib.Fault(self.kind, FAULT_START_S, self.fault_duration_s, self.severity, rotor=self.rotor,
                              axis=self.axis)


def cells(controllers, kinds, severities, duration_s: float, seed: int) -> list[Cell]:
    """Every cell in a fixed order: per controller its baseline, then kinds x severities.

    Args:
        severities: level names (low, medium, high), or numbers in the kind's unit (only
            with one kind; the medium level's duration).

    Raises:
        InputError: an unknown kind or level, numbers with several kinds, a fault that does
            not end before the run does.
    """
    if not 0 < duration_s <= MAX_DURATION_S:
        raise InputError("duration_s", f"a run length in (0, {MAX_DURATION_S:g}] s", duration_s)
    for k in kinds:
        if k not in MATRIX:
            raise InputError("fault", f"one of {', '.join(MATRIX)}", k)
    picked = []
    for s in severities:
        if s in LEVELS:
            picked.append(s)
            continue
        try:
            v = float(s)
        except ValueError:
            raise InputError("severity", f"a level ({', '.join(LEVELS)}) or a number", s) from None
        if len(kinds) != 1 or not math.isfinite(v):
            raise InputError("severity", "numbers only with exactly one fault kind (they are in that kind's unit)",
                             s)
        picked.append(v)
    out = []
    for c in controllers:
        out.append(Cell(c, "none", "-", 0.0, 0.0, duration_s, seed))
        for k in kinds:
            target, levels = MATRIX[k]
            for s in picked:
                if isinstance(s, str):
                    sev, dur = levels[LEVELS.index(s)]
                    level = s
                else:
                    sev, dur = s, levels[1][1]
                    level = f"{s:g}"
                if FAULT_START_S + dur >= duration_s:
                    raise InputError("duration_s", f"a run longer than the fault ({FAULT_START_S:g} s + {dur:g} s)",
                                     duration_s)
                cell = Cell(c, k, level, float(sev), dur, duration_s, seed, target.get("rotor"), target.get("axis"))
                cell.fault()  # validates the severity (InputError naming it)
                out.append(cell)
    return out


@functools.cache
def _setup(controller: str, model_path: str):
    """The nominal rig, the base plan and the controller's design (once per process)."""
    rig = model.build("nominal", path=model_path)
    sc = loader.find(BASE_SCENARIO)
    design = designs.design(controller, rig, sc.plan.rate_hz)
    return rig, sc.plan, design


@dataclasses.dataclass(frozen=True)
class Verdict:
    """What a fault did to a cell's run, from the fault start on.

    Attributes:
        verdict: "held", "degraded", "lost" or "no-effect".
        peak_deg: largest error [deg] (None: no tick after the fault start).
        rms_deg: RMS error [deg] (None: likewise).
        recovery_s: from the fault end until the error stays within RECOVERED_DEG [s] (None: not back).
        lost_after_s: when the error first exceeded LOST_DEG or the run diverged, after the fault start [s].
    """

    verdict: str
    peak_deg: float | None = None
    rms_deg: float | None = None
    recovery_s: float | None = None
    lost_after_s: float | None = None


def verdict(t_s: np.ndarray, err_deg: np.ndarray, fault_end_s: float, diverged_at_s: float | None) -> Verdict:
    """Verdict, peak, RMS and recovery time from the error after the fault start.

    Args:
        t_s: tick times from the fault start on [s].
        err_deg: the error at those ticks [deg].
        fault_end_s: fault end [s].
        diverged_at_s: when the run diverged, or None.
    """
    peak = float(err_deg.max()) if err_deg.size else None
    rms = float(np.sqrt(np.mean(err_deg ** 2))) if err_deg.size else None
    over = np.flatnonzero(err_deg > LOST_DEG)
    lost_at = float(t_s[over[0]]) if over.size else diverged_at_s
    after = t_s >= fault_end_s - 1e-9
    recovery = None
    if diverged_at_s is None and after.any() and err_deg[-1] <= RECOVERED_DEG:
        out = np.flatnonzero(after & (err_deg > RECOVERED_DEG))
        recovery = 0.0 if out.size == 0 else float(t_s[out[-1] + 1] - fault_end_s)
    if lost_at is not None:
        v = "lost"
    elif peak is not None and peak <= HELD_DEG and recovery is not None:
        v = "held"
    else:
        v = "degraded"
    return Verdict(v, peak, rms, recovery, None if lost_at is None else lost_at - FAULT_START_S)


@dataclasses.dataclass(frozen=True)
class CellResult:
    """One cell of the matrix: the cell, its verdict, and what the fault did.

    Attributes:
        cell: the controller, fault kind, level, severity and durations.
        outcome: the verdict with its peak, RMS, recovery and loss times.
        error_at_fault_start_deg: the error at the fault start [deg] (None: no such tick).
        effect: the fault's window, ticks it acted at and evidence (None: the baseline).
        diverged: where and why the run diverged (None: it did not).
        error: why a fault had no effect (the IneffectiveFault's text), else "".
    """

    cell: Cell
    outcome: Verdict
    error_at_fault_start_deg: float | None = None
    effect: dict | None = None
    diverged: dict | None = None
    error: str = ""

    def row(self) -> dict:
        """The flat JSON row (the cell's fields, then the verdict's and the rest)."""
        out = {**dataclasses.asdict(self.cell), **dataclasses.asdict(self.outcome)}
        out.update(error_at_fault_start_deg=self.error_at_fault_start_deg, effect=self.effect, diverged=self.diverged)
        if self.error:
            out["error"] = self.error
        return out


def run_cell(cell: Cell, model_path: str) -> CellResult:
    """One cell."""
    rig, base, design = _setup(cell.controller, model_path)
    fault = cell.fault()
    plan = dataclasses.replace(base, duration_s=cell.duration_s, seed=cell.seed, record_poses=False,
                               faults=() if fault is None else (fault,))
    diverged = None
    try:
        traj = loop.simulate(rig, plan, TorqueCommander(design.controller, Mixer(rig.rotors)))
    except loop.DivergedRun as exc:
        traj, diverged = exc.trajectory, exc
    except faultlib.IneffectiveFault as exc:
        return CellResult(cell, Verdict("no-effect"), effect=exc.effect.as_dict(), error=str(exc))
    e = np.degrees(np.abs(metrics.angle_error_rad(traj))).max(axis=1)
    span = traj.t_s >= FAULT_START_S - 1e-9
    end = FAULT_START_S + cell.fault_duration_s
    effect = traj.faults[0].as_dict() if traj.faults else None
    if effect is not None and diverged is not None and not traj.faults[0].took_effect:
        effect["evidence"] += " (the run diverged first)"
    return CellResult(cell, verdict(traj.t_s[span], e[span], end, None if diverged is None else diverged.t_s),
                      float(e[span][0]) if span.any() else None, effect,
                      None if diverged is None else {"t_s": diverged.t_s, "quantity": diverged.quantity,
                                                     "reason": diverged.reason})


def _run_star(args) -> dict:
    return run_cell(*args).row()


def run(cell_list: list[Cell], model_path: str, jobs: int = 1, progress=None, should_stop=None,
        executor=None) -> list[dict]:
    """Every cell, in `jobs` processes (or on `executor`, `scenarios.executors`); rows in cell order
    whatever the job count or the cluster (`batch.run_all`: after `should_stop()` answers True, the
    rows of the finished cells only; a lost cluster raises `executors.Lost` with them)."""
    return batch.run_all(_run_star, [(c, str(model_path)) for c in cell_list], jobs, progress, should_stop,
                         executor)


def _fmt(v, spec=".3f") -> str:
    return "" if v is None else format(v, spec)


CSV_COLUMNS = ("controller", "kind", "level", "severity", "fault_duration_s", "rotor", "axis", "verdict", "peak_deg",
               "rms_deg", "recovery_s", "lost_after_s", "diverged_quantity", "effect_ticks")


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([r["controller"], r["kind"], r["level"], f"{r['severity']:g}", f"{r['fault_duration_s']:g}",
                    "" if r["rotor"] is None else r["rotor"], r["axis"] or "", r["verdict"], _fmt(r["peak_deg"], ".9g"),
                    _fmt(r["rms_deg"], ".9g"), _fmt(r["recovery_s"], ".9g"), _fmt(r["lost_after_s"], ".9g"),
                    (r.get("diverged") or {}).get("quantity", ""),
                    "" if not r.get("effect") else r["effect"]["effect_ticks"]])
    return buf.getvalue()


def cell_text(r: dict) -> str:
    """A matrix cell as the legend (and docs/faults.md) reads it: "H 1.3 / 2.6" (held, peak
    error [deg] / recovery time [s], "-" when not back), "D ..." (degraded, same), "**L** +0.4"
    (lost, seconds after the fault start) or "NO EFFECT"."""
    v = r["verdict"]
    if v == "no-effect":
        return "NO EFFECT"
    if v == "lost":
        return f"**L** +{r['lost_after_s']:.1f}"
    peak = "-" if r["peak_deg"] is None else f"{r['peak_deg']:.1f}"
    rec = "-" if r["recovery_s"] is None else f"{r['recovery_s']:.1f}"
    return f"{'H' if v == 'held' else 'D'} {peak} / {rec}"


def markdown(rows: list[dict], duration_s: float, seed: int) -> str:
    """The matrix (rows: fault and severity, columns: controllers) and a per-controller tally."""
    ctl = list(dict.fromkeys(r["controller"] for r in rows))
    by = {(r["controller"], r["kind"], r["level"]): r for r in rows}
    lines = [f"Base: the `{BASE_SCENARIO}` scenario on the nominal twin (hold zero from 10, -8, 20 deg; AHRS noise "
             f"0.05 deg, 0.3 deg/s; seed {seed}), {duration_s:g} s at 50 Hz; each fault starts at "
             f"{FAULT_START_S:g} s. Error = largest |attitude error| over roll, pitch, yaw. From the fault start on: "
             f"**H** (held) = the error stays within {HELD_DEG:g} deg and is back within {RECOVERED_DEG:g} deg by "
             f"the end; **L** (lost) = the error exceeds {LOST_DEG:g} deg or the run diverges, declared at the "
             f"first such tick, shown as seconds after the fault start (**L** +0.4); **D** (degraded) = anything "
             f"else; NO EFFECT = the fault changed nothing in its window (an error). Cells H and D: peak error "
             f"[deg] / recovery time [s] after the fault end, until the error stays within {RECOVERED_DEG:g} deg "
             f"(`-`: not back by the end of the run). The CSV and JSON also have the RMS error and, for diverged "
             f"runs, the quantity.", "",
             "| fault | severity, duration | " + " | ".join(ctl) + " |", "|---|---|" + "---|" * len(ctl)]
    keys = list(dict.fromkeys((r["kind"], r["level"]) for r in rows))
    for kind, level in keys:
        r0 = by[(ctl[0], kind, level)]
        if kind == "none":
            sev = "-"
        else:
            target = f" rotor {r0['rotor']}" if r0["rotor"] else f" {r0['axis']}" if r0["axis"] else ""
            sev = f"{level}: {r0['severity']:g}{target}, {r0['fault_duration_s']:g} s"
        cells_ = [cell_text(by[(c, kind, level)]) if (c, kind, level) in by else "" for c in ctl]
        lines.append(f"| {'no fault' if kind == 'none' else kind} | {sev} | " + " | ".join(cells_) + " |")
    lines += ["", "| controller | held | degraded | lost | no effect | lost on |", "|---|---|---|---|---|---|"]
    for c in ctl:
        rs = [r for r in rows if r["controller"] == c and r["kind"] != "none"]
        n = {v: sum(r["verdict"] == v for r in rs) for v in ("held", "degraded", "lost", "no-effect")}
        lost = ", ".join(f"{r['kind']} {r['level']}" for r in rs if r["verdict"] == "lost") or "-"
        lines.append(f"| {c} | {n['held']} | {n['degraded']} | {n['lost']} | {n['no-effect']} | {lost} |")
    lines += ["", "Severity units: " + "; ".join(f"{k}: {faultlib.KINDS[k].severity}" for k in
                                                  dict.fromkeys(r["kind"] for r in rows if r["kind"] != "none"))]
    return "\n".join(lines) + "\n"


def settings(controllers, kinds, severities, duration_s: float, seed: int, model_path) -> dict:
    """The matrix's settings as its JSON result records them."""
    return {"controllers": list(controllers), "faults": list(kinds), "severities": list(severities),
            "duration_s": duration_s, "seed": seed, "fault_start_s": FAULT_START_S, "base_scenario": BASE_SCENARIO,
            "bounds_deg": {"held": HELD_DEG, "recovered": RECOVERED_DEG, "lost": LOST_DEG}, "model": str(model_path)}
