"""Tuning controller weights with TCACS on the twin (paper section 4.3, Table 7).

The search variables are log10 of the design weights (R = 1): for LQIR-DG the three Q
entries of each channel on (rate, angle, integral) and R_d (kept above R); for LQIR and LQR
their Q; for PID its gains; for ADRC and DOBC their bandwidths.  Bounds follow the authors'
scripts (tcacs.md): roll and pitch Q in [1e-4, 1e4], yaw Q in [1e-6, 1e3], R_d in
(1, 1e3].  The cost of a candidate is the ITSE of eq. (28) (or the authors' weighted ITAE)
summed over the chosen scenarios on the MuJoCo twin, plus a penalty per second of rotor
saturation; a candidate whose sampled loop is unstable, or whose game has no saddle point,
costs infinity and is never run.

Each candidate is one closed-loop MuJoCo run per scenario.  Candidates of an iteration
are evaluated together, in `jobs` processes or on a Dask cluster (`scenarios.executors`);
results do not depend on the job count nor on the cluster.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
from scipy.optimize import OptimizeResult

from quad3dof.control import designs, lqr, registry
from quad3dof.control.adrc import AdrcGains
from quad3dof.control.dobc import DobcGains
from quad3dof.control.pid import PidGains
from quad3dof.scenarios import executors, loader, runner
from quad3dof.tuning import fastdesign, fastloop, tcacs
from quad3dof.core import tomlfile
from quad3dof.twin import model, variants
from quad3dof.core.errors import InputError, UnknownKey
from quad3dof.twin.metrics import angle_error_rad

COSTS = ("itse", "itae")
SATURATION_PENALTY = 10.0  # cost per second of rotor saturation (depth-weighted, twin.metrics.saturation_depth_s)
ITAE_WEIGHTS = (10.0, 2.0, 10.0, 2.0, 2.0, 1.0)  # authors' cost block: (phi, p, theta, q, psi, r)


def space(controller: str) -> tuple[list[str], list[tuple[float, float]]]:
    """Names and bounds of the search variables (the registry's tuning space of the controller)."""
    entry = registry.tunable(controller)
    return [v.name for v in entry.tuning], [(v.low, v.high) for v in entry.tuning]


def preset_from(controller: str, x: np.ndarray):
    """The weights (or gains) a search point stands for, in the registry's preset types."""
    v = 10.0 ** np.asarray(x, dtype=float)
    if controller in ("lqir-dg", "lqir", "lqr"):
        k = 3 if controller != "lqr" else 2
        w = designs.StateWeights(tuple(v[0:k]), tuple(v[k:2 * k]), tuple(v[2 * k:3 * k]), r=1.0,
                                  r_d=float(v[3 * k]) if controller == "lqir-dg" else None)
        return w
    if controller in ("pid", "dobc"):
        g = v[:9].reshape(3, 3)
        pid = PidGains(kp=tuple(g[:, 0]), ki=tuple(g[:, 1]), kd=tuple(g[:, 2]), tau_d_s=0.02)
        return pid if controller == "pid" else DobcGains(pid, omega_q=float(v[9]))
    g = v.reshape(3, 2)
    return AdrcGains(omega_c=tuple(g[:, 0]), omega_o=tuple(g[:, 1]))


def _itae(traj) -> float:
    e = np.abs(angle_error_rad(traj))
    r = np.abs(traj.state[:, 3:])
    w = ITAE_WEIGHTS
    y = traj.t_s * 10.0 * (w[0] * e[:, 0] + w[1] * r[:, 0] + w[2] * e[:, 1] + w[3] * r[:, 1] + w[4] * e[:, 2]
                          + w[5] * r[:, 2])
    return float(np.sum((y[1:] + y[:-1]) * np.diff(traj.t_s)) / 2.0) if len(y) > 1 else 0.0


@dataclasses.dataclass(frozen=True)
class Task:
    """Everything one candidate evaluation needs (picklable for worker processes).

    Attributes:
        model: "fast" (the compiled Gamma-model loop, `tuning.fastloop`; ITSE only,
            state-feedback controllers) or "twin" (a MuJoCo run per scenario).
    """

    controller: str
    scenarios: tuple[str, ...]
    rate_hz: float
    cost: str
    duration_s: float | None
    model: str = "twin"


def plan_changes(task: Task) -> dict:
    """The RunPlan fields a task overrides in its scenarios."""
    changes = {"record_poses": False, "rate_hz": task.rate_hz}
    if task.duration_s is not None:
        changes["duration_s"] = task.duration_s
    return changes


@functools.cache
def fast_plants(task: Task):
    """The fast plants of the task's scenarios, the design model and its discrete channels
    (which do not depend on the weights); made once per process and task."""
    out = []
    for name in task.scenarios:
        sc = loader.find(name)
        changes = plan_changes(task)
        rig = model.build(sc.design_variant or sc.variant if len(model.variant_spec(sc.variant).free) == 3
                          else "nominal")
        run_rig = model.build(sc.variant) if len(model.variant_spec(sc.variant).free) == 3 else rig
        plant = fastloop.FastPlant.build(run_rig, dataclasses.replace(sc.plan, **changes),
                                         free=model.variant_spec(sc.variant).free, where=f"scenario {name!r}")
        dm = designs.design_model(rig)
        period = 1.0 / task.rate_hz
        disc = lqr.discrete if task.controller == "lqr" else lqr.augmented_discrete
        out.append((plant, dm, [disc(ch, period) for ch in dm.channels]))
    return tuple(out)


def _fast_gains(controller: str, w, channels) -> np.ndarray | None:
    """Sampled-loop gains (3, 3) of a state-feedback design, or None when infeasible/unstable.

    Compiled (`tuning.fastdesign`); the same gains as `control.game.dlqir_dg` and
    `control.lqr.dlqir`/`dlqr` to 1e-10 (tests/test_tune.py).
    """
    k = fastdesign.gains(channels, [w.roll, w.pitch, w.yaw], w.r, w.r_d if controller == "lqir-dg" else None)
    if k is None:
        return None
    return k if k.shape[1] == 3 else np.hstack([k, np.zeros((3, 1))])


def evaluate_fast(task: Task, x: np.ndarray) -> float:
    """Cost of one candidate on the compiled loop (ITSE + saturation penalty, summed)."""
    w = preset_from(task.controller, x)
    total = 0.0
    for plant, dm, channels in fast_plants(task):
        gains = _fast_gains(task.controller, w, channels)
        if gains is None:
            return math.inf
        total += fastloop.cost(plant, gains, dm.to_torque, SATURATION_PENALTY)
    return total


def scenario_runs(task: Task, x: np.ndarray) -> list:
    """The MuJoCo runs (`RunResult`, one per scenario) of a candidate; [] when it is refused
    (an infeasible game) or any run has an unstable design or diverges."""
    weights = preset_from(task.controller, x)
    runs = []
    for name in task.scenarios:
        sc = loader.find(name)
        changes = plan_changes(task)
        try:
            res = runner.run_scenario(sc, controller=task.controller, plan_changes=changes, warn=None,
                                      weights=weights)
        except designs.InfeasibleWeights:  # refused candidate; any other input error is the user's
            return []
        if not res.summary.design.get("stable", False) or res.status == "diverged":
            return []
        runs.append(res)
    return runs


def run_cost(task: Task, res) -> float:
    """One scenario's share of the cost: ITSE (or ITAE) + saturation penalty."""
    m = res.summary.metrics
    return (m.itse if task.cost == "itse" else _itae(res.trajectory)) + SATURATION_PENALTY * m.saturation_depth_s


def evaluate(task: Task, x: np.ndarray) -> float:
    """Cost of one candidate: sum over scenarios of ITSE (or ITAE) + saturation penalty."""
    runs = scenario_runs(task, x)
    return sum(run_cost(task, r) for r in runs) if runs else math.inf


def _evaluate_many(args):
    task, xs = args
    f = evaluate_fast if task.model == "fast" else evaluate
    return [f(task, x) for x in xs]


@dataclasses.dataclass(frozen=True)
class TuneOutcome:
    """Attributes:
        result: the optimizer's `OptimizeResult`.
        best_cost: the best cost after each iteration (nit,).
        ant_costs: every evaluated cost, one array per batch of ants (the seeding batch
            first), inf for refused candidates.
        ant_points: the search points of those batches, (ants, n_var) each.
        lost: why the cluster went away mid-search (the result is then the best point of the
            iterations that finished, status 2), else None.
    """

    result: OptimizeResult
    best_cost: list[float]
    ant_costs: list[np.ndarray]
    ant_points: list[np.ndarray]
    lost: str | None = None

    def searched_sample(self, n: int) -> list[np.ndarray]:
        """n evaluated candidates with a finite cost, evenly spread over the search (not the best)."""
        xs = np.concatenate(self.ant_points)
        cs = np.concatenate(self.ant_costs)
        idx = np.flatnonzero(np.isfinite(cs))
        if n <= 0 or len(idx) == 0:
            return []
        pick = idx[np.unique(np.linspace(0, len(idx) - 1, n).round().astype(int))]
        return [xs[i] for i in pick]


def _best_so_far(batches: list[np.ndarray], points: list[np.ndarray], why: str) -> OptimizeResult:
    """The result of the iterations that finished (TCACS keeps the first point of least cost)."""
    costs = np.concatenate(batches) if batches else np.zeros(0)
    xs = np.concatenate(points) if points else np.zeros((0, 0))
    j = int(np.argmin(costs)) if len(costs) else -1
    return OptimizeResult(x=xs[j].copy() if j >= 0 else None, fun=float(costs[j]) if j >= 0 else math.inf,
                          nfev=len(costs), nit=len(batches), success=False, status=2, message=why)


def tune(task: Task, *, ants: int = 15, iterations: int = 20, tol: float = 1e-4, seed: int = 0, jobs: int = 1,
         progress=None, should_stop=None, executor=None) -> TuneOutcome:
    """Run TCACS over the task's cost; `progress(iteration, iterations, best_cost)` after each
    iteration; `should_stop()` true ends the search after the current iteration (the result
    then has status 2, "stopped by the callback").  Each iteration's candidates run in `jobs`
    processes or on `executor` (`scenarios.executors`), in as many chunks as it has slots."""
    names, bounds = space(task.controller)
    history: list[float] = []
    batches: list[np.ndarray] = []
    points: list[np.ndarray] = []
    local = executors.LocalProcesses(jobs) if executor is None else None
    ex: executors.Executor = executor if local is None else local

    def fun(xs: np.ndarray) -> np.ndarray:
        chunks = np.array_split(xs, min(ex.slots, len(xs)))
        out = ex.map_ordered(_evaluate_many, [(task, c) for c in chunks])
        costs = np.concatenate([np.asarray(o, dtype=float) for o in out])
        batches.append(costs)
        points.append(np.array(xs, dtype=float))
        return costs

    def callback(res: OptimizeResult) -> bool:
        history.append(float(res.fun))
        if progress:
            progress(res.nit, iterations, float(res.fun))
        return bool(should_stop is not None and should_stop())

    lost = None
    try:
        result = tcacs.minimize(fun, bounds, n_ants=ants, max_iter=iterations, tol=tol, seed=seed, callback=callback,
                                vectorized=True)
    except executors.Lost as exc:
        lost = exc.reason
        result = _best_so_far(batches, points, f"the cluster was lost: {exc.reason}")
    finally:
        if local is not None:
            local.close()
    return TuneOutcome(result, history, batches, points, lost)


def confirm(task: Task, points: list[np.ndarray]) -> list[tuple[float, float]]:
    """(fast cost, MuJoCo cost) of search points: how closely the fast model tracks the twin."""
    twin = twin_task(task)
    return [(evaluate_fast(task, x), evaluate(twin, x)) for x in points]


def twin_task(task: Task) -> Task:
    """The same task on the MuJoCo twin."""
    return dataclasses.replace(task, model="twin")


def gains_document(task: Task, result, history: list[float], settings: dict) -> dict:
    """The tuned gains file as a TOML document: settings, seed, cost, evaluations, the search
    point with its bounds, the weights found, the MuJoCo confirmation and the cost history."""
    names, bounds = space(task.controller)
    preset = preset_from(task.controller, result.x)
    doc: dict = {"tune": {"controller": task.controller, "cost": task.cost, "scenarios": list(task.scenarios),
                          "rate_hz": task.rate_hz, "seed": settings["seed"], "ants": settings["ants"],
                          "iterations": settings["iterations"], "tol": settings["tol"], "model": task.model,
                          "best_cost": float(result.fun), "nfev": int(result.nfev), "nit": int(result.nit),
                          "message": str(result.message), "complete": not settings.get("interrupted"),
                          "interrupted_by": settings.get("interrupted")},
                 "search": {n: float(v) for n, v in zip(names, result.x)},
                 "bounds": {n: [b[0], b[1]] for n, b in zip(names, bounds)},
                 "weights": {k: v for k, v in dataclasses.asdict(preset).items() if not isinstance(v, dict)}}
    if isinstance(preset, DobcGains):
        doc["weights"]["pid"] = dataclasses.asdict(preset.pid)
    if settings.get("confirm"):
        pairs = settings["confirm"]
        doc["confirm"] = {"note": "the fast model's cost against a MuJoCo run of the same candidate",
                          "fast": [float(a) for a, _ in pairs], "twin": [float(b) for _, b in pairs],
                          "max_relative_difference": max((abs(a / b - 1) for a, b in pairs
                                                          if math.isfinite(a + b) and b), default=math.inf)}
    doc["history"] = {"best_cost": [float(h) for h in history]}
    return doc


def load_gains(path) -> tuple[str, object]:
    """(controller, preset object) from a tuned gains file."""
    doc = tomlfile.read(path, "gains TOML file")
    for key in ("tune", "search"):
        if not isinstance(doc.get(key), dict):
            raise InputError(f"{path}: [{key}]", "a gains file written by quad3dof tune (a [tune] and a [search] "
                             "table)", "missing" if key not in doc else doc[key])
    controller = doc["tune"].get("controller")
    if controller not in registry.TUNABLE:
        raise InputError(f"{path}: tune.controller", f"one of {', '.join(registry.TUNABLE)}",
                         "missing" if controller is None else controller)
    names, _ = space(controller)
    search = doc["search"]
    unknown = sorted(set(search) - set(names))
    if unknown:
        raise UnknownKey(f"{path}: search.{unknown[0]}", unknown[0], names, f"a search variable of {controller}")
    x = []
    for n in names:
        v = search.get(n)
        if v is None:
            raise InputError(f"{path}: search.{n}", "present (a gains file written by quad3dof tune)", "missing")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and abs(v) <= 12):
            raise InputError(f"{path}: search.{n}", "a finite number within +-12 (log10 of a weight or gain)", v)
        if n == "log10_r_d" and not v > 0:
            raise InputError(f"{path}: search.{n}", "log10 R_d > 0 (R_d > R = 1, else the game has no saddle point)", v)
        x.append(float(v))
    return controller, preset_from(controller, np.array(x))


