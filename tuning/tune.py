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
are evaluated together, in `jobs` processes; results do not depend on the job count.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math

import numpy as np

from quad3dof.control import registry
from quad3dof.control.adrc import AdrcGains
from quad3dof.control.dobc import DobcGains
from quad3dof.control.pid import PidGains
from quad3dof.identification import tcacs
from quad3dof.scenarios import batch, loader, runner
from quad3dof.twin.errors import InputError

COSTS = ("itse", "itae")
SATURATION_PENALTY = 10.0  # cost per second of rotor saturation (depth-weighted, twin.metrics.saturation_depth_s)
ITAE_WEIGHTS = (10.0, 2.0, 10.0, 2.0, 2.0, 1.0)  # authors' cost block: (phi, p, theta, q, psi, r)
TUNABLE = ("lqir-dg", "lqir", "lqr", "pid", "adrc", "dobc")


def space(controller: str) -> tuple[list[str], list[tuple[float, float]]]:
    """Names and bounds of the search variables (log10 of weights, or of gains)."""
    if controller not in TUNABLE:
        raise InputError("--controller", f"one of {', '.join(TUNABLE)} (the others have no weights to tune)", controller)
    names, bounds = [], []
    if controller in ("lqir-dg", "lqir", "lqr"):
        states = ("rate", "angle", "int") if controller != "lqr" else ("rate", "angle")
        for axis, b in (("roll", (-4.0, 4.0)), ("pitch", (-4.0, 4.0)), ("yaw", (-6.0, 3.0))):
            for st in states:
                names.append(f"log10_q_{axis}_{st}")
                bounds.append(b)
        if controller == "lqir-dg":
            names.append("log10_r_d")
            bounds.append((1e-3, 3.0))  # R_d > R = 1
    elif controller in ("pid", "dobc"):
        for axis in ("roll", "pitch", "yaw"):
            for g, b in (("kp", (-1.0, 2.5)), ("ki", (-2.0, 2.0)), ("kd", (-1.0, 2.0))):
                names.append(f"log10_{g}_{axis}")
                bounds.append(b)
        if controller == "dobc":
            names.append("log10_omega_q")
            bounds.append((0.0, 2.0))
    else:
        for axis in ("roll", "pitch", "yaw"):
            for g, b in (("omega_c", (-0.5, 1.5)), ("omega_o", (0.0, 2.0))):
                names.append(f"log10_{g}_{axis}")
                bounds.append(b)
    return names, bounds


def preset_from(controller: str, x: np.ndarray):
    """The weights (or gains) a search point stands for, in the registry's preset types."""
    v = 10.0 ** np.asarray(x, dtype=float)
    if controller in ("lqir-dg", "lqir", "lqr"):
        k = 3 if controller != "lqr" else 2
        w = registry.StateWeights(tuple(v[0:k]), tuple(v[k:2 * k]), tuple(v[2 * k:3 * k]), r=1.0,
                                  r_d=float(v[3 * k]) if controller == "lqir-dg" else None)
        return w
    if controller in ("pid", "dobc"):
        g = v[:9].reshape(3, 3)
        pid = PidGains(kp=tuple(g[:, 0]), ki=tuple(g[:, 1]), kd=tuple(g[:, 2]), tau_d_s=0.02)
        return pid if controller == "pid" else DobcGains(pid, omega_q=float(v[9]))
    g = v.reshape(3, 2)
    return AdrcGains(omega_c=tuple(g[:, 0]), omega_o=tuple(g[:, 1]))


def _itae(traj) -> float:
    from quad3dof.twin.metrics import angle_error_rad

    e = np.abs(angle_error_rad(traj))
    r = np.abs(traj.state[:, 3:])
    w = ITAE_WEIGHTS
    y = traj.t_s * 10.0 * (w[0] * e[:, 0] + w[1] * r[:, 0] + w[2] * e[:, 1] + w[3] * r[:, 1] + w[4] * e[:, 2]
                          + w[5] * r[:, 2])
    return float(np.sum((y[1:] + y[:-1]) * np.diff(traj.t_s)) / 2.0) if len(y) > 1 else 0.0


FAST_CONTROLLERS = ("lqir-dg", "lqir", "lqr")


@dataclasses.dataclass(frozen=True)
class Task:
    """Everything one candidate evaluation needs (picklable for worker processes).

    Attributes:
        model: "fast" (the compiled Gamma-model loop, `identification.fastloop`; ITSE only,
            state-feedback controllers) or "twin" (a MuJoCo run per scenario).
    """

    controller: str
    scenarios: tuple[str, ...]
    rate_hz: float
    cost: str
    duration_s: float | None
    model: str = "twin"


