"""The sketch in the loop (fil), the board on a serial port (hil) and the emulated board
(`quad3dof emulate DIR --pty`): what each must show that a stub could not."""

from __future__ import annotations

import json
import os
import re
import pty
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from quad3dof.cli import main
from quad3dof.embedded import chain as chainlib, um7

from support import REPO, needs_fil, needs_pil, run_with_fake_harness

TRUE_ANGLES = ("phi_true_deg", "theta_true_deg", "psi_true_deg")
FIL_VS_PIL_RMS_DEG = 0.5  # the bound on the angles of fil against pil


def _csv(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def _run(tmp_path, name: str, *args: str) -> tuple[int, dict]:
    out = tmp_path / name
    code = main(["run", *args, "--no-record", "--out", str(out)])
    stem = args[0] if not args[0].endswith(".toml") else os.path.splitext(os.path.basename(args[0]))[0]
    js = out / f"{stem}.json"
    return code, (json.loads(js.read_text()) if js.is_file() else {})


def _scenario(tmp_path, name: str, duration_s: float, fault: str) -> str:
    """The shipped regulation scenario, shortened, with one fault."""
    text = (REPO / "scenarios" / "regulation.toml").read_text()
    text = text.replace('name = "regulation"', f'name = "{name}"').replace("duration_s = 30.0",
                                                                          f"duration_s = {duration_s}")
    path = tmp_path / f"{name}.toml"
    path.write_text(text + "\n" + fault)
    return str(path)


def test_the_um7_packet_is_what_the_datasheet_frames():
    """'snp', PT = has data | batch | 5 registers, address 0x70, 20 big-endian data bytes, and a
    16-bit sum of everything before it; a damaged byte fails the sum."""
    y = np.radians([10.0, -8.0, 20.0, 3.0, -2.0, 1.0])
    pkt = um7.euler_packet(y, 1.5)
    assert len(pkt) == um7.packet_bytes() == 27 and pkt[:3] == b"snp" and pkt[3] == 0xD4 and pkt[4] == 0x70
    phi, theta, psi = (int.from_bytes(pkt[5 + 2 * i:7 + 2 * i], "big", signed=True) for i in range(3))
    assert (phi, theta, psi) == (round(10.0 / 0.0109863), round(-8.0 / 0.0109863), round(20.0 / 0.0109863))
    assert int.from_bytes(pkt[13:15], "big", signed=True) == 48  # 3 deg/s x 16
    assert int.from_bytes(pkt[-2:], "big") == sum(pkt[:-2]) and um7.checksum_ok(pkt)
    assert not um7.checksum_ok(um7.corrupted(pkt))


def test_the_sketch_and_the_emulation_agree_on_pins_scales_and_set_point():
    """What fil assumes of the sketch is what the sketch's text says: the ESC pins (in the PWM table's
    order), the UM7's scales and baud, the set-point, the status record's fields."""
    from quad3dof.embedded import fil, pil

    text = pil.package_text("sketch.ino")
    assert "ESC_PIN[4] = {2, 3, 5, 6};" in text and len(fil.ESC_PINS) == 4
    assert f"UM7_ANGLE_DEG = {um7.ANGLE_DEG_PER_COUNT}f;" in text and "UM7_RATE_DEG_S = 1.0f / 16.0f;" in text
    assert um7.RATE_DEG_S_PER_COUNT == 1.0 / 16.0 and f"Serial1.begin({um7.BAUD});" in text
    assert f"UM7_EULER_ADDR = 0x{um7.EULER_ADDR:02X};" in text
    assert "SETPOINT_RAD[3] = {0.0f, 0.0f, 0.0f};" in text and fil.SETPOINT_RAD == (0.0, 0.0, 0.0)
    fields = re.findall(r"^  uint(\d+)_t (\w+);", text.split("struct quad3dof_status_t {")[1].split("};")[0], re.M)
    assert [(int(b), n) for b, n in fields] == [(16, "overruns"), (16, "dropped"), (16, "packets"),
                                                (16, "stale_ticks"), (8, "failsafe")]
    assert fil._STATUS.format == "<HHHHB"


def test_the_esc_table_reads_the_duty_map_backwards():
    """Each breakpoint of rpm2duty_Emax comes back from its duty; a duty below the map's lowest
    is a stopped motor; between breakpoints it is linear."""
    for rpm, duty in chainlib.RPM2DUTY_EMAX:
        assert abs(chainlib.esc_rpm(duty * 255) - rpm) < 1e-9
    assert chainlib.esc_rpm(110) == 0.0 and chainlib.esc_rpm(0) == 0.0  # the starter's arming duty: no spin
    (r0, d0), (r1, d1) = chainlib.RPM2DUTY_EMAX[2:4]
    assert abs(chainlib.esc_rpm((d0 + d1) / 2 * 255) - (r0 + r1) / 2) < 1e-9


def test_the_sketchs_timer_refuses_a_rate_it_cannot_keep():
    """50 Hz is 5000 Timer1 counts (320 000 cycles); a period that is no whole number of counts, or
    one too short for the packet before the tick and the step after it (250 Hz: 4 ms), is refused."""
    from quad3dof.core.errors import InputError
    from quad3dof.embedded import fil, package

    assert package.timer1_counts(0.02) == 5000 and fil.period_cycles(0.02) == 320_000
    with pytest.raises(InputError, match="whole number"):
        package.timer1_counts(1.0 / 33.0)
    with pytest.raises(InputError, match="a period of at least 6.0 ms under fil"):
        fil.period_cycles(0.004)
    assert fil.period_cycles(0.01) == 160_000


@pytest.mark.slow
@needs_fil
def test_fil_regulation_passes_with_no_overruns_within_half_a_degree_of_pil(tmp_path):
    """The sketch, paced by the chip: the regulation scenario passes, no tick overruns, every
    packet arrives and none is dropped; the rotor commands are the ESC table's speeds of whole
    PWM duties (read from the timers, not from a float); the step's cycles agree with PIL's
    (the same C); the busy cycles per tick (ISR, UART, parser, step, PWM) exceed the step's;
    the angles stay within 0.5 deg RMS of PIL's."""
    code, fil = _run(tmp_path, "fil", "regulation", "--impl", "fil")
    assert code == 0 and fil["status"] == "passed", fil.get("failures")
    e = fil["embedded"]
    n = 30 * 50
    assert e["impl"] == "fil" and e["overruns"] == 0 and e["packets"] == n and e["packets_dropped"] == 0
    assert not e["failsafe"] and e["stale_ticks"] == 0
    code, pil = _run(tmp_path, "pil", "regulation", "--impl", "pil")
    assert code == 0
    p = pil["embedded"]
    assert abs(e["cycles_per_step_mean"] / p["cycles_per_step_mean"] - 1) < 0.1, (e, p)
    sat = fil["metrics"]["saturation_time_s"], pil["metrics"]["saturation_time_s"]
    assert sat[1] > 0 and abs(sat[0] - sat[1]) <= 0.04, sat  # the chip's clip, seen as the loop sees PIL's
    assert e["cycles_per_step_max"] < e["cycles_per_tick_max"] < 320_000 * 0.5, e
    a, b = _csv(tmp_path / "fil" / "regulation.csv"), _csv(tmp_path / "pil" / "regulation.csv")
    rms = [float(np.sqrt(np.mean((a[c] - b[c]) ** 2))) for c in TRUE_ANGLES]
    assert max(rms) < FIL_VS_PIL_RMS_DEG, rms
    table = {round(chainlib.esc_rpm(c), 3) for c in range(256)}
    cmds = {round(float(v), 3) for i in range(1, 5) for v in a[f"omega{i}_rpm"]}
    assert cmds <= table, sorted(cmds - table)[:5]
    assert len(cmds) > 20  # the duties move: the loop is closed through the PWM


@needs_fil
def test_an_ahrs_dropout_under_fil_trips_the_sketchs_failsafe(tmp_path):
    """The sensor goes silent at 3 s: the sketch holds the last sample (of the tick at 2.98 s) for
    its 0.1 s timeout, then stops every motor at the tick of 3.08 s (duty 0: the ESC table's 0 rpm) and keeps them stopped after the
    sensor is back; the run fails its criteria."""
    path = _scenario(tmp_path, "silent", 6.0, '[[fault]]\nkind = "ahrs-dropout"\nstart_s = 3.0\n'
                                                'duration_s = 1.0\nseverity = 1.0\n')
    code, res = _run(tmp_path, "fil", path, "--impl", "fil")
    e = res["embedded"]
    assert code == 1 and res["status"] in ("failed", "diverged")
    assert e["failsafe"] and e["failsafe_t_s"] == pytest.approx(2.98 + 0.1, abs=1e-9), e
    rows = _csv(tmp_path / "fil" / "silent.csv")
    after = rows["t_s"] >= e["failsafe_t_s"] - 1e-9  # the tick that tripped it reads the stopped PWM
    for i in range(1, 5):
        assert np.all(rows[f"omega{i}_rpm"][after] == 0.0) and np.all(rows[f"omega{i}_rpm"][~after] > 0.0)
    assert e["packets"] == 3.0 * 50 + 2.0 * 50 and e["packets_dropped"] == 0
    _run(tmp_path, "again", path, "--impl", "fil")  # the chip's clock, not the host's: the same bytes
    assert (tmp_path / "again" / "silent.csv").read_bytes() == (tmp_path / "fil" / "silent.csv").read_bytes()


@pytest.mark.slow
@needs_fil
def test_corrupted_packets_are_dropped_by_the_sketchs_checksum(tmp_path):
    """A third of the packets of a 2 s window arrive damaged (none 5 in a row): the sketch drops exactly the ones the loop
    held (counted in the CSV as rows that repeat the previous measurement), no failsafe, and the
    run stays within 0.5 deg RMS of PIL's under the same fault (PIL gets the loop's held samples)."""
    path = _scenario(tmp_path, "noisy", 10.0, '[[fault]]\nkind = "ahrs-corrupt"\nstart_s = 2.0\n'
                                               'duration_s = 2.0\nseverity = 0.3\n')
    code, res = _run(tmp_path, "fil", path, "--impl", "fil")
    e = res["embedded"]
    rows = _csv(tmp_path / "fil" / "noisy.csv")
    cols = ("phi_deg", "theta_deg", "psi_deg", "p_dps", "q_dps", "r_dps")
    m = np.stack([rows[c] for c in cols], axis=1)
    held = int(np.count_nonzero(np.all(m[1:] == m[:-1], axis=1)))
    assert 15 < held < 45 and e["packets_dropped"] == held and e["packets"] == 500 - held, (held, e)
    assert not e["failsafe"] and e["overruns"] == 0
    _run(tmp_path, "pil", path, "--impl", "pil")
    b = _csv(tmp_path / "pil" / "noisy.csv")
    rms = [float(np.sqrt(np.mean((rows[c] - b[c]) ** 2))) for c in TRUE_ANGLES]
    assert max(rms) < FIL_VS_PIL_RMS_DEG, rms


FAKE_FIL = """out.write(bytes([1 if mode == "starter" else 0]) + bytes(16))
out.flush()
while True:
    cmd = inp.read(9)
    if len(cmd) < 9:
        sys.exit(0)
    if cmd[:1] == b"U":
        inp.read(inp.read(1)[0])
        continue
    if mode == "short":  # one byte, then nothing: a harness that hangs
        out.write(bytes(1))
        out.flush()
        inp.read()
    out.write(bytes([2]) + bytes(20 + 12 + 9 + 49))  # status 2: the sketch crashed
    out.flush()
"""


@needs_fil
@pytest.mark.parametrize("mode,expected", [
    ("crash", "fil: the harness stopped (expected 17 bytes of answer, found 0; exit 3); it said: simavr: core"),
    ("starter", "fil: the sketch did not finish its ESC starter within 10 s of chip time (harness status 1)"),
    ("later", "fil: the sketch stopped or crashed at tick 0 (harness status 2)"),
    ("short", "fil: the harness gave 1 of 91 bytes of answer within 0.5 s (it hangs)"),
])
def test_a_failing_fil_harness_is_one_line_and_leaves_nothing_running(tmp_path, monkeypatch, capsys, mode,
                                                                      expected):
    from quad3dof.embedded import pil

    monkeypatch.setattr(pil, "ANSWER_WALL_S", 0.5)
    code, err, left = run_with_fake_harness(tmp_path, monkeypatch, capsys, FAKE_FIL, mode, "fil")
    assert code == 1 and len(err) == 1 and expected in err[0], err
    assert left == [], left


class Emulator:
    """`quad3dof emulate DIR --pty` as a user starts it: a child process, its first line the pty."""

    def __init__(self, folder) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "quad3dof", "emulate", str(folder), "--pty"],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.path = self.proc.stdout.readline().strip()

    def stop(self) -> tuple[int, str]:
        self.proc.send_signal(signal.SIGINT)
        code = self.proc.wait(timeout=10)
        return code, self.proc.stderr.read()


