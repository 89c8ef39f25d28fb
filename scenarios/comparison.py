"""The comparison of paper section 5.4.4: every controller on several scenarios, over a
Monte Carlo of AHRS noise seeds and parameter perturbations.

Sample i of a comparison uses seed + i for the AHRS noise and for drawing the
perturbation, so results do not depend on the number of processes; the controllers are
designed for the unperturbed variant.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from quad3dof.control.registry import NAMES as CONTROLLERS
from quad3dof.scenarios import batch, loader, runner
from quad3dof.core.errors import InputError, UnknownKey
from quad3dof.twin.model import MODEL_PATH, Perturbation


@dataclasses.dataclass(frozen=True)
class PerturbationRanges:
    """Uniform ranges of the Monte Carlo perturbation.

    Attributes:
        inertia_pct: +- percent on each of Ixx, Iyy, Izz about the CG.
        cg_height_m: (low, high) CG height above the pivot [m].
        friction_scale: (low, high) factor on Coulomb friction.
        motor_tau_s: (low, high) motor time constant [s].
    """

    inertia_pct: float = 10.0
    cg_height_m: tuple[float, float] = (0.015, 0.025)
    friction_scale: tuple[float, float] = (0.5, 2.0)
    motor_tau_s: tuple[float, float] = (0.015, 0.03)

    def draw(self, rng: np.random.Generator) -> Perturbation:
        """One perturbation."""
        k = self.inertia_pct / 100.0
        ixx, iyy, izz = (float(v) for v in rng.uniform(1 - k, 1 + k, 3))
        return Perturbation(inertia_scale=(ixx, iyy, izz),
                            cg_height_m=float(rng.uniform(*self.cg_height_m)),
                            friction_scale=float(rng.uniform(*self.friction_scale)),
                            motor_tau_s=float(rng.uniform(*self.motor_tau_s)))


@dataclasses.dataclass(frozen=True)
class Comparison:
    """A comparison file (kind = "comparison").

    Attributes:
        name: output name.
        description: one line.
        controllers: controller names.
        scenarios: scenario names or paths.
        samples: Monte Carlo samples per controller and scenario.
        seed: base seed.
        perturbation: ranges; None for noise seeds only.
        source: the file.
    """

    name: str
    description: str
    controllers: tuple[str, ...]
    scenarios: tuple[str, ...]
    samples: int
    seed: int
    perturbation: PerturbationRanges | None
    source: str


def parse(src: str, doc: dict) -> Comparison:
    """Validate a comparison document."""
    allowed = {"kind", "name", "description", "controllers", "scenarios", "samples", "seed", "perturbation"}
    for key in doc:
        if key not in allowed:
            raise UnknownKey(f"{src}: {key}", key, allowed)
    ctl = doc.get("controllers", list(CONTROLLERS))
    if not isinstance(ctl, list) or not ctl or any(c not in CONTROLLERS for c in ctl):
        raise InputError(f"{src}: controllers", f"a list from {', '.join(CONTROLLERS)}", ctl)
    scs = doc.get("scenarios")
    if not isinstance(scs, list) or not scs or not all(isinstance(s, str) for s in scs):
        raise InputError(f"{src}: scenarios", "a non-empty list of scenario names", scs)
    for s in scs:
        loader.find(s)  # validates
    samples = doc.get("samples", 8)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InputError(f"{src}: samples", "an integer >= 1", samples)
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{src}: seed", "an integer >= 0", seed)
    pert = None
    if "perturbation" in doc:
        p = doc["perturbation"]
        fields = {f.name for f in dataclasses.fields(PerturbationRanges)}
        if not isinstance(p, dict):
            raise InputError(f"{src}: perturbation", "a table", p)
        for key, v in p.items():
            if key not in fields:
                raise UnknownKey(f"{src}: perturbation.{key}", key, fields)
            if key == "inertia_pct":
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
            else:
                ok = (isinstance(v, list) and len(v) == 2
                      and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0
                              for x in v)
                      and v[0] <= v[1])
            if not ok:
                raise InputError(f"{src}: perturbation.{key}",
                                 "a percentage >= 0" if key == "inertia_pct" else "[low, high] with 0 < low <= high", v)
        ranges: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else float(v)) for k, v in p.items()}
        pert = PerturbationRanges(**ranges)
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(f"{src}: name", "a non-empty string", name)
    return Comparison(name=name, description=str(doc.get("description", "")), controllers=tuple(ctl),
                      scenarios=tuple(scs), samples=samples, seed=seed, perturbation=pert, source=src)


def load_if_comparison(path: Path) -> Comparison | None:
    """A comparison when the file says kind = "comparison", else None."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    return parse(str(path), doc) if doc.get("kind") == "comparison" else None