_PLANTS: dict = {}


def plan_changes(task: Task) -> dict:
    """The RunPlan fields a task overrides in its scenarios."""
    changes = {"record_poses": False, "rate_hz": task.rate_hz}
    if task.duration_s is not None:
        changes["duration_s"] = task.duration_s
    return changes


def fast_plants(task: Task):
    """Per process: the fast plants of the task's scenarios, the design model and its
    discrete channels (which do not depend on the weights)."""
    key = (task.controller, task.scenarios, task.rate_hz, task.duration_s)
    if key not in _PLANTS:
        from quad3dof.control import lqr
        from quad3dof.identification import fastloop
        from quad3dof.twin import model

        out = []
        for name in task.scenarios:
            sc = loader.find(name)
            changes = plan_changes(task)
            rig = model.build(sc.design_variant or sc.variant if len(model.variant_spec(sc.variant).free) == 3
                              else "nominal")
            run_rig = model.build(sc.variant) if len(model.variant_spec(sc.variant).free) == 3 else rig
            plant = fastloop.FastPlant.build(run_rig, dataclasses.replace(sc.plan, **changes),
                                             free=model.variant_spec(sc.variant).free, where=f"scenario {name!r}")
            dm = registry.design_model(rig)
            period = 1.0 / task.rate_hz
            disc = lqr.discrete if task.controller == "lqr" else lqr.augmented_discrete
            out.append((plant, dm, [disc(ch, period) for ch in dm.channels]))
        _PLANTS[key] = out
    return _PLANTS[key]


def _fast_gains(controller: str, w, channels) -> np.ndarray | None:
    """Sampled-loop gains (3, 3) of a state-feedback design, or None when infeasible/unstable.

    Compiled (`identification.fastdesign`); the same gains as `control.game.dlqir_dg` and
    `control.lqr.dlqir`/`dlqr` to 1e-10 (tests/test_tune.py).
    """
    from quad3dof.identification import fastdesign

    k = fastdesign.gains(channels, [w.roll, w.pitch, w.yaw], w.r, w.r_d if controller == "lqir-dg" else None)
    if k is None:
        return None
    return k if k.shape[1] == 3 else np.hstack([k, np.zeros((3, 1))])


def evaluate_fast(task: Task, x: np.ndarray) -> float:
    """Cost of one candidate on the compiled loop (ITSE + saturation penalty, summed)."""
    from quad3dof.identification import fastloop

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
        except registry.InfeasibleWeights:  # refused candidate; any other input error is the user's
            return []
        if not res.summary["design"].get("stable", False) or res.status == "diverged":
            return []
        runs.append(res)
    return runs


