"""Firmware in the loop: the exported Arduino sketch itself, built against the Arduino AVR core
(`make sketch` in an export folder), on simavr's ATmega2560 at 16 MHz, paced by the chip's clock.

Per tick k of the loop (the sketch's Timer1 period P, 20 ms at 50 Hz, from the tick at which its
starter ended):

- the twin's AHRS sample goes into UART1 as the UM7's Euler batch packet (`um7`), 27 bytes at the
  sketch's 115200 baud, put on the wire LEAD_S before the sketch's tick so that it has arrived
  (a silent or corrupted packet where the plan's AHRS faults say so: `twin.faults.FaultSchedule.wire`);
- the chip runs one period, its ISR, parser, step and analogWrite as they come, sleeping between;
- the ESC duty is read from the PWM timers' compare registers (or the pin, when analogWrite set it
  fully low or high) and mapped through the rig's ESC table (`chain.esc_rpm`) to the rotor commands
  the twin holds for the tick.

The harness reports the cycles the CPU was awake in each period (ISR, UART interrupts, parser,
step, PWM: `cycles_per_tick_max`), the step's own cycles, and the sketch's counters (overruns,
dropped packets, the failsafe) read from its RAM at their symbols' addresses (avr-nm).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from quad3dof.core.errors import InputError, RunFailure
from quad3dof.embedded import package, pil, toolchain, um7
from quad3dof.embedded.chain import DUTY_FULL_SCALE, Chain, esc_rpm
from quad3dof.twin.faults import WIRE_CORRUPT, WIRE_SILENT

#: the UM7 packet on the wire: 27 bytes x 10 bits at 115200 baud = 2.3 ms [s]
WIRE_S = um7.packet_bytes() * um7.BITS_PER_BYTE / um7.BAUD
LEAD_S = 0.004  # the packet goes on the wire this long before the tick [s] ...
PARSE_MARGIN_S = LEAD_S - WIRE_S  # ... which leaves the parser 1.7 ms after its last byte [s]
#: after the tick, the step and analogWrite must be done before the duties are read, LEAD_S before the
#: next tick: the worst step is 1.28 ms (dobc, docs/embedded.md), so a period of at least LEAD_S plus this
STEP_BUDGET_S = 0.002
SETPOINT_RAD = (0.0, 0.0, 0.0)  # the sketch's SETPOINT_RAD
#: the sketch's ESC pins (ESC_PIN = 2, 3, 5, 6 for rotors 1..4) on the Mega: (timer control register,
#: its COMnx1 bit, compare register, port register, port bit), data-space addresses (ATmega2560 datasheet)
ESC_PINS = ((0x90, 5, 0x9A, 0x2E, 4),   # D2 = PE4, OC3B
            (0x90, 3, 0x9C, 0x2E, 5),   # D3 = PE5, OC3C
            (0x90, 7, 0x98, 0x2E, 3),   # D5 = PE3, OC3A
            (0xA0, 7, 0xA8, 0x102, 3))  # D6 = PH3, OC4A
#: the registers dumped each tick: (data-space address, bytes); the compare registers are 16-bit
_REGISTERS = tuple(sorted({(tccr, 1) for tccr, _, _, _, _ in ESC_PINS} | {(ocr, 2) for _, _, ocr, _, _ in ESC_PINS}
                          | {(port, 1) for _, _, _, port, _ in ESC_PINS}))
STATUS_SYMBOL, OUT_SYMBOL = "quad3dof_status", "quad3dof_out"
_STATUS = struct.Struct("<HHHHB")  # overruns, dropped, packets, stale_ticks, failsafe
_OUT = struct.Struct("<4f4f3f4BB")  # rpm, rpm_unclipped, torque_nm, duty, clipped
DATA_SPACE = 0x800000  # avr-nm's offset of the data space


def symbols(elf: Path) -> dict[str, tuple[int, int]]:
    """The sketch's data symbols: name -> (data-space address, size [B]), from avr-nm -S."""
    nm = shutil.which("avr-nm")
    if nm is None:
        raise toolchain.MissingTool("avr-nm", "binutils-avr")
    res = subprocess.run([nm, "-S", str(elf)], capture_output=True, text=True)
    if res.returncode != 0:
        raise RunFailure("fil", f"avr-nm could not read {elf}: {res.stderr.strip()[-300:] or res.returncode}")
    out = res.stdout
    found = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and int(parts[0], 16) >= DATA_SPACE:
            found[parts[3]] = (int(parts[0], 16) - DATA_SPACE, int(parts[1], 16))
    return found