def find(name_or_path: str) -> Comparison | None:
    """The comparison named (or at the path), or None when it is a plain scenario."""
    p = Path(name_or_path)
    if not p.exists() and name_or_path in loader.names("comparison"):
        p = loader.SCENARIO_DIR / f"{name_or_path}.toml"
    return load_if_comparison(p) if p.exists() else None


@dataclasses.dataclass(frozen=True)
class Member:
    """One run of a comparison."""

    controller: str
    scenario: str
    sample: int
    seed: int
    perturbation: Perturbation | None
    plan_changes: tuple[tuple[str, float], ...]
    model_path: str


def members(comp: Comparison, plan_changes: dict | None = None, model_path=MODEL_PATH) -> list[Member]:
    """Every run, in a fixed order."""
    out = []
    for s in comp.scenarios:
        for c in comp.controllers:
            for i in range(comp.samples):
                seed = comp.seed + i
                pert = None if comp.perturbation is None else comp.perturbation.draw(np.random.default_rng(seed))
                out.append(Member(c, s, i, seed, pert, tuple(sorted((plan_changes or {}).items())), str(model_path)))
    return out


@dataclasses.dataclass(frozen=True)
class ComparisonRow:
    """One run of a comparison.

    Attributes:
        scenario, controller, sample, seed: which run.
        status: the run's status; failures: its failed criteria.
        rmse_deg: RMSE per free axis [deg]; rmse_roll_pitch_deg: the mean of roll and pitch [deg].
        itse: eq. (28); game_cost: eq. (21) (None: not computed); saturation_time_s [s].
        perturbation: the parameter perturbation drawn for the sample (None: noise only).
    """

    scenario: str
    controller: str
    sample: int
    seed: int
    status: str
    failures: list[str]
    rmse_deg: dict[str, float]
    rmse_roll_pitch_deg: float
    itse: float
    game_cost: float | None
    saturation_time_s: float
    perturbation: dict | None


def run_member(m: Member) -> ComparisonRow:
    """Run one member."""
    sc = loader.find(m.scenario)
    changes = {"seed": m.seed, "record_poses": False, **dict(m.plan_changes)}
    res = runner.run_scenario(sc, controller=m.controller, plan_changes=changes, model_path=m.model_path,
                              perturbation=m.perturbation, warn=None)
    met = res.summary.metrics
    rmse = met.rmse_deg
    return ComparisonRow(sc.name, m.controller, m.sample, m.seed, res.status, res.summary.failures, rmse,
                         float(np.mean([rmse[a] for a in ("roll", "pitch") if a in rmse])), met.itse, met.game_cost,
                         met.saturation_time_s, None if m.perturbation is None else dataclasses.asdict(m.perturbation))


def run(comp: Comparison, jobs: int = 1, plan_changes: dict | None = None, model_path=MODEL_PATH,
        progress=None, should_stop=None, executor=None) -> list[ComparisonRow]:
    """Run every member, in `jobs` processes (or on `executor`, `scenarios.executors`); rows in
    member order whatever the job count or the cluster.

    `should_stop` is asked between members: once it answers True no member starts, the
    running ones finish, and the rows of the finished members come back (in member order,
    fewer than `len(members(...))`).  A cluster lost on the way raises `executors.Lost` with
    the finished rows."""
    return batch.run_all(run_member, members(comp, plan_changes, model_path), jobs, progress, should_stop,
                         executor)