def _export(tmp_path, controller: str = "lqir-dg"):
    out = tmp_path / f"fw-{controller}"
    assert main(["export", "--controller", controller, "--target", "atmega2560", "--out", str(out)]) == 0
    return out


@needs_pil
def test_hil_against_the_emulated_board_writes_the_pil_csv_and_leaves_nothing_running(tmp_path):
    """The PIL firmware on simavr behind a pty, driven through pyserial as a board would be: the
    CSV equals --impl pil's byte for byte; SIGINT stops the emulator (exit 0) with its harness."""
    import psutil

    emu = Emulator(_export(tmp_path))
    try:
        assert emu.path.startswith("/dev/"), emu.proc.stderr.read() if emu.proc.poll() is not None else emu.path
        code, hil = _run(tmp_path, "hil", "regulation", "--impl", "hil", "--port", emu.path, "--duration", "3")
        assert code in (0, 1) and hil["embedded"]["impl"] == "hil" and hil["embedded"]["round_trip_ms_max"] > 0
        pid = emu.proc.pid
        kids = psutil.Process(pid).children(recursive=True)
        assert any("harness" in " ".join(k.cmdline()) for k in kids)
    finally:
        code_emu, err = emu.stop()
    assert code_emu == 0 and "stopped by SIGINT" in err, err
    assert not any(k.is_running() and k.status() != psutil.STATUS_ZOMBIE for k in kids)
    code, pil = _run(tmp_path, "pil", "regulation", "--impl", "pil", "--duration", "3")
    assert (tmp_path / "hil" / "regulation.csv").read_bytes() == (tmp_path / "pil" / "regulation.csv").read_bytes()