def period_cycles(period_s: float) -> int:
    """Chip cycles per tick of the sketch; InputError ("rate_hz") for a period Timer1 cannot keep or
    too short for the packet before the tick and the step after it."""
    counts = package.timer1_counts(period_s)
    if period_s < LEAD_S + STEP_BUDGET_S - 1e-12:
        raise InputError("rate_hz", f"a period of at least {(LEAD_S + STEP_BUDGET_S) * 1e3:.1f} ms under fil (the "
                         f"UM7 packet goes on the wire {LEAD_S * 1e3:.1f} ms before the tick, and the step needs up to "
                         f"{STEP_BUDGET_S * 1e3:g} ms after it)", f"{1.0 / period_s:g} Hz")
    return counts * int(round(pil.F_CPU_HZ / package.TIMER1_HZ))


def check_setpoint(setpoint) -> None:
    """InputError ("setpoint") unless the scenario's set-point (a twin.schedule.Setpoint) is the
    sketch's constant SETPOINT_RAD."""
    if setpoint.type != "constant" or any(abs(math.radians(v) - r) > 1e-12
                                          for v, r in zip(setpoint.attitude_deg, SETPOINT_RAD)):
        found = f"constant {list(setpoint.attitude_deg)} deg" if setpoint.type == "constant" else \
            f"a {setpoint.type} wave of {list(setpoint.amplitude_deg)} deg about {list(setpoint.attitude_deg)}"
        raise InputError("setpoint", "a constant set-point of (0, 0, 0) deg under --impl fil (the sketch's "
                         "SETPOINT_RAD; --impl pil takes any)", found)


def duty_counts(regs: bytes) -> list[int]:
    """The four ESC duties [0..255] from the dumped registers (_REGISTERS' order)."""
    val: dict[int, int] = {}
    i = 0
    for addr, n in _REGISTERS:
        val[addr] = int.from_bytes(regs[i:i + n], "little")
        i += n
    out = []
    for tccr, com, ocr, port, bit in ESC_PINS:
        if val[tccr] >> com & 1:  # the compare output drives the pin: 8-bit phase-correct PWM
            out.append(min(val[ocr], DUTY_FULL_SCALE))
        else:  # analogWrite(0) / (255): a plain low / high pin
            out.append(DUTY_FULL_SCALE if val[port] >> bit & 1 else 0)
    return out


def build_sketch(chain: Chain, folder: Path) -> tuple[Path, int, int]:
    """Export the chain into `folder` and build its sketch with the Arduino core (`make sketch`):
    the ELF, its flash and RAM [B]."""
    tools = toolchain.avr()
    core = toolchain.arduino_core()
    make = shutil.which("make")
    if make is None:
        raise toolchain.MissingTool("make", "make")
    package.write(chain, folder, "atmega2560")
    cached = _core_cache(core, tools.gcc)
    build = folder / "sketch-build"
    if cached.is_dir():  # the core's objects, newer than its sources: make compiles only the sketch
        shutil.copytree(cached, build, dirs_exist_ok=True)
    res = subprocess.run([make, "-s", "-C", str(folder), "sketch", f"ARDUINO_AVR={core}"], capture_output=True,
                         text=True)
    if res.returncode != 0:
        lines = [ln for ln in (res.stderr or res.stdout).splitlines() if ln.strip()]
        first = next((ln for ln in lines if "error" in ln), lines[-1] if lines else f"exit {res.returncode}")
        raise toolchain.CompileError("make sketch", first.strip(), folder / package.SKETCH / f"{package.SKETCH}.ino")
    elf = build / "quad3dof.elf"
    if not cached.is_dir():
        tmp = Path(tempfile.mkdtemp(prefix=".core.", dir=cached.parent))
        shutil.copytree(build / "core", tmp / "core")
        shutil.copy2(build / "core.a", tmp / "core.a")
        try:
            os.rename(tmp, cached)
        except OSError:  # another run cached it first
            shutil.rmtree(tmp, ignore_errors=True)
    flash, ram = pil.sizes(tools.size, elf)
    return elf, flash, ram