def run_cost(task: Task, res) -> float:
    """One scenario's share of the cost: ITSE (or ITAE) + saturation penalty."""
    m = res.summary["metrics"]
    return (m["itse"] if task.cost == "itse" else _itae(res.trajectory)) + SATURATION_PENALTY * m["saturation_depth_s"]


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
    """

    result: object
    best_cost: list[float]
    ant_costs: list[np.ndarray]
    ant_points: list[np.ndarray]

    def searched_sample(self, n: int) -> list[np.ndarray]:
        """n evaluated candidates with a finite cost, evenly spread over the search (not the best)."""
        xs = np.concatenate(self.ant_points)
        cs = np.concatenate(self.ant_costs)
        idx = np.flatnonzero(np.isfinite(cs))
        if n <= 0 or len(idx) == 0:
            return []
        pick = idx[np.unique(np.linspace(0, len(idx) - 1, n).round().astype(int))]
        return [xs[i] for i in pick]


def tune(task: Task, *, ants: int = 15, iterations: int = 20, tol: float = 1e-4, seed: int = 0, jobs: int = 1,
         progress=None, should_stop=None) -> TuneOutcome:
    """Run TCACS over the task's cost; `progress(iteration, iterations, best_cost)` after each
    iteration; `should_stop()` true ends the search after the current iteration (the result
    then has status 2, "stopped by the callback")."""
    names, bounds = space(task.controller)
    history: list[float] = []
    batches: list[np.ndarray] = []
    points: list[np.ndarray] = []
    pool = (concurrent.futures.ProcessPoolExecutor(max_workers=jobs, initializer=batch.ignore_sigint) if jobs > 1
            else None)

    def fun(xs: np.ndarray) -> np.ndarray:
        if pool is None:
            costs = np.asarray(_evaluate_many((task, xs)), dtype=float)
        else:
            chunks = np.array_split(xs, min(jobs, len(xs)))
            out = list(pool.map(_evaluate_many, [(task, c) for c in chunks]))
            costs = np.concatenate([np.asarray(o, dtype=float) for o in out])
        batches.append(costs)
        points.append(np.array(xs, dtype=float))
        return costs

    def callback(res) -> None:
        history.append(float(res.fun))
        if progress:
            progress(res.nit, iterations, float(res.fun))
        return bool(should_stop is not None and should_stop())

    try:
        result = tcacs.minimize(fun, bounds, n_ants=ants, max_iter=iterations, tol=tol, seed=seed, callback=callback,
                                vectorized=True)
    finally:
        if pool is not None:
            pool.shutdown()
    return TuneOutcome(result, history, batches, points)


def confirm(task: Task, points: list[np.ndarray]) -> list[tuple[float, float]]:
    """(fast cost, MuJoCo cost) of search points: how closely the fast model tracks the twin."""
    twin = twin_task(task)
    return [(evaluate_fast(task, x), evaluate(twin, x)) for x in points]


def twin_task(task: Task) -> Task:
    """The same task on the MuJoCo twin."""
    return dataclasses.replace(task, model="twin")


def gains_toml(task: Task, result, history: list[float], settings: dict) -> str:
    """The tuned gains file: settings, seed, cost, evaluations and the weights found."""
    names, bounds = space(task.controller)
    preset = preset_from(task.controller, result.x)
    lines = ["# quad3dof tune result: load with --gains FILE (run, gains)", "[tune]",
             f'controller = "{task.controller}"', f'cost = "{task.cost}"',
             "scenarios = [" + ", ".join(f'"{s}"' for s in task.scenarios) + "]", f"rate_hz = {task.rate_hz!r}",
             f"seed = {settings['seed']}", f"ants = {settings['ants']}", f"iterations = {settings['iterations']}",
             f"tol = {settings['tol']!r}", f'model = "{task.model}"', f"best_cost = {float(result.fun)!r}",
             f"nfev = {int(result.nfev)}",
             f"nit = {int(result.nit)}", f'message = "{result.message}"',
             f"complete = {'false' if settings.get('interrupted') else 'true'}"
             + (f'  # stopped by {settings["interrupted"]}: the best point found so far' if settings.get("interrupted")
                else ""), "", "[search]"]
    for n, v, b in zip(names, result.x, bounds):
        lines.append(f"{n} = {float(v)!r}  # bounds [{b[0]}, {b[1]}]")
    lines += ["", "[weights]"]
    for k, v in dataclasses.asdict(preset).items():
        if isinstance(v, dict):
            continue
        val = "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, (list, tuple)) else repr(v)
        lines.append(f"{k} = {val}" if v is not None else f"# {k} = none")
    if isinstance(preset, DobcGains):
        lines += ["", "[weights.pid]"] + [f"{k} = " + ("[" + ", ".join(repr(float(x)) for x in v) + "]"
                                                      if isinstance(v, (list, tuple)) else repr(v))
                                         for k, v in dataclasses.asdict(preset.pid).items() if v is not None]
    if settings.get("confirm"):
        pairs = settings["confirm"]
        lines += ["", "[confirm]  # the fast model's cost against a MuJoCo run of the same candidate",
                  "fast = [" + ", ".join(repr(float(a)) for a, _ in pairs) + "]",
                  "twin = [" + ", ".join(repr(float(b)) for _, b in pairs) + "]",
                  f"max_relative_difference = "
                  f"{max((abs(a / b - 1) for a, b in pairs if math.isfinite(a + b) and b), default=math.inf):.6g}"]
    lines += ["", "[history]", "best_cost = [" + ", ".join(repr(float(h)) for h in history) + "]"]
    return "\n".join(lines) + "\n"


def load_gains(path) -> tuple[str, object]:
    """(controller, preset object) from a tuned gains file."""
    from quad3dof.twin import tomlfile

    doc = tomlfile.read(path, "gains TOML file")
    for key in ("tune", "search"):
        if not isinstance(doc.get(key), dict):
            raise InputError(f"{path}: [{key}]", "a gains file written by quad3dof tune (a [tune] and a [search] "
                             "table)", "missing" if key not in doc else doc[key])
    controller = doc["tune"].get("controller")
    if controller not in TUNABLE:
        raise InputError(f"{path}: tune.controller", f"one of {', '.join(TUNABLE)}",
                         "missing" if controller is None else controller)
    names, _ = space(controller)
    search = doc["search"]
    unknown = sorted(set(search) - set(names))
    if unknown:
        raise InputError(f"{path}: search.{unknown[0]}", f"a search variable of {controller} ({', '.join(names)})",
                         "unknown key")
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
