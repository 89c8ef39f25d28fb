"""`compare --impl sil|pil`: closed-loop rig logs re-run on the twin through their own chain
exported as C.  Per tick the compiled chain equals its float32 reference bit for bit, and the
float64 Python rig chain (control.rig_chain, a second implementation written from the
manifest) within a stated bound on the same measurements; the re-run's score stays within a
stated bound of the Python re-run's; PIL equals SIL bit for bit."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from quad3dof.cli import main
from quad3dof.embedded import rig_logs, sil
from quad3dof.embedded.reference import Float32Chain
from quad3dof.control import rig_chain
from quad3dof.identification import compare, workflow

from support import needs_pil, same_step

MANIFEST = Path(__file__).resolve().parent.parent.parent / "shared" / "rig-data" / "manifest.toml"
RIG_FILE = Path(__file__).resolve().parent.parent / "models" / "rig.toml"
needs_data = pytest.mark.skipif(not MANIFEST.is_file(), reason=f"the shared rig data ({MANIFEST}) is not there")
#: |SIL - Python rig chain| per rotor command on the same measurements [rpm]: float32 rounds a
#: 1300-6000 rpm command at 1.2e-4 to 4.9e-4 rpm, and the rig chain allocates by (4 hover^2 + U3
#: +- 2 U2) / 4 where the export computes hover^2 + (U2 / 2 + U3 / 4); measured worst over the 15
#: expressible logs 0.0038 rpm (test4, the LQIR-DG's integrators carrying the rounding over
#: 10 000 ticks); the bound leaves 5x
SAME_INPUT_BOUND_RPM = 0.02
#: the SIL re-run's RMSE against the Python re-run's, per axis [deg]: measured at most 3.9e-6 deg
#: (LQR_roll_pitch_data) over the 15 logs
SCORE_BOUND_DEG = 1e-3
#: an LQR on pitch alone, a roll-pitch LQIR-DG, a 3-DoF LQIR-DG (yaw integrates from 6 s, roll and pitch from 5 s)
LOGS = ("data/Calibration/LQR/Pitch/pitch_LQR1.mat", "data/Calibration/LQIDG/Roll_Pitch/roll_pitch_4.mat",
        "data/Calibration/LQIDG/Roll-Pitch-Yaw/3DOF_LQIDG.mat")
#: the other expressible logs (slow suite: test4 alone is 10 000 ticks)
MORE_LOGS = ("data/Calibration/LQIDG/Roll_Pitch/test4.mat", "data/Calibration/LQIDG/Roll_Pitch/data_film.mat",
             "data/Calibration/LQIDG/Roll_Pitch/data_film_squre_20.mat",
             "data/Calibration/LQIDG/Roll_Pitch/data_film_squre_15.mat",
             "data/Calibration/LQR/roll-pitch/LQR_roll_pitch_data.mat",
             "data/Calibration/LQIR/Roll-Pitch/LQIR_roll_pitch_data.mat", "data/Calibration/LQIDG/Pitch/pitch_LIDG.mat",
             "data/Calibration/LQIDG/Roll/roll_LQIDG.mat", "data/Calibration/LQIDG/Roll-Pitch-Yaw/data_film_1.mat",
             "data/RCP/PID/Roll_pitch/Scenario_I.mat", "data/RCP/PID/Pitch/Scenario_I.mat",
             "data/RCP/PID/Roll/Scenario_I.mat")

def _logs(name: str) -> list:
    return [lg for lg in workflow.read_logs([], str(MANIFEST), "closed-loop", f"*{Path(name).name}")
            if lg.source.endswith(name)]


class Tee:
    """The compiled chain, and per tick its step against the float32 reference's and the
    commands against the Python rig chain's on the same measurement."""

    def __init__(self, cmd: rig_logs.RigLogCommander, rig: rig_chain.RigChain) -> None:
        self.cmd, self.rig, self.ref = cmd, rig, Float32Chain(cmd.chain)
        self.inputs: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.mismatches, self.worst_rpm = 0, 0.0

    def reset(self) -> None:
        self.cmd.reset()
        self.ref.reset()
        self.rig.reset()

    def command(self, k, y, ref):
        a, b = self.cmd.step(y, ref), self.ref.step(y, ref)
        self.mismatches += not same_step(a, b)
        sent = self.cmd.sent(k, a)
        py, _ = self.rig.command(k, y, ref)
        self.worst_rpm = max(self.worst_rpm, float(np.abs(py - sent[0]).max()))
        self.inputs.append((k, y.copy(), ref.copy()))
        return sent


@needs_data
@pytest.mark.parametrize("log", LOGS)
def test_sil_rerun_equals_float32_and_python_rig_chain(log):
    _sil_rerun(log)


@pytest.mark.slow
@needs_data
@pytest.mark.parametrize("log", MORE_LOGS)
def test_sil_rerun_every_expressible_log(log):
    _sil_rerun(log)


