"""Processor in the loop: the firmware built by avr-gcc for the ATmega2560 and run on simavr
at 16 MHz; every tick the measurement goes in over the emulated UART0 and the rotor commands
come back out.

The harness (`harness.c`, on libsimavr) is compiled on first use and cached under the user's
cache folder ($XDG_CACHE_HOME or ~/.cache, quad3dof/) keyed by a hash of its source, libsimavr's
header and the build command; it runs as a child process, one simavr instance each.  The firmware is
`firmware_pil.c` plus the exported controller, -Os; flash and RAM are avr-size's figures
(flash = .text + .data, RAM = .data + .bss, the stack not counted); cycles are counted by the
harness between the firmware's start- and end-of-step markers.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import select
import struct
import subprocess
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np

from quad3dof.embedded import codegen, toolchain
from quad3dof.embedded.chain import Chain
from quad3dof.embedded.reference import StepOutput
from quad3dof.core.errors import InputError, RunFailure

MCU = "atmega2560"
F_CPU_HZ = 16_000_000  # the Mega2560's crystal [Hz]
FLASH_BYTES = 262_144  # ATmega2560 flash [B] (datasheet)
RAM_BYTES = 8_192  # ATmega2560 SRAM [B] (datasheet)
AVR_FLAGS = ("-mmcu=atmega2560", "-DF_CPU=16000000UL", "-Os", "-std=c99", "-Wall")
FIRMWARE_MAIN = "quad3dof_pil_main.c"
HARNESS_SOURCE = "harness.c"
_ANSWER = struct.Struct("<4f3f4BB")  # rpm_unclipped, torque_nm, duty, clipped
#: the longest wall time the harness may take for one answer [s]: the chip's own limit is 10 s of chip
#: time, simavr runs the chip at many times its speed, and the 5 s starter of fil comes first
ANSWER_WALL_S = 60.0
#: the PIL firmware's frames (firmware_pil.c): a step request, its answer's length, a reset and its echo
STEP_REQUEST_BYTES = 1 + 9 * 4
ANSWER_BYTES = _ANSWER.size
RESET, RESET_ECHO, READY = b"Z", b"z", b"R"


def step_frame(y, ref) -> bytes:
    """The step request: 'S' and (y, ref) as 9 little-endian float32."""
    vals = np.concatenate([np.asarray(y, dtype=float), np.asarray(ref, dtype=float)]).astype("<f4")
    return b"S" + vals.tobytes()


def step_answer(chain: Chain, data: bytes) -> StepOutput:
    """A step's answer as the chain's output (the clip applied as the chain does)."""
    v = _ANSWER.unpack(data)
    un = np.array(v[0:4], dtype=np.float32)
    rpm = np.clip(un, np.float32(chain.value("RPM_MIN")), np.float32(chain.value("RPM_MAX")))
    return StepOutput(rpm, un, np.array(v[4:7], dtype=np.float32), np.array(v[7:11], dtype=np.uint8))


def package_text(name: str) -> str:
    """A C file shipped in this package (harness.c, firmware_pil.c)."""
    return resources.files("quad3dof.embedded").joinpath(name).read_text(encoding="utf-8")


def cache_root() -> Path:
    """The user's cache folder for quad3dof."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "quad3dof"


def harness() -> Path:
    """The harness executable, built on first use (cached by the hash of its source and command)."""
    cc, inc = toolchain.host_compiler(), toolchain.simavr_headers()
    text = package_text(HARNESS_SOURCE)
    flags = ["-O2", "-std=gnu99", f"-I{inc}"]
    simavr = (inc / "sim_avr.h").read_text(encoding="utf-8", errors="replace")  # a new libsimavr: a new build
    key = hashlib.sha256("\0".join([text, simavr, cc, *flags]).encode()).hexdigest()[:16]
    exe = cache_root() / f"pil-harness-{key}" / "harness"
    if exe.is_file():
        return exe
    exe.parent.mkdir(parents=True, exist_ok=True)
    src = exe.parent / HARNESS_SOURCE
    src.write_text(text, encoding="utf-8")
    tmp = exe.parent / f"harness.{os.getpid()}.tmp"
    toolchain.compile_c([cc, *flags, str(src), "-o", str(tmp), "-lsimavr"], src)
    os.replace(tmp, exe)
    return exe


