"""The exported C in the loop (SIL): it equals its float32 reference bit for bit, and the
float64 Python controller within a stated bound, on the regulation, tracking and
disturbance scenarios, for every registered controller."""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from quad3dof.cli import main
from quad3dof.control import registry
from quad3dof.control.base import TorqueCommander
from quad3dof.embedded import chain as chainlib, codegen, package, sil
from quad3dof.embedded.reference import Float32Chain
from quad3dof.scenarios import loader, runner
from quad3dof.core.errors import InputError

from support import needs_pil, run_with_fake_harness, same_step

#: |SIL - Python float64| on the same measurements, per rotor command before the clip [rpm]:
#: float32 carries 24 bits, so a 2000-6000 rpm command rounds at 1.2e-4 to 2.4e-4 rpm, and
#: the integrators and observers carry the inputs' rounding on.  Measured worst case over
#: these runs (3 s each, every controller): 0.022 rpm (ADRC, tracking); the bound leaves 4x.
SAME_INPUT_BOUND_RPM = 0.1
#: the two closed loops (SIL, Python) apart on the commands sent [rpm]: the rounding fed back
#: through the twin; measured worst case 3.5e-3 rpm (DOBC, disturbance)
CLOSED_LOOP_BOUND_RPM = 0.05
SCENARIOS = ("regulation", "tracking", "disturbance")
DURATION_S = 3.0


class Tee:
    """The SIL commander, and per tick its output against the float32 reference's and the
    float64 Python chain's on the same measurement."""

    def __init__(self, design, mixer, name: str) -> None:
        self.chain = chainlib.from_design(name, design.controller, mixer, 1.0 / design.report["rate_hz"], ("test",))
        self.sil, self.ref = sil.SilCommander(self.chain), Float32Chain(self.chain)
        self.python = TorqueCommander(design.controller, mixer)
        self.mismatches, self.worst_rpm, self.ticks = 0, 0.0, 0

    def reset(self) -> None:
        self.sil.reset()
        self.ref.reset()
        self.python.reset()

    def command(self, k, y, ref):
        a, b = self.sil.step(y, ref), self.ref.step(y, ref)
        same = same_step(a, b)
        self.mismatches += not same
        py, _ = self.python.command(k, y, ref)
        self.worst_rpm = max(self.worst_rpm, float(np.abs(py - a.rpm_unclipped.astype(float)).max()))
        self.ticks += 1
        return a.rpm_unclipped.astype(float), a.torque_nm.astype(float)


def _scenario(name: str):
    sc = loader.find(name)
    changes: dict = {"duration_s": DURATION_S, "record_poses": False}
    if sc.plan.rotor_steps:  # eq. (29)'s step moved into the short run
        changes["rotor_steps"] = tuple(dataclasses.replace(s, start_s=1.0, end_s=2.5) for s in sc.plan.rotor_steps)
    return sc, changes


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("controller", registry.NAMES)
def test_sil_equals_float32_reference_and_python_within_bound(controller, name):
    sc, changes = _scenario(name)
    tees: list[Tee] = []

    def hook(design, mixer):
        tees.append(Tee(design, mixer, controller))
        return tees[-1]

    res = runner.run_scenario(sc, controller=controller, plan_changes=changes, commander=hook, warn=None)
    py = runner.run_scenario(sc, controller=controller, plan_changes=changes, warn=None)
    tee = tees[0]
    assert tee.ticks == round(DURATION_S * 50), (tee.ticks, res.status)
    assert tee.mismatches == 0
    assert tee.worst_rpm <= SAME_INPUT_BOUND_RPM
    n = min(len(res.trajectory.t_s), len(py.trajectory.t_s))
    drift = np.abs(res.trajectory.omega_cmd_rpm[:n] - py.trajectory.omega_cmd_rpm[:n]).max()
    assert drift <= CLOSED_LOOP_BOUND_RPM
    if name == "disturbance":  # the step reached the commands (it is in the run)
        assert np.any(res.trajectory.rotor_dist_rpm)


def test_the_bound_can_fail():
    """A chain with one gain 0.1 % off is caught by both checks."""
    sc, changes = _scenario("regulation")
    tees: list[Tee] = []

    def hook(design, mixer):
        tee = Tee(design, mixer, "lqir-dg")
        bad = dataclasses.replace(tee.chain, constants=tuple(
            dataclasses.replace(c, value=c.value * 1.001) if c.name == "K_PITCH_ANGLE" else c
            for c in tee.chain.constants))
        tee.sil = sil.SilCommander(bad)
        tees.append(tee)
        return tee

    runner.run_scenario(sc, controller="lqir-dg", plan_changes=changes, commander=hook, warn=None)
    assert tees[0].mismatches > 0 and tees[0].worst_rpm > SAME_INPUT_BOUND_RPM