def _sil_rerun(log: str) -> None:
    logs = _logs(log)
    fac = rig_logs.Factory("sil", rig_chain.ESC_RPM, ("test",))
    tees: list[Tee] = []

    def hook(lg, rig):
        made = fac(lg, rig)
        assert not isinstance(made, str), made
        tees.append(Tee(made, rig_chain.RigChain(lg.description, rig.period_s, rig.motors_on_s)))
        return tees[-1]

    scores, skipped, _ = compare.closed_loop_runs(logs, None, "nominal", commander_factory=hook)
    python, _, _ = compare.closed_loop_runs(logs, None, "nominal")
    tee = tees[0]
    assert len(logs) == 1 and not skipped and len(tee.inputs) == len(logs[0].t_s) and tee.mismatches == 0
    assert 0.0 < tee.worst_rpm < SAME_INPUT_BOUND_RPM, tee.worst_rpm
    got, want = scores[0].score.rmse_deg, python[0].score.rmse_deg
    assert got.keys() == want.keys() and all(abs(got[a] - want[a]) < SCORE_BOUND_DEG for a in got), (got, want)
    # the checks can fail: the reference of a chain with one gain 0.1 % off differs on the same inputs
    ch = tee.cmd.chain
    name = f"K_{logs[0].free[0].upper()}_ANGLE"  # a free axis's gain
    off = Float32Chain(dataclasses.replace(ch, constants=tuple(
        dataclasses.replace(c, value=c.value * 1.001) if c.name == name else c for c in ch.constants)))
    same = Float32Chain(ch)
    rows = [(off.step(y, r).rpm_unclipped, same.step(y, r).rpm_unclipped) for _, y, r in tee.inputs]
    assert any(a.tobytes() != b.tobytes() for a, b in rows)
    assert max(float(np.abs(a.astype(float) - b.astype(float)).max()) for a, b in rows) > SAME_INPUT_BOUND_RPM


@needs_data
def test_refusals_name_the_reason():
    """Each closed-loop log the exported chain cannot carry is refused with its reason, none silently."""
    logs = workflow.read_logs([], str(MANIFEST), "closed-loop", None)
    fac = rig_logs.Factory("sil", rig_chain.ESC_RPM)
    why = {}
    for lg in logs:
        if rig_chain.supported(lg.description) is None:
            rig = rig_chain.RigChain(lg.description, lg.sample_time_s, 1.0)
            why[Path(lg.source.split(": ")[-1]).name] = rig_logs.refusal(rig.s, rig_chain.ESC_RPM)
    assert "ADRC" in why["ADRC_d_1.mat"] and "game disturbance" in why["ADRC_d_1.mat"]
    assert "Derivative block" in why["PID_roll_pitch_data.mat"]
    assert "game disturbance" in why["LQIR_d_1.mat"] and "rotor-speed step" in why["disturbance_ADRC.mat"]
    assert why["test4.mat"] is None and why["3DOF_LQIDG.mat"] is None and why["Scenario_I.mat"] is None
    assert fac.made == [] and fac.refused == []


def test_enable_ticks_follow_the_rig_gate():
    """The rig integrates at tick k when k T > t_int: 5 s at 20 ms is tick 251, 0 s tick 1, 6 s tick 301."""
    assert rig_logs.enable_ticks([5.0, 0.0, 6.0], 0.02) == [251, 1, 301]
    assert [min(k for k in range(400) if k * 0.0225 > t) for t in (5.0, 0.0, 6.0)] == \
        rig_logs.enable_ticks([5.0, 0.0, 6.0], 0.0225)


@needs_data
def test_compare_impl_sil_cli(tmp_path, capsys):
    """The CLI: the JSON says impl and gives per re-run log its figures; a refused log gets one line."""
    args = ["compare", "--manifest", str(MANIFEST), "--kind", "closed-loop", "--match", "*pitch_LQR1.mat",
            "--params", str(RIG_FILE), "--impl", "sil"]
    assert main([*args, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["impl"] == "sil" and len(doc["closed_loop"]) == 1
    (fig,) = doc["embedded"].values()
    assert fig["impl"] == "sil" and fig["period_ms"] == pytest.approx(20.0)
    assert main([*args[:6], "*ADRC_d_1.mat", *args[7:]]) == 0
    out = capsys.readouterr().out
    assert out.count("not re-run with --impl sil: ") == 1 and "ADRC_d_1.mat: the rig's ADRC" in out


# --- processor in the loop (simavr): skipped with the reason when the toolchain is missing ---



@needs_data
@needs_pil
def test_pil_rerun_equals_sil():
    """PIL = SIL bit for bit on every tick of pitch_LQR1's re-run; the figures are the run's."""
    logs = _logs(LOGS[0])
    fac = rig_logs.Factory("pil", rig_chain.ESC_RPM)
    counts = {"ticks": 0, "mismatches": 0}
    sils: list[sil.SilCommander] = []

    class PilTee:
        def __init__(self, cmd):
            self.cmd = cmd
            sils.append(sil.SilCommander(cmd.chain))

        def reset(self):
            self.cmd.reset()
            sils[0].reset()

        def command(self, k, y, ref):
            a, b = self.cmd.step(y, ref), sils[0].step(y, ref)
            counts["mismatches"] += not same_step(a, b)
            counts["ticks"] += 1
            return self.cmd.sent(k, a)

    try:
        compare.closed_loop_runs(logs, None, "nominal", commander_factory=lambda lg, rig: PilTee(fac(lg, rig)))
        (fig,) = fac.figures().values()
    finally:
        fac.close()
    assert counts["ticks"] == len(logs[0].t_s) and counts["mismatches"] == 0
    assert 1_000 < fig["cycles_per_step_max"] < 40_000 and fig["period_ms"] == pytest.approx(20.0)
    assert 1_000 < fig["flash_bytes"] < 16_000


def test_a_step_longer_than_the_logs_period_is_reported_with_both_numbers():
    from quad3dof.cli.identify import over_period

    fig = {"cycles_per_step_max": 20480, "step_ms_at_16mhz": 1.28, "period_ms": 20.0}
    assert over_period({"a.mat": fig, "b.mat": {**fig, "cycles_per_step_max": None}}) == []
    slow = {**fig, "cycles_per_step_max": 480000, "step_ms_at_16mhz": 480000 / 16e3}
    assert over_period({"b.mat": fig, "a.mat": slow}) == ["a.mat: 30.000 ms (480000 cycles) > 20 ms"]