def firmware_sources(chain: Chain, folder: Path) -> list[Path]:
    """Write the controller and the PIL main into `folder`; the C files to compile."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / codegen.HEADER).write_text(codegen.header(chain), encoding="utf-8")
    (folder / codegen.SOURCE).write_text(codegen.source(chain), encoding="utf-8")
    (folder / FIRMWARE_MAIN).write_text(package_text("firmware_pil.c"), encoding="utf-8")
    return [folder / FIRMWARE_MAIN, folder / codegen.SOURCE]


def build_firmware(chain: Chain, folder: Path) -> tuple[Path, int, int]:
    """The ELF in `folder` and its flash and RAM [B]."""
    tools = toolchain.avr()
    srcs = firmware_sources(chain, folder)
    elf = folder / "quad3dof_pil.elf"
    toolchain.compile_c([tools.gcc, *AVR_FLAGS, *map(str, srcs), "-o", str(elf), "-lm"], srcs[1])
    flash, ram = sizes(tools.size, elf)
    return elf, flash, ram


def sizes(avr_size: str, elf: Path) -> tuple[int, int]:
    """(flash, RAM) [B] from avr-size -A: .text + .data, .data + .bss."""
    out = subprocess.run([avr_size, "-A", str(elf)], capture_output=True, text=True, check=True).stdout
    sec = {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\w+)\s+(\d+)", out, re.M)}
    return sec.get(".text", 0) + sec.get(".data", 0), sec.get(".data", 0) + sec.get(".bss", 0)


class Harness:
    """The harness (`harness MODE ELF ARGS...`) as a child process, its protocol on a pipe.

    Args:
        impl: the run's --impl, named in errors ("pil", "fil").
        mode: the harness's mode ("pil", "fil").
        elf: the firmware.
        args: the mode's further arguments.

    Raises:
        MissingTool: no libsimavr or host compiler (the harness is built on first use).
    """

    def __init__(self, impl: str, mode: str, elf: Path, args: tuple[str, ...] = ()) -> None:
        self.impl = impl
        exe = harness()
        self._log = tempfile.TemporaryFile()
        self._proc = subprocess.Popen([str(exe), mode, str(elf), *args], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=self._log, bufsize=0)

    def said(self) -> str:
        """The last of what the harness wrote on stderr, or 'nothing'."""
        self._log.seek(0)
        return self._log.read().decode(errors="replace").strip()[-400:] or "nothing"

    def read(self, n: int) -> bytes:
        """Exactly n bytes of answer (RunFailure when the harness stopped before, or gave none within
        ANSWER_WALL_S of wall time: its own limit is chip time, this one catches a harness that hangs)."""
        assert self._proc.stdout is not None
        fd, raw, deadline = self._proc.stdout.fileno(), b"", time.monotonic() + ANSWER_WALL_S
        while len(raw) < n:
            ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                raise RunFailure(self.impl, f"the harness gave {len(raw)} of {n} bytes of answer within "
                                 f"{ANSWER_WALL_S:g} s (it hangs); it said: {self.said()}")
            chunk = os.read(fd, n - len(raw))
            if not chunk:
                break
            raw += chunk
        if len(raw) != n:
            try:  # the answer ended: the harness is on its way out, its exit status says how
                code = self._proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                code = None
            raise RunFailure(self.impl, f"the harness stopped (expected {n} bytes of answer, found {len(raw)}; "
                             f"exit {code}); it said: {self.said()}")
        return raw

    def write(self, data: bytes) -> None:
        """Send a request (RunFailure when the harness is gone)."""
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(data)
            self._proc.stdin.flush()
        except BrokenPipeError:  # the harness is gone: say so here, not as the CLI's own closed stdout
            code = self._proc.wait(timeout=5.0)
            raise RunFailure(self.impl, f"the harness stopped before a request (exit {code}); it said: "
                             f"{self.said()}") from None

    def close(self) -> None:
        """Stop the harness (its stdin closed, then killed after STOP_S) and wait for it."""
        def ask() -> None:
            assert self._proc.stdin is not None
            with contextlib.suppress(BrokenPipeError):
                self._proc.stdin.close()
        stop_child(self._proc, self._log, ask)


#: how long a child harness gets to stop when asked, before it is killed [s]
STOP_S = 5.0


def stop_child(proc: subprocess.Popen, log, ask) -> None:
    """Ask a running child to stop (`ask()`), kill it after STOP_S, wait for it, close its stdout
    and its stderr log."""
    if proc.poll() is None:
        ask()
        try:
            proc.wait(timeout=STOP_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()
    log.close()


class PilCommander:
    """The firmware on simavr as the loop's commander (twin.loop.Commander).

    Args:
        chain: the exported chain.
        folder: where the C and the ELF are written (default: a temporary folder, removed on close).

    Raises:
        MissingTool: no avr-gcc, avr-libc, libsimavr or host compiler.
        InputError: firmware larger than the chip (field "firmware").
    """

    impl = "pil"

    def __init__(self, chain: Chain, folder: Path | None = None) -> None:
        self.chain = chain
        harness()
        self._tmp = None if folder is not None else tempfile.TemporaryDirectory(prefix="quad3dof-pil-")
        where = folder if folder is not None else Path(self._tmp.name)  # type: ignore[union-attr]
        try:
            self.elf, self.flash_bytes, self.ram_bytes = build_firmware(chain, where)
        except toolchain.CompileError as exc:
            if self._tmp is None:
                raise
            err = toolchain.kept_copy(exc, where)
            self._tmp.cleanup()
            raise err from None
        if self.flash_bytes > FLASH_BYTES or self.ram_bytes > RAM_BYTES:
            raise InputError("firmware", f"at most {FLASH_BYTES} B flash and {RAM_BYTES} B RAM ({MCU})",
                             f"{self.flash_bytes} B flash, {self.ram_bytes} B RAM")
        self._harness = Harness("pil", "pil", self.elf)
        try:
            status, ready, _ = self._answer(1)
            if status != 0 or ready != READY:
                raise RunFailure("pil", f"the firmware did not start (expected the ready byte b'R', found {ready!r}, "
                                 f"status {status}); the harness said: {self._harness.said()}")
        except BaseException:
            self.close()
            raise
        self.cycles: list[int] = []

    def _answer(self, n: int) -> tuple[int, bytes, int]:
        raw = self._harness.read(1 + n + 8)
        return raw[0], raw[1:1 + n], struct.unpack("<Q", raw[1 + n:])[0]

    def _request(self, frame: bytes, n: int) -> tuple[bytes, int]:
        self._harness.write(bytes((len(frame), n)) + frame)
        status, data, cycles = self._answer(n)
        if status != 0:
            raise RunFailure("pil", "the firmware " + ("gave no answer within 10 s of chip time" if status == 1 else
                                                        "stopped or crashed") + f" (harness status {status})")
        return data, cycles

    def reset(self) -> None:
        """quad3dof_reset on the chip."""
        data, _ = self._request(RESET, 1)
        if data != RESET_ECHO:
            raise RunFailure("pil", f"the firmware answered {data!r} to a reset (expected b'z')")

    def step(self, y, ref) -> StepOutput:
        """One quad3dof_step on the chip (inputs rounded to float32)."""
        data, cycles = self._request(step_frame(y, ref), ANSWER_BYTES)
        self.cycles.append(cycles)
        return step_answer(self.chain, data)

    def command(self, k: int, y: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotor commands before the clip [rpm] and torques [N m] (float64 of the chip's floats)."""
        out = self.step(y, ref)
        return out.rpm_unclipped.astype(float), out.torque_nm.astype(float)

    def figures(self) -> dict:
        """Cycles per step, step time at 16 MHz, the period, flash and RAM."""
        c = np.array(self.cycles, dtype=float)
        cmax = int(c.max()) if c.size else None
        return {"impl": "pil", "cycles_per_step_max": cmax,
                "cycles_per_step_mean": float(c.mean()) if c.size else None,
                "cycles_per_step_min": int(c.min()) if c.size else None,
                "step_ms_at_16mhz": None if cmax is None else cmax / F_CPU_HZ * 1e3,
                "step_ms_mean_at_16mhz": float(c.mean()) / F_CPU_HZ * 1e3 if c.size else None,
                "period_ms": self.chain.period_s * 1e3, "period_share": None if cmax is None else
                cmax / F_CPU_HZ / self.chain.period_s, "flash_bytes": self.flash_bytes, "ram_bytes": self.ram_bytes}

    def close(self) -> None:
        """Stop the harness and remove the temporary folder."""
        self._harness.close()
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> PilCommander:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