@needs_pil
def test_hil_refuses_a_board_with_another_controller(tmp_path, capsys):
    emu = Emulator(_export(tmp_path, "lqr"))
    try:
        capsys.readouterr()
        code = main(["run", "regulation", "--impl", "hil", "--port", emu.path, "--duration", "1", "--no-record",
                     "--out", str(tmp_path / "r")])
        err = capsys.readouterr().err.strip().splitlines()
    finally:
        emu.stop()
    assert code == 1 and len(err) == 1 and "runs another controller than this run's lqir-dg" in err[0], err


def _silent_pty():
    """A pty nobody answers on (its master end kept open): the slave's path."""
    master, slave = pty.openpty()
    return master, slave, os.ttyname(slave)


def test_hil_on_a_silent_port_is_one_line_within_its_timeouts(tmp_path, monkeypatch, capsys):
    from quad3dof.embedded import hil

    for name, value in (("SYNC_S", 0.05), ("BOOT_S", 0.1), ("TIMEOUT_S", 0.2)):
        monkeypatch.setattr(hil, name, value)
    master, slave, path = _silent_pty()
    try:
        t0 = time.monotonic()
        code = main(["run", "regulation", "--impl", "hil", "--port", path, "--duration", "1", "--no-record",
                     "--out", str(tmp_path / "r")])
        took = time.monotonic() - t0
    finally:
        os.close(master)
        os.close(slave)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "no PIL firmware answers" in err[0] and took < 5, (err, took)