def table(rows: list[ComparisonRow]) -> dict:
    """Per scenario and controller: median, quartiles and mean of the roll/pitch RMSE, median
    ITSE and game cost, and how many runs passed."""
    out: dict = {}
    for r in rows:
        out.setdefault(r.scenario, {}).setdefault(r.controller, []).append(r)
    result: dict[str, dict[str, dict]] = {}
    for s, by_c in out.items():
        result[s] = {}
        for c, rs in by_c.items():
            v = np.array([r.rmse_roll_pitch_deg for r in rs])
            result[s][c] = {"rmse_median_deg": float(np.median(v)), "rmse_q1_deg": float(np.percentile(v, 25)),
                            "rmse_q3_deg": float(np.percentile(v, 75)), "rmse_mean_deg": float(v.mean()),
                            "itse_median": float(np.median([r.itse for r in rs])),
                            "game_cost_median": float(np.median([r.game_cost for r in rs if r.game_cost is not None]
                                                                 or [np.nan])),
                            "passed": sum(r.status == "passed" for r in rs), "runs": len(rs)}
    return result


def markdown(comp: Comparison, tab: dict) -> str:
    """The table as Markdown: one block per scenario, controllers sorted by median RMSE."""
    lines = [f"# {comp.name}: {comp.description}", "",
             f"{comp.samples} samples per cell (seeds {comp.seed}..{comp.seed + comp.samples - 1}); RMSE is the mean "
             "of roll and pitch RMSE [deg] over each run.", ""]
    for s, by_c in tab.items():
        lines += [f"## {s}", "",
                  "| controller | median RMSE [deg] | IQR [deg] | median ITSE | median game cost | passed |",
                  "|---|---|---|---|---|---|"]
        for c, v in sorted(by_c.items(), key=lambda kv: kv[1]["rmse_median_deg"]):
            lines.append(f"| {c} | {v['rmse_median_deg']:.3f} | {v['rmse_q1_deg']:.3f} - {v['rmse_q3_deg']:.3f} | "
                         f"{v['itse_median']:.4g} | {v['game_cost_median']:.4g} | {v['passed']}/{v['runs']} |")
        lines.append("")
    return "\n".join(lines)


CSV_COLUMNS = ("scenario", "controller", "sample", "seed", "status", "rmse_roll_deg", "rmse_pitch_deg", "rmse_yaw_deg",
               "rmse_roll_pitch_deg", "itse", "game_cost", "saturation_time_s")


def to_csv(rows: list[ComparisonRow]) -> str:
    """One CSV row per run (numbers with 9 significant digits, empty where an axis is locked)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([r.scenario, r.controller, r.sample, r.seed, r.status]
                   + [f"{r.rmse_deg[a]:.9g}" if a in r.rmse_deg else "" for a in ("roll", "pitch", "yaw")]
                   + [f"{r.rmse_roll_pitch_deg:.9g}", f"{r.itse:.9g}",
                      "" if r.game_cost is None else f"{r.game_cost:.9g}",
                      f"{r.saturation_time_s:.9g}"])
    return buf.getvalue()


@dataclasses.dataclass(frozen=True)
class ComparisonSummary:
    """A comparison's JSON result.

    Attributes:
        settings: what ran (comparison, file, controllers, scenarios, samples, seed, plan changes).
        versions: the software that made it.
        table: `table(runs)`.
        runs: one row per finished run (`run_member`).
        complete: every member ran (False after a stop request).
        runs_done: members that ran.
        runs_total: members of the comparison.
    """

    settings: dict
    versions: dict
    table: dict
    runs: list[ComparisonRow]
    complete: bool
    runs_done: int
    runs_total: int


def summarize(comp: Comparison, rows: list[ComparisonRow], total: int, plan_changes: dict,
              versions: dict) -> ComparisonSummary:
    """The comparison's result from its finished rows."""
    settings = {"comparison": comp.name, "file": comp.source, "controllers": list(comp.controllers),
                "scenarios": list(comp.scenarios), "samples": comp.samples, "seed": comp.seed,
                "plan_changes": plan_changes}
    return ComparisonSummary(settings, versions, table(rows), rows, len(rows) == total, len(rows), total)
