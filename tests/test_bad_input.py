"""The bad-input battery: every input surface refuses malformed input.

Each case builds one malformed input in tmp_path (derived from a shipped scenario, a
sample CSV log, a real .mat log and its manifest entry, a parameter or a gains file),
runs the CLI in-process and checks the contract: exit status 2, exactly one line on
stderr, ``quad3dof: error: ...`` naming the file (or option) and the field, row or
column, saying what was expected (and what was found), and nothing written where
``--out`` points.  Every case fails before any simulation, so the battery is fast.
"""

from __future__ import annotations

import shutil
import tomllib
import subprocess
import sys
from pathlib import Path

import numpy as np
import tomli_w
import pytest
import scipy.io

from quad3dof.cli import main
from quad3dof.core.errors import InputError
from support import REPO, SHARED

if not SHARED.is_dir():
    pytest.skip(f"needs {SHARED} (rig-data, logs/sample): its cases are made from them", allow_module_level=True)

SAMPLE = SHARED / "logs" / "sample"
RIG = SHARED / "rig-data"
REG = (REPO / "scenarios" / "regulation.toml").read_text()
LOG_LINES = (SAMPLE / "I_roll.csv").read_text().splitlines()[:40]  # header + 39 rows, 0.01 s apart
MAT = RIG / "data" / "RCP" / "OpenLoop" / "Pitch" / "Scenario_I.mat"
ENTRY = "[[log]]" + (RIG / "manifest.toml").read_text().split("[[log]]")[1].replace(
    "data/RCP/OpenLoop/Pitch/Scenario_I.mat", "x.mat")
GAINS = """[tune]
controller = "lqir-dg"
rate_hz = 50.0

[search]
log10_q_roll_rate = 0.0
log10_q_roll_angle = 2.3
log10_q_roll_int = 2.3
log10_q_pitch_rate = 0.0
log10_q_pitch_angle = 2.3
log10_q_pitch_int = 2.3
log10_q_yaw_rate = 0.0
log10_q_yaw_angle = 1.6
log10_q_yaw_int = 1.0
log10_r_d = 0.3
"""
RIGFILE = (REPO / "models" / "rig.toml").read_text()


# --- builders: each writes a bad file into tmp_path and returns the argv -------------------

