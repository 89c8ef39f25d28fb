"""The identified rig's file: what `identify --out` writes and every command reads.

One TOML document per identification, whatever the method:

- `[rig]`: the twin's terms (`twin.calibration.RigParameters`) and the physics step it was
  identified at; `twin.calibration.load` reads it (compare, run --params, export --params);
- `[gamma]`: the Gamma (Table 9's quantities) of that twin, its reduced model (`identification.
  gamma`): the fitted one for the paper's method; `gains --gammas FILE` and `run --gammas FILE`
  design on it (`design_model`);
- `[identification]`: method, command, cost, evaluations, stages, starts, the prior (and its
  strengths) and the anchor, what the logs cannot tell (`unpinned`) and the terms' posterior
  covariance (`posterior`, read by `read_posterior` for the prediction bands);
- `[terms.NAME]`: each identified term with its 95 % interval, its prior share and why the prior
  holds it when it does;
- `[scores]`: every window's score, training and validation, per family and by the moving-axes rule;
- `skipped`: the logs left out, with the reason.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quad3dof.identification import bands, fit, gamma as gamma_lib, scores, terms as T, windows
from quad3dof.core import tomlfile
from quad3dof.twin import calibration
from quad3dof.core.errors import InputError
from quad3dof.twin.gamma import GAMMA_NAMES, Gamma


def _window(w: windows.Window) -> dict:
    return {"log": w.log.source, "start_s": float(w.log.t_s[w.start]), "stop_s": float(w.log.t_s[w.stop - 1]),
            "rows": w.rows, "ended_by": w.ended_by, "family": w.family}


def _moving(m: scores.MovingScore) -> dict:
    return {"fit_percent": m.fit_percent, "rmse_deg": m.rmse_deg, "moving": [f"{p}: {a}" for p, a in m.moving],
            "still": [f"{p}: {a}" for p, a in m.still]}


def gamma_of(result: fit.Identification) -> Gamma:
    """The reduced model of an identification: the fitted one, or the twin's own Gamma."""
    return result.gamma if result.gamma is not None else gamma_lib.of_rig(result.parameters)


def _unpinned(u) -> dict:
    """A combination the logs do not pin, as TOML (no None: a key is left out)."""
    out = {"terms": [n for n, _ in u.terms], "weights": [w for _, w in u.terms], "experiment": u.experiment}
    if u.information is not None:
        out["information"] = u.information
    if u.correlation is not None:
        out["correlation"] = u.correlation
    return out


def document(result: fit.Identification, skipped: Sequence[tuple[str, str]] = (), command: str = "") -> dict:
    """The identification as the rig file's TOML document (see the module docstring)."""
    g = gamma_of(result)
    a = result.parameters.inertia_kgm2[1]
    doc: dict[str, Any] = {
        "rig": {**dataclasses.asdict(result.parameters), "timestep_s": result.timestep_s},
        "gamma": g.as_dict(),
        "identification": {
            "method": result.method, "command": command, "cost": result.cost, "nfev": result.nfev,
            "elapsed_s": result.elapsed_s, "stage_s": dict(result.stage_s),
            "anchor": f"{T.ANCHOR} = {a:.6g} kg m^2 (the MJCF's pitch inertia about the pivot: attitude data fix "
                      "torques over inertia only, identification/terms.py)",
            "prior": "the MJCF's handbook values (models/quad3dof.xml), the widths of identification/terms.py",
            "prior_strength": {
                "sd": {t.name: t.prior_sd for t in T.TERMS},
                "sd_of": "each term's prior sd in its fitted coordinate: of log(value) where the term is fitted in "
                         "logs (a relative width), else of the value [its unit]",
                "log": [t.name for t in T.TERMS if t.log],
                "rotor_spread_sd": T.ROTOR_SPREAD_SD, "arm_spread_sd": T.ARM_SPREAD_SD,
                "spread_of": "the rotors alike: each rotor's log thrust at W0 about the rotors' mean, and the CW "
                             "against the CCW drag arm's log, shrunk with these sds; informative data override them"},
            "start_state_sd": {"angle_deg": math.degrees(fit.START_ANGLE_SD_RAD),
                               "rate_dps": math.degrees(fit.START_RATE_SD_RAD_S),
                               "of": "each fitted segment's start state, estimated with the terms about the "
                                     "measured one with these prior sds"},
            "window_rule": "identification/windows.py: onset to the first stop, impact, the log's end or "
                           f"{windows.MAX_WINDOW_S:g} s; each window's first {windows.HORIZON_S:g} s fitted, "
                           "whole windows scored",
            "starts": [{"origin": s.origin, "cost0": s.cost0, "cost": s.cost} for s in result.starts],
            "train": [_window(w) for w in result.train], "validate": [_window(w) for w in result.validate],
            "unpinned": [_unpinned(u) for u in result.unpinned],
            **({} if result.posterior is None else {"posterior": {
                "terms": list(result.posterior.names),
                "covariance": [[float(v) for v in row] for row in np.asarray(result.posterior.covariance)],
                "band_scale": float(result.posterior.band_scale),
                "coordinates": "each term's fitted coordinate: log(value) for the terms in prior_strength.log, "
                               "else the value; the prediction bands draw from it (identification/bands.py)"}})},
        "terms": {e.name: {"unit": e.unit, "value": e.value, "low": e.low, "high": e.high,
                           "prior_share": e.prior_share, "held_by_prior": e.held_by_prior, "reason": e.reason,
                           "correlated_with": list(e.correlated_with)} for e in result.estimates},
        "scores": {
            "train": [dataclasses.asdict(s) | {"family": w.family} for w, s in zip(result.train, result.scores_train)],
            "validate": [dataclasses.asdict(s) | {"family": w.family}
                         for w, s in zip(result.validate, result.scores_validate)],
            "families": {"train": scores.family_means(result.train, result.scores_train),
                         "validate": scores.family_means(result.validate, result.scores_validate)},
            "moving_axes": {"rule": f"NRMSE fit over the axes whose logged angle moves >= {scores.MOVING_DEG:g} deg "
                                    "in the window, RMSE over the others (reference-fit.md)",
                            "train": _moving(scores.moving_score(result.scores_train)),
                            **({"validate": _moving(scores.moving_score(result.scores_validate))}
                               if result.validate else {})}},
        "skipped": [{"path": p, "reason": w} for p, w in skipped],
    }
    if result.reduced_scores:
        doc["scores"]["reduced_model_train"] = [dataclasses.asdict(s) for s in result.reduced_scores]
    return doc