MAX_DURATION_S = 3600.0  # [s] the longest candidate run


def plan_task(controller: str, scenarios: tuple[str, ...], rate_hz: float, cost: str, duration_s: float | None,
              model_kind: str | None) -> tuple[Task, str | None]:
    """The task of a tuning, checked before any search.

    The model defaults to "fast" where it covers the controller (registry) and the cost is
    ITSE; when the fast model lacks what a scenario needs (faults, torque pulses, delay, set
    rotor speeds, an Euler-rate AHRS) the default falls back to the twin, with a note.  Each
    scenario runs once on MuJoCo with the preset weights, so that a scenario error is the
    user's (InputError) and not a refused candidate.

    Returns:
        (task, note): the note says why the model fell back to the twin (None otherwise).

    Raises:
        InputError: fields controller, cost, model, rate_hz, duration_s, or a scenario's own.
    """
    entry = registry.tunable(controller)
    if cost not in COSTS:
        raise InputError("cost", f"one of {', '.join(COSTS)}", cost)
    registry.check_rate(variants.timestep_s(), rate_hz)
    if duration_s is not None and not 1.0 / rate_hz <= duration_s <= MAX_DURATION_S:
        raise InputError("duration_s", f"a duration of one controller period (1/{rate_hz:g} Hz) to "
                         f"{MAX_DURATION_S:g} s per candidate run", duration_s)
    for s in scenarios:
        loader.find(s)
    covered = entry.fast and cost == "itse"
    kind = model_kind or ("fast" if covered else "twin")
    if kind == "fast" and not covered:
        raise InputError("model", f"twin for {controller} with the cost {cost} (the fast model covers "
                         f"{', '.join(registry.FAST)} with itse)", "fast")
    task = Task(controller, scenarios, rate_hz, cost, duration_s, kind)
    note = None
    if kind == "fast":  # the plants are built here, so that what the fast model lacks is refused up front
        try:
            fast_plants(task)
        except InputError:
            if model_kind == "fast":
                raise
            task, note = twin_task(task), (f"{', '.join(scenarios)} need the MuJoCo twin (the fast model lacks faults, "
                                           "torque pulses, delay, set rotor speeds or Euler-rate AHRS)")
    for name in scenarios:  # one MuJoCo run with the preset weights: a scenario error is the user's, not a refusal
        runner.run_scenario(loader.find(name), controller=controller, plan_changes=plan_changes(task), warn=None)
    return task, note


def finish(task: Task, outcome: TuneOutcome, confirm_n: int, interrupted: str | None, need_runs: bool
           ) -> tuple[list, list[tuple[float, float]]]:
    """The winner's MuJoCo runs (for the recording and the confirmation) and, on the fast
    model, the confirmation pairs (fast cost, MuJoCo cost): the winner's, reproduced, then
    `confirm_n` searched candidates.  Nothing is run once the search was interrupted."""
    if interrupted is not None:
        return [], []
    x = outcome.result.x
    runs = scenario_runs(twin_task(task), x) if (need_runs or task.model == "fast") else []
    if task.model != "fast":
        return runs, []
    winner = (evaluate_fast(task, x), sum(run_cost(task, r) for r in runs) if runs else math.inf)
    return runs, [winner] + confirm(task, outcome.searched_sample(confirm_n))