def _sub(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def scenario(edit, *extra):
    """`run` on regulation.toml with an edit (old, new) or a whole text."""
    def build(t: Path) -> list[str]:
        text = edit if isinstance(edit, str) else _sub(REG, *edit)
        (t / "sc.toml").write_text(text)
        return ["run", str(t / "sc.toml"), "--out", str(t / "out"), "--no-record", *extra]
    return build


def cli(*argv):
    """Options only; OUT stands for the output folder, FILE for a plain file in tmp_path."""
    def build(t: Path) -> list[str]:
        (t / "file.txt").write_text("not a folder\n")
        return [str(t / "out") if a == "OUT" else str(t / "file.txt") if a == "FILE" else a for a in argv]
    return build


def _rows(edit) -> str:
    rows = [line.split(",") for line in LOG_LINES]
    rows = edit(rows) or rows
    return "\n".join(",".join(r) for r in rows) + "\n"


def _set(row: int, col: str, value: str):
    """Set a cell; row counts file lines (header = 1), as the messages do."""
    def edit(rows):
        rows[row - 1][rows[0].index(col)] = value
    return edit


def _scale(cols: tuple[str, ...], k: float):
    def edit(rows):
        for r in rows[1:]:
            for c in cols:
                j = rows[0].index(c)
                r[j] = f"{float(r[j]) * k:.9g}"
    return edit


def csv_log(edit=None, text: str | None = None, command: str = "identify"):
    """`identify LOG --out OUT/fit.toml` (or `replay LOG --out OUT`) on a bad CSV log."""
    def build(t: Path) -> list[str]:
        p = t / "log.csv"
        if isinstance(text, bytes):
            p.write_bytes(text)
        else:
            p.write_text(text if text is not None else _rows(edit))
        if command == "replay":
            return ["replay", str(p), "--out", str(t / "out"), "--no-record"]
        return ["identify", str(p), "--out", str(t / "out" / "fit.toml")]
    return build


def mat_log(entry=None, mat=None, raw: bytes | None = None, command: str = "convert"):
    """`convert x.mat --describe m.toml --out OUT/x.csv` on a real .mat log and its entry, edited."""
    def build(t: Path) -> list[str]:
        (t / "m.toml").write_text(_sub(ENTRY, *entry) if entry else ENTRY)
        if raw is not None:
            (t / "x.mat").write_bytes(MAT.read_bytes()[:raw] if isinstance(raw, int) else raw)
        elif mat is not None:
            m = {k: v for k, v in scipy.io.loadmat(MAT).items() if not k.startswith("__")}
            scipy.io.savemat(t / "x.mat", mat(m))
        else:
            shutil.copy(MAT, t / "x.mat")
        if command == "identify":
            return ["identify", "--manifest", str(t / "m.toml"), "--out", str(t / "out" / "fit.toml")]
        return ["convert", str(t / "x.mat"), "--describe", str(t / "m.toml"), "--out", str(t / "out" / "x.csv")]
    return build


def rig_file(edit, command: str = "gains"):
    """A rig file (the shipped models/rig.toml's [rig] and [gamma]) with one edit of its document,
    given to `gains --gammas` or `compare --params`."""
    def build(t: Path) -> list[str]:
        doc = {k: v for k, v in tomllib.loads(RIGFILE).items() if k in ("rig", "gamma")}
        edit(doc)
        (t / "p.toml").write_text(tomli_w.dumps(doc))
        if command == "compare":
            (t / "log.csv").write_text("\n".join(LOG_LINES) + "\n")
            return ["compare", str(t / "log.csv"), "--params", str(t / "p.toml"), "--out", str(t / "out")]
        return ["gains", "--controller", "lqir", "--gammas", str(t / "p.toml")]
    return build


def _set_key(table: str, key: str, value):
    def edit(doc):
        doc[table][key] = value
    return edit


def _drop(table: str, key: str | None = None):
    def edit(doc):
        if key is None:
            del doc[table]
        else:
            del doc[table][key]
    return edit


def gains_file(edit=None, text: str | None = None, command: str = "gains", controller: str = "lqir-dg"):
    def build(t: Path) -> list[str]:
        (t / "g.toml").write_text(text if text is not None else _sub(GAINS, *edit) if edit else GAINS)
        if command == "run":
            return ["run", "regulation", "--gains", str(t / "g.toml"), "--out", str(t / "out"), "--no-record"]
        return ["gains", "--controller", controller, "--gains", str(t / "g.toml")]
    return build


MJCF = (REPO / "models" / "quad3dof.xml").read_text()


def mjcf(edit, command: str = "run", variant: str = "nominal"):
    """A model variant file: the shipped MJCF with one edit, given to --model (the nominal variant
    writes the identified rig's inertia over the file's: the handbook variant runs the file's own)."""
    def build(t: Path) -> list[str]:
        (t / "rig.xml").write_text(edit if isinstance(edit, str) else _sub(MJCF, *edit))
        if command == "model":
            return ["model", "--model", str(t / "rig.xml")]
        return ["run", "regulation", "--model", str(t / "rig.xml"), "--variant", variant, "--out", str(t / "out"),
                "--no-record"]
    return build


def manifest_csv(entry: str):
    """`identify --manifest` with one CSV [[log]] entry (the sample log copied next to it)."""
    def build(t: Path) -> list[str]:
        (t / "log.csv").write_text("\n".join(LOG_LINES) + "\n")
        (t / "m.toml").write_text('[[log]]\nfile = "log.csv"\n' + entry)
        return ["identify", "--manifest", str(t / "m.toml"), "--out", str(t / "out" / "fit.toml")]
    return build


def _mat_nan(m):
    m["AHRS_S1"] = m["AHRS_S1"].copy()
    m["AHRS_S1"][50, 1] = np.nan
    return m


# --- the cases: (id, builder, substrings the one stderr line must contain) -------------------

SCENARIO_CASES = [
    ("sc-unknown-key", scenario(("[ahrs]\n", "[ahrs]\nnoise = 1.0\n")), ["sc.toml", "ahrs.noise", "known key"]),
    ("sc-unknown-expect-key", scenario(("[expect]\n", "[expect]\nfinal_err = 1.0\n")), ["sc.toml", "expect.final_err"]),
    ("sc-unknown-expect-table", scenario(("[expect]\n", "[expect.lqqr]\nrmse_deg = 1.0\n[expect]\n")),
     ["sc.toml", "expect.lqqr", "controller table"]),
    ("sc-duplicate-key", scenario(("seed = 1\n", "seed = 1\nseed = 2\n")), ["sc.toml", "line 9", "valid TOML"]),
    ("sc-duplicate-table", scenario(("[ahrs]\n", "[initial]\nrates_dps = [0.0, 0.0, 0.0]\n[ahrs]\n")),
     ["sc.toml", "line", "valid TOML"]),
    ("sc-truncated", scenario(REG[:REG.index("[setpoint]") + 5]), ["sc.toml", "line", "valid TOML"]),
    ("sc-empty", scenario(""), ["sc.toml", "name", "present"]),
    ("sc-duration-string", scenario(("duration_s = 30.0", 'duration_s = "30"')), ["sc.toml", "duration_s", "finite number"]),
    ("sc-duration-negative", scenario(("duration_s = 30.0", "duration_s = -5.0")), ["sc.toml", "duration_s", "> 0", "-5.0"]),
    ("sc-duration-zero", scenario(("duration_s = 30.0", "duration_s = 0")), ["sc.toml", "duration_s", "> 0"]),
    ("sc-duration-nan", scenario(("duration_s = 30.0", "duration_s = nan")), ["sc.toml", "duration_s", "finite"]),
    ("sc-duration-below-a-tick", scenario('name = "short"\nduration_s = 0.001\nrate_hz = 50.0\n'),
     ["sc.toml", "duration_s", "controller period"]),
    ("sc-rate-zero", scenario(("rate_hz = 50.0", "rate_hz = 0.0")), ["sc.toml", "rate_hz", "> 0"]),
    ("sc-rate-negative", scenario(("rate_hz = 50.0", "rate_hz = -50.0")), ["sc.toml", "rate_hz", "> 0"]),
    ("sc-rate-not-dividing", scenario(("rate_hz = 50.0", "rate_hz = 30.0")), ["sc.toml", "rate_hz", "1000 Hz", "30 Hz"]),
    ("sc-rate-above-physics", scenario(("rate_hz = 50.0", "rate_hz = 2000.0")), ["sc.toml", "rate_hz", "divides"]),
    ("sc-rate-below-1-hz", scenario(("rate_hz = 50.0", "rate_hz = 0.5")), ["sc.toml", "rate_hz", ">= 1 Hz"]),
    ("sc-seed-float", scenario(("seed = 1", "seed = 1.5")), ["sc.toml", "seed", "integer"]),
    ("sc-seed-negative", scenario(("seed = 1", "seed = -1")), ["sc.toml", "seed", ">= 0"]),
    ("sc-delay-ticks", scenario(("seed = 1", "seed = 1\ndelay_ticks = 2")), ["sc.toml", "delay_ticks", "0 or 1"]),
    ("sc-controller-type", scenario(('controller = "lqir-dg"', "controller = 3")), ["sc.toml", "controller", "str"]),
    ("sc-controller-unknown", scenario(('controller = "lqir-dg"', 'controller = "lqg"')),
     ["sc.toml", "controller", "lqir-dg", "lqg"]),
    ("sc-variant-unknown", scenario(('variant = "nominal"', 'variant = "heavy"')), ["sc.toml", "variant", "nominal", "heavy"]),
    ("sc-design-variant-unknown", scenario(('variant = "nominal"', 'variant = "nominal"\ndesign_variant = "light"')),
     ["sc.toml", "design_variant", "light"]),
    ("sc-name-path", scenario(('name = "regulation"', 'name = "../escape"')), ["sc.toml", "name", "file-name stem"]),
    ("sc-name-empty", scenario(('name = "regulation"', 'name = ""')), ["sc.toml", "name", "file-name stem"]),
    ("sc-initial-string", scenario(("attitude_deg = [10.0, -8.0, 20.0]", 'attitude_deg = "level"')),
     ["sc.toml", "initial.attitude_deg", "list of 3"]),
    ("sc-initial-nan", scenario(("rates_dps = [0.0, 0.0, 0.0]", "rates_dps = [0.0, nan, 0.0]")),
     ["sc.toml", "initial.rates_dps[1]", "finite"]),
    ("sc-initial-beyond-stop", scenario(("attitude_deg = [10.0, -8.0, 20.0]", "attitude_deg = [100.0, -8.0, 20.0]")),
     ["sc.toml", "initial.attitude_deg", "roll", "stops"]),
    ("sc-setpoint-shape", scenario(("attitude_deg = [0.0, 0.0, 0.0]", "attitude_deg = [0.0, 0.0]")),
     ["sc.toml", "setpoint.attitude_deg", "list of 3"]),
    ("sc-setpoint-type", scenario(('type = "constant"', 'type = "sine"')), ["sc.toml", "setpoint.type", "square", "sine"]),
    ("sc-square-no-frequency", scenario(('type = "constant"', 'type = "square"\namplitude_deg = [5.0, 5.0, 0.0]')),
     ["sc.toml", "setpoint.frequency_hz", "> 0"]),
    ("sc-ahrs-negative-noise", scenario(("rate_noise_dps = 0.3", "rate_noise_dps = -0.3")),
     ["sc.toml", "ahrs.rate_noise_dps", ">= 0"]),
    ("sc-ahrs-rates-kind", scenario(("rate_noise_dps = 0.3", 'rate_noise_dps = 0.3\nrates = "gyro"')),
     ["sc.toml", "ahrs.rates", "gyro"]),
    ("sc-disturbance-end-before-start", scenario(REG + '[[disturbance]]\ntype = "torque"\nstart_s = 5.0\nend_s = 2.0\n'
                                                  'torque_nm = [0.1, 0.0, 0.0]\n'),
     ["sc.toml", "disturbance[0].end_s", "after start_s"]),
    ("sc-disturbance-after-the-run", scenario(REG + '[[disturbance]]\ntype = "torque"\nstart_s = 40.0\nend_s = 45.0\n'
                                               'torque_nm = [0.1, 0.0, 0.0]\n'),
     ["sc.toml", "disturbance[0].start_s", "duration_s = 30"]),
    ("sc-disturbance-shape", scenario(REG + '[[disturbance]]\ntype = "torque"\nstart_s = 5.0\nend_s = 6.0\n'
                                       'torque_nm = [0.1, 0.0]\n'), ["sc.toml", "disturbance[0].torque_nm", "list of 3"]),
    ("sc-disturbance-type", scenario(REG + '[[disturbance]]\ntype = "wind"\nstart_s = 5.0\nend_s = 6.0\n'),
     ["sc.toml", "disturbance[0].type", "rotor-speed, torque", "wind"]),
    ("sc-expect-negative", scenario(("final_error_deg = 0.5", "final_error_deg = -0.5")),
     ["sc.toml", "expect.final_error_deg", ">= 0"]),
    ("sc-expect-window-zero", scenario(("settle_window_s = 5.0", "settle_window_s = 0.0")),
     ["sc.toml", "expect.settle_window_s", "(0, duration_s"]),
    ("sc-comparison-samples", scenario('kind = "comparison"\nname = "c"\nscenarios = ["regulation"]\nsamples = 0\n'),
     ["sc.toml", "samples", ">= 1"]),
    ("sc-comparison-controllers", scenario('kind = "comparison"\nname = "c"\nscenarios = ["regulation"]\n'
                                           'controllers = ["lqr", "h-infinity"]\n'), ["sc.toml", "controllers"]),
]

CLI_CASES = [
    ("cli-jobs-negative", cli("run", "comparison", "--jobs", "-2", "--out", "OUT"), ["--jobs", "integer >= 1", "-2"]),
    ("cli-jobs-text", cli("run", "regulation", "--jobs", "two", "--out", "OUT"), ["--jobs", "integer >= 1", "two"]),
    ("cli-jobs-single-scenario", cli("run", "regulation", "--jobs", "2", "--out", "OUT"), ["--jobs", "single scenario"]),
    ("cli-rate-zero", cli("run", "regulation", "--rate", "0", "--out", "OUT"), ["--rate", "positive"]),
    ("cli-rate-not-dividing", cli("run", "regulation", "--rate", "33.3", "--out", "OUT"), ["--rate", "1000 Hz", "33.3"]),
    ("cli-rate-nan", cli("run", "regulation", "--rate", "nan", "--out", "OUT"), ["--rate", "finite"]),
    ("cli-variant-unknown", cli("run", "regulation", "--variant", "heavy", "--out", "OUT"), ["--variant", "heavy"]),
    ("cli-preset-unknown", cli("run", "regulation", "--preset", "best", "--out", "OUT"), ["--preset", "best"]),
    ("cli-seed-float", cli("run", "regulation", "--seed", "1.5", "--out", "OUT"), ["--seed", "non-negative integer"]),
    ("cli-seed-exponent", cli("run", "regulation", "--seed", "1e3", "--out", "OUT"), ["--seed", "1e3"]),
    ("cli-duration-below-a-tick", cli("run", "regulation", "--duration", "0.001", "--out", "OUT"),
     ["--duration", "controller period"]),
    ("cli-duration-huge", cli("run", "regulation", "--duration", "1e308", "--out", "OUT"), ["--duration", "ticks"]),
    ("cli-out-is-a-file", cli("run", "regulation", "--duration", "1", "--out", "FILE"), ["--out", "file.txt is a file"]),
    ("cli-gammas-missing", cli("run", "regulation", "--gammas", "nothere.toml", "--out", "OUT"), ["--gammas", "nothere.toml"]),
    ("cli-gains-rate-not-dividing", cli("gains", "--controller", "lqir-dg", "--rate", "37"), ["--rate", "1000 Hz", "37"]),
    ("cli-gains-rate-below-1-hz", cli("gains", "--controller", "lqir", "--rate", "0.05"), ["--rate", ">= 1 Hz"]),
    ("cli-rd-negative", cli("gains", "--controller", "lqir-dg", "--rd", "-1"), ["--rd", "R_d > R", "-1"]),
    ("cli-rd-equal-r", cli("gains", "--controller", "lqir-dg", "--rd", "1.0"), ["--rd", "R_d must exceed R"]),
    ("cli-rd-mimo-below-r", cli("gains", "--controller", "lqir-dg-mimo", "--rd", "0.5"), ["--rd", "R_d must exceed R"]),
    ("cli-rd-wrong-controller", cli("gains", "--controller", "pid", "--rd", "2"), ["--rd", "lqir-dg"]),
    ("cli-tune-ants", cli("tune", "--controller", "lqr", "--ants", "1", "--out", "OUT/g.toml"), ["--ants", "integer >= 2"]),
    ("cli-tune-iterations", cli("tune", "--controller", "lqr", "--iterations", "0", "--out", "OUT/g.toml"),
     ["--iterations", "integer >= 1"]),
    ("cli-tune-confirm", cli("tune", "--controller", "lqr", "--confirm", "-1", "--out", "OUT/g.toml"),
     ["--confirm", "integer >= 0"]),
    ("cli-tune-tol", cli("tune", "--controller", "lqr", "--tol", "0", "--out", "OUT/g.toml"), ["--tol", "> 0"]),
    ("cli-tune-rate", cli("tune", "--controller", "lqr", "--rate", "33", "--out", "OUT/g.toml"), ["--rate", "1000 Hz"]),
    ("cli-tune-duration", cli("tune", "--controller", "lqr", "--duration", "-1", "--out", "OUT/g.toml"),
     ["--duration", "3600 s", "-1"]),
    ("cli-tune-duration-below-a-tick", cli("tune", "--controller", "lqir", "--duration", "1e-300", "--out", "OUT/g.toml"),
     ["--duration", "controller period"]),
    ("cli-tune-cost", cli("tune", "--controller", "lqr", "--cost", "ise", "--out", "OUT/g.toml"), ["--cost", "itse", "ise"]),
    ("cli-tune-untunable", cli("tune", "--controller", "lqir-dg-mimo", "--out", "OUT/g.toml"), ["--controller"]),
    ("cli-identify-method", cli("identify", str(SAMPLE / "I_roll.csv"), "--method", "lsq", "--out", "OUT/f.toml"),
     ["--method", "twin", "gamma"]),
    ("cli-identify-starts", cli("identify", str(SAMPLE / "I_roll.csv"), "--starts", "0", "--out", "OUT/f.toml"),
     ["--starts", "integer >= 1"]),
    ("cli-identify-out-is-a-folder", cli("identify", str(SAMPLE / "I_roll.csv"), "--out", "."), ["--out", "is a folder"]),
    ("cli-identify-nothing-to-fit", cli("identify", "--manifest", str(RIG / "manifest.toml"), "--kind", "closed-loop",
                                        "--match", "*pitch_LQR1*", "--out", "OUT/f.toml"),
     ["LOG or --manifest", "free motion", "compare re-runs it"]),
    ("cli-replay-free", cli("replay", str(SAMPLE / "I_roll.csv"), "--free", "rol", "--out", "OUT"), ["--free", "rol"]),
    ("cli-replay-free-locked-by-variant", cli("replay", str(SAMPLE / "I_roll.csv"), "--variant", "roll", "--free", "pitch",
                                              "--out", "OUT"), ["--free", "variant 'roll'", "pitch"]),
    ("cli-compare-bare-mat", cli("compare", str(MAT), "--out", "OUT"), ["Scenario_I.mat", "the manifest that describes it"]),
    ("cli-model-not-mjcf", cli("model", "--model", "FILE"), ["file.txt", "MJCF"]),
    ("cli-convert-missing-arguments", cli("convert", str(MAT)), ["convert", "--describe"]),
]

HEADER = LOG_LINES[0]
CSV_CASES = [
    ("csv-missing-column", csv_log(text="\n".join(",".join(c for c in line.split(",")[:9] + line.split(",")[10:])
                                                  for line in LOG_LINES) + "\n"),
     ["log.csv", "header", "omega3_rpm", "missing"]),
    ("csv-nan-cell", csv_log(_set(5, "phi_deg", "NaN")), ["log.csv", "row 5", "phi_deg", "finite"]),
    ("csv-inf-cell", csv_log(_set(8, "q_dps", "inf")), ["log.csv", "row 8", "q_dps", "finite"]),
    ("csv-empty-cell", csv_log(_set(5, "theta_deg", "")), ["log.csv", "row 5", "theta_deg", "a number"]),
    ("csv-text-cell", csv_log(_set(7, "p_dps", "fast")), ["log.csv", "row 7", "p_dps", "fast"]),
    ("csv-time-backwards", csv_log(_set(6, "t_s", "0.01")), ["log.csv", "row 6", "t_s", "strictly increasing"]),
    ("csv-time-repeated", csv_log(_set(6, "t_s", "0.03")), ["log.csv", "row 6", "t_s", "0.03 after 0.03"]),
    ("csv-gap", csv_log(lambda rows: rows[:10] + rows[11:]), ["log.csv", "row 11", "t_s", "gap"]),
    ("csv-truncated-last-line", csv_log(text="\n".join(LOG_LINES)[:-30]), ["log.csv", "row 40", "11 cells"]),
    ("csv-empty-file", csv_log(text=""), ["log.csv", "header row", "empty"]),
    ("csv-blank-lines", csv_log(text="\n\n\n"), ["log.csv", "header row", "empty"]),
    ("csv-header-only", csv_log(text=HEADER + "\n"), ["log.csv", "data row", "none"]),
    ("csv-one-row", csv_log(text="\n".join(LOG_LINES[:2]) + "\n"), ["log.csv", "two data rows"]),
    ("csv-duplicate-column", csv_log(text="\n".join(line + "," + line.split(",")[1] for line in LOG_LINES) + "\n"),
     ["log.csv", "header", "unique", "phi_deg"]),
    ("csv-semicolons", csv_log(text="\n".join(line.replace(",", ";") for line in LOG_LINES) + "\n"),
     ["log.csv", "header", "t_s"]),
    ("csv-not-utf8", csv_log(text=b"\xff\xfe\x00t\x00_\x00s"), ["log.csv", "UTF-8"]),
    ("csv-angles-in-radians", csv_log(_scale(("phi_deg", "theta_deg", "psi_deg"), np.pi / 180)),
     ["log.csv", "column phi_deg", "radians"]),
    ("csv-rates-in-rad-s", csv_log(_scale(("p_dps", "q_dps", "r_dps"), np.pi / 180)), ["log.csv", "column p_dps", "rad/s"]),
    ("csv-time-in-ms", csv_log(_scale(("t_s",), 1000.0)), ["log.csv", "column phi_deg", "t_s not in seconds"]),
    ("csv-rotor-rad-s", csv_log(_scale(("omega1_rpm", "omega2_rpm", "omega3_rpm", "omega4_rpm"), np.pi / 30)),
     ["log.csv", "row 2", "omega1_rpm", "rad/s instead of rpm"]),
    ("csv-rotor-negative", csv_log(_set(4, "omega2_rpm", "-2000")), ["log.csv", "row 4", "omega2_rpm", "0 or 700"]),
    ("csv-roll-beyond-180", csv_log(_set(3, "phi_deg", "370")), ["log.csv", "row 3", "phi_deg", "+-180"]),
    ("csv-pitch-beyond-90", csv_log(_set(3, "theta_deg", "95")), ["log.csv", "row 3", "theta_deg", "+-90"]),
    ("csv-compare-too-short", lambda t: (t / "log.csv").write_text("\n".join(LOG_LINES[:4]) + "\n") and
     ["compare", str(t / "log.csv"), "--out", str(t / "out")], ["log.csv", "free motion"]),
    ("csv-replay-uneven", csv_log(_set(10, "t_s", "0.0805"), command="replay"), ["log.csv", "t_s", "evenly spaced"]),
    ("csv-replay-rate", csv_log(_scale(("t_s",), 3.0), command="replay"), ["log.csv", "column t_s", "1000 Hz"]),
    ("csv-replay-start-beyond-stop", csv_log(_set(2, "phi_deg", "44.5"), command="replay"),
     ["log.csv", "row 2", "roll", "stops"]),
]

MAT_CASES = [
    ("mat-missing-variable", mat_log(mat=lambda m: {k: v for k, v in m.items() if k != "AHRS_rate_S1"}),
     ["m.toml", "rates.var", "AHRS_rate_S1"]),
    ("mat-wrong-shape", mat_log(mat=lambda m: {**m, "AHRS_S1": m["AHRS_S1"][:, :2]}), ["m.toml", "angles.columns", "below 2"]),
    ("mat-3d-variable", mat_log(mat=lambda m: {**m, "AHRS_S1": np.zeros((501, 3, 2))}), ["m.toml", "angles.var", "2-D"]),
    ("mat-row-mismatch", mat_log(mat=lambda m: {**m, "AHRS_S1": m["AHRS_S1"][:100]}), ["m.toml", "rates.var", "as many rows"]),
    ("mat-nan-row", mat_log(mat=_mat_nan), ["m.toml", "angles, row 50", "finite"]),
    ("mat-text-variable", mat_log(mat=lambda m: {**m, "AHRS_S1": np.array(["up", "dn"])}),
     ["m.toml", "angles.var", "real numeric array"]),
    ("mat-complex-variable", mat_log(mat=lambda m: {**m, "Omega_S1": m["Omega_S1"] * 1j}),
     ["m.toml", "omega.var", "real numeric array", "complex"]),
    ("mat-truncated", mat_log(raw=MAT.stat().st_size // 2), ["x.mat", "readable MATLAB"]),
    ("mat-truncated-header", mat_log(raw=100), ["x.mat", "readable MATLAB"]),
    ("mat-empty-file", mat_log(raw=b""), ["x.mat", "readable MATLAB"]),
    ("mat-not-a-mat-file", mat_log(raw=b"t_s,phi_deg\n0,1\n" * 20), ["x.mat", "readable MATLAB"]),
    ("mat-degrees-as-radians", mat_log(entry=('unit = "deg"', 'unit = "rad"')), ["m.toml", "angles.unit", "rad"]),
    ("mat-deg-s-as-rad-s", mat_log(entry=('unit = "deg/s"', 'unit = "rad/s"')), ["m.toml", "rates.unit", "factor of 10"]),
    ("mat-rad-s-as-rpm", mat_log(entry=('unit = "rad/s"\nrole', 'unit = "rpm"\nrole')), ["m.toml", "omega, row 0", "rpm"]),
    ("mat-unit-not-a-string", mat_log(entry=('unit = "deg"', 'unit = ["deg"]')), ["m.toml", "angles.unit", "one of deg, rad"]),
    ("mat-unknown-layout-key", mat_log(entry=("sign = 1\n", "sign = 1\nscale = 2.0\n")), ["m.toml", "angles.scale", "known key"]),
    ("mat-unknown-entry-key", mat_log(entry=('kind = "open-loop"', 'kind = "open-loop"\nfrob = 1')),
     ["m.toml", "log[0].frob", "known key"]),
    ("mat-duplicate-key", mat_log(entry=('kind = "open-loop"', 'kind = "open-loop"\nkind = "closed-loop"')),
     ["m.toml", "line 5", "valid TOML"]),
    ("mat-motors-on-after-the-log", mat_log(entry=("motors_on_s = 5.0", "motors_on_s = 500.0")),
     ["m.toml", "motors_on_s", "within the log"]),
    ("mat-leading-rows-text", mat_log(entry=("leading_invalid_rows = 4", 'leading_invalid_rows = "four"')),
     ["m.toml", "leading_invalid_rows", "four"]),
    ("mat-leading-rows-float", mat_log(entry=("leading_invalid_rows = 4", "leading_invalid_rows = 4.7")),
     ["m.toml", "leading_invalid_rows", "4.7"]),
    ("mat-sample-time-bool", mat_log(entry=("sample_time_s = 0.02", "sample_time_s = true")), ["m.toml", "sample_time_s"]),
    ("mat-sign-bool", mat_log(entry=("sign = 1", "sign = true")), ["m.toml", "angles.sign", "1 or -1"]),
    ("mat-drop-flag-text", mat_log(entry=("drop_leading_invalid = true", 'drop_leading_invalid = "yes"')),
     ["m.toml", "drop_leading_invalid", "true or false"]),
    ("mat-axes-duplicate", mat_log(entry=('axes = ["roll", "pitch", "yaw"]', 'axes = ["roll", "roll", "yaw"]')),
     ["m.toml", "angles.axes", "distinct"]),
    ("mat-manifest-file-missing", mat_log(entry=('file = "x.mat"', 'file = "y.mat"'), command="identify"),
     ["m.toml", "y.mat", "file", "existing .mat"]),
    ("mat-manifest-key-typo", mat_log(entry=('file = "x.mat"', 'fiel = "x.mat"'), command="identify"),
     ["m.toml", "log[0].fiel", "found 'fiel'", "the nearest is file"]),
    ("mat-manifest-does-not-describe-it", mat_log(entry=('file = "x.mat"', 'file = "other.mat"')),
     ["m.toml", "[[log]] entry", "x.mat"]),
]

PARAM_CASES = [
    ("rig-gamma-not-definite", rig_file(_set_key("gamma", "G4", 1e3)), ["p.toml", "gamma.G4", "G4^2 < G3 G11"]),
    ("rig-gamma-missing", rig_file(_drop("gamma")), ["p.toml", "gamma", "[gamma] table"]),
    ("rig-gamma-text", rig_file(_set_key("gamma", "G3", "42")), ["p.toml", "gamma.G3", "finite number"]),
    ("rig-gamma-negative-inverse-inertia", rig_file(_set_key("gamma", "G8", -18.5)), ["p.toml", "gamma", "G8"]),
    ("rig-inertia-not-a-body", rig_file(_set_key("rig", "inertia_kgm2", [0.01, 0.03, 0.1, 0.0]), command="compare"),
     ["p.toml", "rig.inertia_kgm2", "rigid body"]),
    ("rig-unknown-key", rig_file(_set_key("rig", "wind_nm", 1.0), command="compare"), ["p.toml", "rig.wind_nm"]),
    ("rig-missing-drag-exponent", rig_file(_drop("rig", "drag_exponent"), command="compare"),
     ["p.toml", "rig.drag_exponent", "missing"]),
    ("rig-negative-lag", rig_file(_set_key("rig", "motor_tau_s", -0.02), command="compare"),
     ["p.toml", "rig.motor_tau_s", "[0, 5] s"]),
]

GAINS_CASES = [
    ("gains-no-search-table", gains_file(text='[tune]\ncontroller = "lqir-dg"\n'), ["g.toml", "[search]", "missing"]),
    ("gains-not-a-gains-file", gains_file(text=REG), ["g.toml", "[tune]", "missing"]),
    ("gains-unknown-controller", gains_file(('controller = "lqir-dg"', 'controller = "lqg"')),
     ["g.toml", "tune.controller", "lqg"]),
    ("gains-missing-variable", gains_file(("log10_r_d = 0.3\n", "")), ["g.toml", "search.log10_r_d", "missing"]),
    ("gains-unknown-variable", gains_file(("log10_q_roll_rate", "log10_q_roll_rat")),
     ["g.toml", "search.log10_q_roll_rat", "found 'log10_q_roll_rat'", "the nearest is log10_q_roll_rate"]),
    ("gains-text-value", gains_file(("log10_q_yaw_int = 1.0", 'log10_q_yaw_int = "high"')),
     ["g.toml", "search.log10_q_yaw_int", "finite number"]),
    ("gains-nan-value", gains_file(("log10_q_yaw_int = 1.0", "log10_q_yaw_int = nan")), ["g.toml", "search.log10_q_yaw_int"]),
    ("gains-overflowing-weight", gains_file(("log10_q_roll_angle = 2.3", "log10_q_roll_angle = 400.0")),
     ["g.toml", "search.log10_q_roll_angle", "within +-12"]),
    ("gains-rd-below-r", gains_file(("log10_r_d = 0.3", "log10_r_d = -0.3")), ["g.toml", "search.log10_r_d", "R_d > R"]),
    ("gains-rd-equal-r", gains_file(("log10_r_d = 0.3", "log10_r_d = 0.0"), command="run"),
     ["g.toml", "search.log10_r_d", "saddle point"]),
    ("gains-duplicate-key", gains_file(("log10_r_d = 0.3", "log10_r_d = 0.3\nlog10_r_d = 0.4")),
     ["g.toml", "line 16", "valid TOML"]),
    ("gains-for-another-controller", gains_file(controller="lqr"), ["--gains", "--controller lqr", "lqir-dg"]),
]

MODEL_CASES = [
    ("model-negative-inertia", mjcf(('fullinertia="0.027871604 ', 'fullinertia="-0.027871604 '), variant="handbook"),
     ["rig.xml", "compiles", "inertia must have positive eigenvalues"]),
    ("model-no-rotor-radius", mjcf(('<numeric name="rotor_radius_m" data="0.1016"/>', '')),
     ["model <custom> numeric 'rotor_radius_m'", "present", "missing"]),
    ("model-one-ring-radius", mjcf(('<numeric name="ring_radius_m" data="0.30 0.26"/>',
                                    '<numeric name="ring_radius_m" data="0.30"/>'), command="model"),
     ["'ring_radius_m'", "2 finite positive values"]),
    ("model-zero-mass", mjcf(('mass="1.074"', 'mass="0"'), command="model"), ["rig.xml", "compiles", "mass and inertia"]),
    ("model-zero-inertia", mjcf(('diaginertia="2e-4 3e-4 2e-4"', 'diaginertia="0 0 0"')), ["rig.xml", "compiles"]),
    ("model-truncated", mjcf(MJCF[:3000], command="model"), ["rig.xml", "readable MJCF", "XML parse error"]),
    ("model-missing-file", cli("run", "regulation", "--model", "nothere.xml", "--out", "OUT"), ["nothere.xml", "MJCF"]),
    ("comparison-negative-inertia-pct", scenario('kind = "comparison"\nname = "c"\nscenarios = ["regulation"]\n'
                                                 '[perturbation]\ninertia_pct = -5.0\n'),
     ["sc.toml", "perturbation.inertia_pct", ">= 0"]),
    ("comparison-reversed-range", scenario('kind = "comparison"\nname = "c"\nscenarios = ["regulation"]\n'
                                           '[perturbation]\ncg_height_m = [0.03, 0.01]\n'),
     ["sc.toml", "perturbation.cg_height_m", "low <= high"]),
    ("comparison-unknown-key", scenario('kind = "comparison"\nname = "c"\nscenarios = ["regulation"]\nrepeats = 3\n'),
     ["sc.toml", "repeats", "known key"]),
    ("manifest-csv-free-string", manifest_csv('free = "roll"\n'), ["m.toml", "log.csv", "free", "list of axes"]),
    ("manifest-csv-window-reversed", manifest_csv('free = ["roll"]\nwindow_s = [0.3, 0.1]\n'),
     ["m.toml", "log.csv", "window_s", "t0 < t1"]),
    ("manifest-no-entries", lambda t: (t / "m.toml").write_text("# no [[log]] here\n") and
     ["identify", "--manifest", str(t / "m.toml"), "--out", str(t / "out" / "fit.toml")], ["m.toml", "[[log]]"]),
]

CASES = SCENARIO_CASES + CLI_CASES + CSV_CASES + MAT_CASES + PARAM_CASES + GAINS_CASES + MODEL_CASES


def test_the_battery_is_big_enough():
    ids = [c[0] for c in CASES]
    assert len(set(ids)) == len(ids) >= 60


@pytest.mark.parametrize("build,needles", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_one_line_and_no_output(build, needles, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a default output folder (runs/...) would land here, and be seen
    argv = build(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own refusals (choices): exit status 2, one line
        rc = exc.code
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert rc == 2, (argv, cap.err)
    assert len(lines) == 1, cap.err
    line = lines[0]
    assert line.startswith("quad3dof: error: ") and "Traceback" not in cap.err
    assert "expected" in line or "invalid choice" in line, line
    for needle in needles:
        assert needle in line, (needle, line)
    out = tmp_path / "out"
    assert not out.exists() or not any(out.iterdir()), sorted(out.iterdir())
    assert not (tmp_path / "runs").exists()
    assert not list(tmp_path.glob("*.part")) and cap.out == ""


@pytest.mark.parametrize("build,needle", [
    (mat_log(raw=100), "x.mat"),
    (scenario(("seed = 1\n", "seed = 1\nseed = 2\n")), "line 9"),
], ids=["truncated-mat", "duplicate-key"])
def test_console_script_shows_no_traceback(build, needle, tmp_path):
    argv = build(tmp_path)
    exe = Path(sys.executable).with_name("quad3dof")
    cmd = [str(exe), *argv] if exe.exists() else [sys.executable, "-m", "quad3dof", *argv]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "expected" in lines[0]
    assert not (tmp_path / "out").exists()


def test_controller_weights_refused_at_the_boundary():
    """Weights reach the designs only through StateWeights (presets, tuned gains files)."""
    from quad3dof.control import game, lqr
    from quad3dof.control.base import ChannelModel
    from quad3dof.control.designs import StateWeights

    with pytest.raises(InputError, match=r"weights\.roll.*semi-definite"):
        StateWeights((1.0, -200.0, 200.0), (1.0, 200.0, 200.0), (1.0, 40.0, 10.0), r_d=2.0)
    with pytest.raises(InputError, match=r"weights\.r\b"):
        StateWeights((1.0, 200.0, 200.0), (1.0, 200.0, 200.0), (1.0, 40.0, 10.0), r=0.0)
    with pytest.raises(InputError, match=r"weights\.r_d"):
        StateWeights((1.0, 200.0, 200.0), (1.0, 200.0, 200.0), (1.0, 40.0, 10.0), r_d=float("nan"))
    # the paper's literal 4-state augmentation: refused naming the direction no gain can steer
    ch = ChannelModel(a=np.array([[0.0, 0.0], [1.0, 0.0]]), b=np.array([[1.0], [0.0]]))
    a4, b4 = game.four_state_augmentation(ch.a, ch.b)
    with pytest.raises(game.InfeasibleGame, match=r"not stabilizable.*integral\(rate\)"):
        game.lqir_dg(a4, b4, (1.0, 1.0, 1.0, 1.0), 1.0, 2.0)
    assert lqr.augmented_continuous(ch)[0].shape == (3, 3)  # the well-posed 3-state reading


def test_compare_of_closed_loop_logs_only_records_without_a_traceback(tmp_path, capsys):
    """No open-loop log to replay: the recording holds none (an empty batch raised ValueError)."""
    argv = ["compare", "--manifest", str(RIG / "manifest.toml"), "--kind", "closed-loop",
            "--match", "*PID_d_1*", "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    assert (tmp_path / "out" / "compare.json").exists() and (tmp_path / "out" / "compare.rrd").exists()