def read_posterior(path: Path | str) -> bands.Posterior | None:
    """The terms' posterior covariance of a rig file (`[identification.posterior]`), or None when the
    file has none (the gamma method's, or a file written before it was recorded).

    Raises:
        InputError: a posterior that is not the terms' covariance (the file and field).
    """
    doc = tomlfile.read(path, "identified rig TOML file")
    ident = doc.get("identification", {})
    if not isinstance(ident, dict):
        raise InputError(f"{path}: identification", "a table", type(ident).__name__)
    table = ident.get("posterior")
    if table is None:
        return None
    if not isinstance(table, dict):
        raise InputError(f"{path}: identification.posterior", "a table with terms and covariance", type(table).__name__)
    try:
        names, cov = _known_terms(tuple(table.get("terms", ())), np.asarray(table.get("covariance"), dtype=float))
        return bands.Posterior(names, cov, table.get("band_scale", 1.0))
    except InputError as exc:
        raise InputError(f"{path}: identification.{exc.where}", exc.expected, exc.found) from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: identification.posterior.covariance", "a square matrix of numbers", str(exc)) \
            from None


#: the terms a posterior of a rig file written before the body dampers lists
TERMS_BEFORE_BODY_DAMPING = tuple(n for n in T.NAMES if not n.startswith("body_damping_"))


def _known_terms(names: tuple, cov: np.ndarray) -> tuple[tuple, np.ndarray]:
    """A posterior recorded before the body dampers (`TERMS_BEFORE_BODY_DAMPING`) on today's terms:
    the dampers with no variance (the file's rig holds them at their value); any other list as it
    is (`bands.Posterior` judges it)."""
    if names != TERMS_BEFORE_BODY_DAMPING or cov.shape != (len(names),) * 2:
        return names, cov
    order = [T.INDEX[n] for n in names]
    full = np.zeros((len(T.NAMES),) * 2)
    full[np.ix_(order, order)] = cov
    return T.NAMES, full


def read_gamma(path: Path | str) -> Gamma:
    """The `[gamma]` table of a rig file.

    Raises:
        InputError: no such table or a value that is not a valid Gamma (the file and field).
    """
    doc = tomlfile.read(path, "identified rig TOML file")
    table = doc.get("gamma")
    if not isinstance(table, dict):
        raise InputError(f"{path}: gamma", "a [gamma] table (quad3dof identify --out FILE writes it)", "missing")
    missing = [n for n in GAMMA_NAMES if n not in table]
    if missing:
        raise InputError(f"{path}: gamma.{missing[0]}", "present", "missing")
    for n in GAMMA_NAMES:
        v = table[n]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{path}: gamma.{n}", "a finite number", v)
    if not table["G4"] ** 2 < table["G3"] * table["G11"]:
        raise InputError(f"{path}: gamma.G4", f"G4^2 < G3 G11 = {table['G3'] * table['G11']:.6g} (the roll-yaw "
                         "inverse inertia must be positive definite)", table["G4"])
    try:
        return Gamma(**{n: float(table[n]) for n in GAMMA_NAMES})
    except ValueError as exc:
        raise InputError(f"{path}: gamma", "a valid Gamma set", str(exc)) from None


def design_model(path: Path | str):
    """The design model of a rig file: its `[gamma]`, with the twin's pendulum and damping per
    channel (`control.designs.channel_models`).

    Raises:
        InputError: the file is not a rig file (named by file and field).
    """
    from quad3dof.control import designs
    from quad3dof.twin import linear, model

    cal = calibration.load(path)
    g = read_gamma(path)
    hp = linear.hover_physics(model.build("handbook", parameters=cal))
    return designs.DesignModel(g, designs.channel_models(g, hp.mgh_nm, hp.damping), str(path))