def test_literals_round_trip_float32():
    for v in (0.02, math.pi, 2 * math.pi, 1e-7, 305860.1234, 1300.0, -12.5):
        text = codegen.literal(v)
        assert text.endswith("f") and np.float32(float(text[:-1])) == np.float32(v)


def test_wrap_matches_python_modulo():
    """The float32 yaw wrap rounds as float32 but lands where Python's % does."""
    from quad3dof.embedded.reference import wrap_pi
    for x in (-7.0, -3.2, -math.pi, 0.0, 1.0, 3.2, 9.5):
        want = (x + math.pi) % (2 * math.pi) - math.pi
        assert abs(float(wrap_pi(np.float32(x))) - want) < 1e-5


def test_unknown_controller_object_is_refused_by_name():
    class Fancy:
        pass

    from quad3dof.twin.mixer import Mixer
    from support import rig
    with pytest.raises(InputError, match="Fancy"):
        chainlib.from_design("fancy", Fancy(), Mixer(rig("handbook").rotors), 0.02, ())


def test_export_host_writes_the_folder(tmp_path, capsys):
    out = tmp_path / "fw"
    assert main(["export", "--controller", "pid", "--target", "host", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"quad3dof_controller.h", "quad3dof_controller.c", "Makefile", "export.json",
            "libquad3dof_controller.so"} <= names
    text = (out / "quad3dof_controller.h").read_text()
    assert "QUAD3DOF_KP_ROLL" in text and "preset twin" in text
    # a re-export into its own folder is allowed, a folder with other files is not
    assert main(["export", "--controller", "pid", "--target", "host", "--out", str(out)]) == 0
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(["export", "--controller", "pid", "--target", "host", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "notes.txt" in err


def test_export_bad_target_and_compiler_error(tmp_path, capsys, monkeypatch):
    assert main(["export", "--controller", "pid", "--target", "mars", "--out", str(tmp_path / "x")]) == 2
    assert "--target" in capsys.readouterr().err
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\necho 'quad3dof_controller.c:1:1: error: refused by the test' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    out = tmp_path / "fw"
    assert main(["export", "--controller", "pid", "--target", "host", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: refused by the test" in err and "(kept)" in err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".fw.")]
    kept = err.split(" on ")[1].split(" (kept)")[0]
    assert kept.endswith(codegen.SOURCE) and package.Path(kept).is_file()
    # run --impl sil: the same one line, the generated C kept though its build folder is gone
    assert main(["run", "regulation", "--impl", "sil", "--duration", "0.1", "--no-record", "--out",
                 str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "refused by the test" in err
    assert package.Path(err.split(" on ")[1].split(" (kept)")[0]).is_file()


def test_run_impl_sil_writes_embedded(tmp_path):
    out = tmp_path / "r"
    code = main(["run", "regulation", "--controller", "lqr", "--impl", "sil", "--duration", "0.5", "--no-record",
                 "--out", str(out)])
    assert code in (0, 1)
    import json
    emb = json.loads((out / "regulation.json").read_text())["embedded"]
    assert emb["impl"] == "sil" and emb["period_ms"] == 20.0 and emb["host_step_ms_mean"] > 0


def test_export_refusals_answer_fast():
    from test_startup import HEAVY, PROBE
    for argv in (["export", "--controller", "pid", "--target", "mars", "--out", "x"],
                 ["export", "--controller", "nope", "--target", "host", "--out", "x"]):
        proc = subprocess.run([sys.executable, "-c", PROBE.format(heavy=HEAVY), *argv], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2 and "HEAVY \n" in proc.stdout + "\n", proc.stdout


# --- processor in the loop (simavr): skipped with the reason when the toolchain is missing ---





class PilTee:
    """The PIL commander, and per tick its output against the SIL's on the same measurement."""

    def __init__(self, design, mixer, name: str) -> None:
        from quad3dof.embedded import pil
        self.chain = chainlib.from_design(name, design.controller, mixer, 1.0 / design.report["rate_hz"], ("test",))
        self.pil, self.sil = pil.PilCommander(self.chain), sil.SilCommander(self.chain)
        self.mismatches, self.ticks = 0, 0

    def reset(self) -> None:
        self.pil.reset()
        self.sil.reset()

    def command(self, k, y, ref):
        a, b = self.pil.step(y, ref), self.sil.step(y, ref)
        self.mismatches += not same_step(a, b, ("rpm_unclipped", "torque_nm", "duty"))
        self.ticks += 1
        return a.rpm_unclipped.astype(float), a.torque_nm.astype(float)


def _pil_equals_sil(controller: str, scenarios=SCENARIOS) -> list:
    out = []
    for name in scenarios:
        sc, changes = _scenario(name)
        tees: list[PilTee] = []

        def hook(design, mixer, tees=tees):
            tees.append(PilTee(design, mixer, controller))
            return tees[-1]

        runner.run_scenario(sc, controller=controller, plan_changes=changes, commander=hook, warn=None)
        tee = tees[0]
        fig = tee.pil.figures()
        tee.pil.close()
        assert tee.ticks == round(DURATION_S * 50) and tee.mismatches == 0, (name, tee.mismatches)
        out.append(fig)
    return out


@needs_pil
def test_pil_equals_sil_lqir_dg_and_fits_the_period():
    """PIL equals SIL bit for bit (avr-libc's sqrtf, fmodf and libgcc's float ops round as the
    host's on these runs); the step's cycles are in the thousands (a step of ~60 float
    multiply-adds at ~100-200 cycles each) and far inside the 20 ms period (320 000 cycles)."""
    fig = _pil_equals_sil("lqir-dg", ("regulation",))[0]
    assert 5_000 < fig["cycles_per_step_max"] < 40_000 and fig["period_ms"] == 20.0
    assert 1_000 < fig["flash_bytes"] < 16_000 and 16 < fig["ram_bytes"] < 1_024


@pytest.mark.slow
@needs_pil
@pytest.mark.parametrize("controller", registry.NAMES)
def test_pil_equals_sil_every_controller(controller):
    for fig in _pil_equals_sil(controller):
        assert fig["step_ms_at_16mhz"] < fig["period_ms"]


@needs_pil
def test_run_impl_pil_writes_embedded(tmp_path):
    import json
    out = tmp_path / "r"
    code = main(["run", "regulation", "--controller", "lqir-dg", "--impl", "pil", "--duration", "0.5",
                 "--no-record", "--out", str(out)])
    assert code in (0, 1)
    emb = json.loads((out / "regulation.json").read_text())["embedded"]
    assert {"impl", "cycles_per_step_max", "cycles_per_step_mean", "step_ms_at_16mhz", "period_ms", "flash_bytes",
            "ram_bytes"} <= set(emb) and emb["impl"] == "pil"
    assert emb["step_ms_at_16mhz"] == pytest.approx(emb["cycles_per_step_max"] / 16e3)


@needs_pil
def test_run_impl_pil_refuses_a_step_longer_than_the_period(tmp_path, capsys):
    # at 1000 Hz the period is 1 ms: DOBC's ~1.2 ms step does not fit, refused with both numbers
    capsys.readouterr()
    code = main(["run", "regulation", "--controller", "dobc", "--impl", "pil", "--rate", "1000",
                 "--duration", "0.05", "--no-record", "--out", str(tmp_path / "fast")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "worst step" in err and "1 ms" in err, err
    assert not (tmp_path / "fast" / "regulation.json").exists()


def test_run_impl_pil_names_the_missing_tool(tmp_path, capsys, monkeypatch):
    from quad3dof.embedded import toolchain
    real = toolchain.shutil.which
    monkeypatch.setattr(toolchain.shutil, "which", lambda n: None if n == "avr-gcc" else real(n))
    code = main(["run", "regulation", "--impl", "pil", "--duration", "0.1", "--no-record", "--out",
                 str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "avr-gcc" in err and "gcc-avr" in err
    assert not (tmp_path / "r").exists()


@needs_pil
def test_export_atmega2560_folder_builds_with_its_makefile(tmp_path):
    out = tmp_path / "fw"
    assert main(["export", "--controller", "lqir-dg", "--target", "atmega2560", "--out", str(out)]) == 0
    for name in ("quad3dof_controller.h", "quad3dof_controller.c", "quad3dof_pil_main.c", "quad3dof_pil.elf",
                 "Makefile", "quad3dof/quad3dof.ino", "quad3dof/quad3dof_controller.c"):
        assert (out / name).is_file(), name
    ino = (out / "quad3dof" / "quad3dof.ino").read_text()
    assert "@" not in ino and "quad3dof_step(&ctl" in ino and "OCR1A = 5000u - 1u;" in ino  # Timer1: 250 kHz / 50 Hz
    if shutil.which("make"):
        (out / "quad3dof_pil.elf").unlink()
        proc = subprocess.run(["make", "-s"], cwd=out, capture_output=True, text=True)
        assert proc.returncode == 0 and (out / "quad3dof_pil.elf").is_file() and ".text" in proc.stdout, proc.stderr


def _arduino_missing() -> str | None:
    from quad3dof.embedded import toolchain

    try:
        toolchain.avr()
        toolchain.arduino_core()
    except toolchain.MissingTool as exc:
        return str(exc)
    return None if shutil.which("make") and shutil.which("avr-g++") else "make and avr-g++"


@pytest.mark.skipif(_arduino_missing() is not None, reason=f"needs the Arduino AVR core ({_arduino_missing()})")
def test_the_exported_sketch_builds_with_the_arduino_core(tmp_path):
    """`make sketch` in an export folder compiles the .ino against the real Arduino core (its
    Arduino.h #defines DEG_TO_RAD, which the sketch once declared too) into an ELF for the
    Mega2560; the figures make prints are avr-size's of that ELF."""
    from quad3dof.embedded import pil, toolchain

    out = tmp_path / "fw"
    assert main(["export", "--controller", "lqir-dg", "--target", "atmega2560", "--out", str(out)]) == 0
    proc = subprocess.run(["make", "-C", str(out), "sketch"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    elf = out / "sketch-build" / "quad3dof.elf"
    flash, ram = pil.sizes(toolchain.avr().size, elf)
    text = dict(line.split()[:2] for line in proc.stdout.splitlines() if line.startswith((".text", ".data", ".bss")))
    assert flash == int(text[".text"]) + int(text[".data"]) and ram == int(text[".data"]) + int(text[".bss"])
    assert 6000 < flash < pil.FLASH_BYTES and 200 < ram < pil.RAM_BYTES, (flash, ram)  # core + UM7 parser + chain
    nm = subprocess.run(["avr-nm", "-C", str(elf)], capture_output=True, text=True).stdout
    for symbol in ("quad3dof_step", "__vector_17", "setup", "loop"):  # the chain, Timer1 COMPA ISR, the sketch
        assert symbol in nm, symbol


@needs_pil
def test_a_sabotaged_firmware_changes_the_result(monkeypatch):
    """PIL runs the firmware it built: an offset of 1 rpm added on the chip after the step shows
    in every answer (a 'PIL' that called SIL, or replayed it, would not see it)."""
    from quad3dof.embedded import pil

    real = pil.package_text

    def sabotaged(name: str) -> str:
        text = real(name)
        if name == "firmware_pil.c":
            step = "quad3dof_step(&state, in.f, in.f + 6, &out);"
            assert step in text
            text = text.replace(step, step + " for (uint8_t i = 0; i < 4; i++) out.rpm_unclipped[i] += 1.0f;")
        return text

    monkeypatch.setattr(pil, "package_text", sabotaged)
    sc, changes = _scenario("regulation")
    tees: list[PilTee] = []

    def hook(design, mixer):
        tees.append(PilTee(design, mixer, "lqir-dg"))
        return tees[-1]

    try:
        runner.run_scenario(sc, controller="lqir-dg", plan_changes={**changes, "duration_s": 0.2}, commander=hook,
                            warn=None)
    finally:
        for t in tees:
            t.pil.close()
    assert tees[0].ticks == 10 and tees[0].mismatches == tees[0].ticks


FAKE_PIL = """out.write(b"\\x00" + (b"X" if mode == "ready" else b"R") + bytes(8))
out.flush()
if mode == "gone":
    sys.exit(4)
while True:
    head = inp.read(2)
    if len(head) < 2:
        sys.exit(0)
    frame = inp.read(head[0])
    out.write(bytes([1]) + bytes(head[1]) + bytes(8))  # status 1: no answer within the chip-time limit
    out.flush()
"""


@needs_pil
@pytest.mark.parametrize("mode,expected", [
    ("ready", "the firmware did not start (expected the ready byte b'R', found b'X'"),
    ("crash", "the harness stopped (expected 10 bytes of answer, found 0; exit 3)"),
    ("timeout", "the firmware gave no answer within 10 s of chip time"),
    ("gone", "the harness stopped"),  # after its ready byte: a request meets a closed pipe or no answer
])
def test_a_failing_harness_is_one_line_and_leaves_nothing_running(tmp_path, monkeypatch, capsys, mode, expected):
    code, err, left = run_with_fake_harness(tmp_path, monkeypatch, capsys, FAKE_PIL, mode, "pil")
    assert code == 1 and len(err) == 1 and err[0].startswith("quad3dof: run: pil: ") and expected in err[0], err
    assert "Traceback" not in "\n".join(err)
    if mode == "crash":
        assert "simavr: core dumped" in err[0] and "exit 3" in err[0]
    assert left == [], left