def _core_cache(core: Path, gcc: str) -> Path:
    """Where the Arduino core's objects are kept between builds: keyed by the sketch's rules, the
    core's folder and file stamps, and the compiler."""
    stamps = sorted(f"{p}:{p.stat().st_mtime_ns}:{p.stat().st_size}" for p in (core / "cores" / "arduino").iterdir())
    version = subprocess.run([gcc, "--version"], capture_output=True, text=True).stdout
    key = hashlib.sha256("\0".join([*package.SKETCH_RULES, str(core), *stamps, version]).encode()).hexdigest()[:16]
    root = pil.cache_root()
    root.mkdir(parents=True, exist_ok=True)
    return root / f"arduino-core-{key}"


class FilCommander:
    """The sketch on simavr as the loop's commander (twin.loop.Commander, with its sensor_wire and
    rotor_range_rpm hooks).

    Args:
        chain: the exported chain.
        folder: where the export is written and built (default: a temporary folder, removed on close).

    Raises:
        MissingTool: no avr-gcc, Arduino core, make, libsimavr or host compiler.
        InputError: a rate the sketch's timer cannot keep ("rate_hz"), a sketch larger than the chip.
    """

    impl = "fil"

    def __init__(self, chain: Chain, folder: Path | None = None) -> None:
        self.chain = chain
        self.period_cycles = period_cycles(chain.period_s)
        pil.harness()
        self._harness: pil.Harness | None = None
        self._tmp = None if folder is not None else tempfile.TemporaryDirectory(prefix="quad3dof-fil-")
        where = (folder if folder is not None else Path(self._tmp.name)) / "export"  # type: ignore[union-attr]
        try:
            self.elf, self.flash_bytes, self.ram_bytes = build_sketch(chain, where)
        except toolchain.CompileError as exc:
            if self._tmp is not None:
                exc = toolchain.kept_copy(exc, where)
                self._tmp.cleanup()
            raise exc from None
        except BaseException:
            self.close()
            raise
        try:
            if self.flash_bytes > pil.FLASH_BYTES or self.ram_bytes > pil.RAM_BYTES:
                raise InputError("firmware", f"at most {pil.FLASH_BYTES} B flash and {pil.RAM_BYTES} B RAM "
                                 f"({pil.MCU})", f"{self.flash_bytes} B flash, {self.ram_bytes} B RAM")
            syms = symbols(self.elf)
            for name, st in ((STATUS_SYMBOL, _STATUS), (OUT_SYMBOL, _OUT)):
                if syms.get(name, (0, 0))[1] != st.size:
                    raise RunFailure("fil", f"the sketch has no {name} of {st.size} B (found {syms.get(name)})")
        except BaseException:
            self.close()
            raise
        dump = [*_REGISTERS, (syms[STATUS_SYMBOL][0], _STATUS.size), (syms[OUT_SYMBOL][0], _OUT.size)]
        self._dump_bytes = sum(n for _, n in dump)
        self._rpm_clip = (float(chain.value("RPM_MIN")), float(chain.value("RPM_MAX")))
        self.rotor_range_rpm = (0.0, self._rpm_clip[1])
        self.clip_rpm = 0.0
        self._wire: np.ndarray | None = None
        self._k = 0
        self._harness = pil.Harness("fil", "fil", self.elf, tuple(f"{a:x}:{n}" for a, n in dump))
        try:
            raw = self._harness.read(17)
            if raw[0] != 0:
                raise RunFailure("fil", "the sketch did not finish its ESC starter within 10 s of chip time "
                                 f"(harness status {raw[0]}); the harness said: {self._harness.said()}")
            tick_cycle, _now = struct.unpack("<QQ", raw[1:])
        except BaseException:
            self.close()
            raise
        self._origin = tick_cycle + self.period_cycles  # the sketch's first controller tick: the loop's tick 0
        self._lead = int(round(LEAD_S * pil.F_CPU_HZ))
        self.busy: list[int] = []
        self.steps: list[int] = []
        self.status = (0, 0, 0, 0, 0)
        self.failsafe_tick: int | None = None

    def sensor_wire(self, events: np.ndarray) -> None:
        """The per-tick packet events of the plan's AHRS faults (the loop's hook)."""
        self._wire = np.asarray(events, dtype=np.uint8)

    def reset(self) -> None:
        """The sketch resets its controller when its starter ends; a second loop on one board is refused."""
        if self._k:
            raise RunFailure("fil", "the sketch runs one loop per board (it resets only with the board)")

    def command(self, k: int, y: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One tick of the sketch: the rotor speeds its PWM gives through the ESC table [rpm], and the
        torques its step computed (read from its RAM) [N m]."""
        if k != self._k:
            raise RunFailure("fil", f"tick {k} out of order (the sketch is at tick {self._k})")
        if np.any(np.abs(np.asarray(ref, dtype=float) - SETPOINT_RAD) > 1e-12):  # check_setpoint comes first
            raise InputError("setpoint", "a constant set-point of (0, 0, 0) deg under --impl fil (the sketch's "
                             "SETPOINT_RAD; --impl pil takes any)", f"{np.degrees(ref).round(3).tolist()} deg")
        assert self._harness is not None
        event = 0 if self._wire is None or k >= self._wire.size else int(self._wire[k])
        tick = self._origin + k * self.period_cycles
        if event != WIRE_SILENT:
            pkt = um7.euler_packet(y, k * self.chain.period_s)
            if event == WIRE_CORRUPT:
                pkt = um7.corrupted(pkt)
            self._harness.write(b"U" + struct.pack("<QB", tick - self._lead, len(pkt)) + pkt)
        self._harness.write(b"R" + struct.pack("<Q", tick + self.period_cycles - self._lead))
        raw = self._harness.read(1 + 16 + 4 + self._dump_bytes)
        if raw[0] != 0:
            raise RunFailure("fil", f"the sketch stopped or crashed at tick {k} (harness status {raw[0]}); "
                             f"the harness said: {self._harness.said()}")
        busy, step = struct.unpack("<QQ", raw[1:17])
        ticks = struct.unpack("<I", raw[17:21])[0]
        if ticks != 1:
            raise RunFailure("fil", f"the sketch's Timer1 ticked {ticks} times in tick {k}'s period (expected 1)")
        regs_n = sum(n for _, n in _REGISTERS)
        regs, status, out = raw[21:21 + regs_n], raw[21 + regs_n:21 + regs_n + _STATUS.size], \
            raw[21 + regs_n + _STATUS.size:]
        self.status = _STATUS.unpack(status)
        if self.status[4] and self.failsafe_tick is None:
            self.failsafe_tick = k
        if not step and not self.status[4]:
            raise RunFailure("fil", f"the sketch's step of tick {k} did not end before its duties were read, "
                             f"{LEAD_S * 1e3:.1f} ms before the next tick (a step longer than the period allows)")
        self.busy.append(busy)
        if step:
            self.steps.append(step)
        self._k += 1
        fields = _OUT.unpack(out)
        lo, hi = self._rpm_clip  # the chain's ESC clip, as the loop records it for the other impls
        self.clip_rpm = 0.0 if self.status[4] else max(max(lo - v, v - hi, 0.0) for v in fields[4:8])
        rpm = np.array([esc_rpm(c) for c in duty_counts(regs)])
        return rpm, np.array(fields[8:11], dtype=float)

    def figures(self) -> dict:
        """Busy cycles per tick, the step's cycles, the sketch's counters, flash and RAM."""
        b, c = np.array(self.busy, dtype=float), np.array(self.steps, dtype=float)
        cmax = int(c.max()) if c.size else None
        bmax = int(b.max()) if b.size else None
        overruns, dropped, packets, stale, failsafe = self.status
        return {"impl": "fil", "cycles_per_tick_max": bmax, "cycles_per_tick_mean": float(b.mean()) if b.size else None,
                "cycles_per_step_max": cmax, "cycles_per_step_mean": float(c.mean()) if c.size else None,
                "cycles_per_step_min": int(c.min()) if c.size else None,
                "step_ms_at_16mhz": None if cmax is None else cmax / pil.F_CPU_HZ * 1e3,
                "step_ms_mean_at_16mhz": float(c.mean()) / pil.F_CPU_HZ * 1e3 if c.size else None,
                "period_ms": self.chain.period_s * 1e3,
                "period_share": None if bmax is None else bmax / self.period_cycles,
                "overruns": overruns, "packets": packets, "packets_dropped": dropped, "stale_ticks": stale,
                "failsafe": bool(failsafe),
                "failsafe_t_s": None if self.failsafe_tick is None else self.failsafe_tick * self.chain.period_s,
                "flash_bytes": self.flash_bytes, "ram_bytes": self.ram_bytes}

    def close(self) -> None:
        """Stop the harness and remove the temporary folder."""
        if self._harness is not None:
            self._harness.close()
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> FilCommander:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