def test_hil_reports_a_short_answer_as_a_framing_error(tmp_path, monkeypatch, capsys):
    """A responder that echoes resets but answers a step with 5 bytes: one line naming the count."""
    from quad3dof.embedded import hil

    monkeypatch.setattr(hil, "TIMEOUT_S", 0.3)
    master, slave, path = _silent_pty()
    stop = threading.Event()

    def respond():
        while not stop.is_set():
            try:
                b = os.read(master, 1)
            except OSError:
                return
            if b == b"Z":
                os.write(master, b"z")
            elif b == b"S":
                os.read(master, 36)
                os.write(master, bytes(5))

    t = threading.Thread(target=respond, daemon=True)
    t.start()
    try:
        code = main(["run", "regulation", "--impl", "hil", "--port", path, "--duration", "1", "--no-record",
                     "--out", str(tmp_path / "r")])
    finally:
        stop.set()
        os.close(slave)
        os.close(master)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "5 of the 33 bytes of a step's answer within 0.3 s" in err[0], err


@pytest.mark.parametrize("args,expected", [
    (["--impl", "hil"], "--port: expected the board's serial port"),
    (["--impl", "hil", "--port", "/dev/quad3dof-no-such-port"], "--port: expected a serial device"),
    (["--impl", "pil", "--port", "/dev/ttyACM0"], "--port: expected --port only with --impl hil"),
    (["--baud", "9600"], "--baud: expected --baud only with --impl hil"),
])
def test_the_board_options_are_refused_in_one_line(tmp_path, capsys, args, expected):
    code = main(["run", "regulation", *args, "--duration", "0.1", "--no-record", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and expected in err[0], err
    assert not (tmp_path / "r").exists()


def test_fil_refuses_a_setpoint_the_sketch_does_not_have_before_building(tmp_path, capsys):
    code = main(["run", "tracking", "--impl", "fil", "--no-record", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "tracking.toml: [setpoint]: expected a constant set-point of (0, 0, 0)" \
        in err[0], err
    assert not (tmp_path / "r").exists()


def test_emulate_refuses_a_folder_that_is_no_atmega2560_export(tmp_path, capsys):
    (tmp_path / "export.json").write_text(json.dumps({"target": "host"}))
    (tmp_path / "empty").mkdir()
    for folder, found in ((tmp_path / "none", "no such folder"), (tmp_path / "empty", "no export.json"),
                          (tmp_path, "target 'host'")):
        code = main(["emulate", str(folder), "--pty"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith("quad3dof: error: DIR") and found in err[0], err


@needs_fil
def test_a_sabotaged_sketch_changes_the_result(tmp_path, monkeypatch):
    """FIL runs the sketch it built: one PWM count added to rotor 1's duty after the step is rotor
    1's next speed of the ESC table at the first tick, the other rotors are untouched there, and
    the run differs from then on (a 'FIL' that ran the PIL firmware, or the chain in Python,
    would not see it)."""
    from quad3dof.embedded import pil

    real = pil.package_text

    def sabotaged(name: str) -> str:
        text = real(name)
        if name == "sketch.ino":
            text = text.replace("      motors(quad3dof_out.duty);", "      quad3dof_out.duty[0] += 1;\n"
                                "      motors(quad3dof_out.duty);")
            assert "duty[0] += 1" in text
        return text

    args = ("regulation", "--impl", "fil", "--duration", "0.4")
    _run(tmp_path, "fair", *args)
    monkeypatch.setattr(pil, "package_text", sabotaged)
    _run(tmp_path, "bent", *args)
    a, b = _csv(tmp_path / "fair" / "regulation.csv"), _csv(tmp_path / "bent" / "regulation.csv")
    count = [c for c in range(256) if abs(chainlib.esc_rpm(c) - a["omega1_rpm"][0]) < 1e-3]
    assert len(count) == 1 and abs(b["omega1_rpm"][0] - chainlib.esc_rpm(count[0] + 1)) < 1e-3
    assert all(a[f"omega{i}_rpm"][0] == b[f"omega{i}_rpm"][0] for i in (2, 3, 4))
    assert np.count_nonzero(b["omega1_rpm"] != a["omega1_rpm"]) > len(a) // 2
