"""Hardware in the loop: a board running the PIL firmware (`quad3dof_pil.elf` of an export folder,
flashed), on a serial port (pyserial), with the PIL frames: 'S' + (y, ref) -> 33 bytes, 'Z' -> 'z'.

Opening the port: the input is flushed and a reset must be echoed within SYNC_S; if not (a board
that the port's DTR just reset, in its bootloader, or a firmware in the middle of a frame), the
commander waits up to BOOT_S for the board to settle, fills any partial frame with resets,
flushes, and asks again.  Then one probe step is compared with the chain's float32 reference
(`reference.Float32Chain`), so that a board flashed with another controller is refused before
the run, and the board is reset.  Every answer must arrive within TIMEOUT_S.

`quad3dof emulate DIR --pty` puts an export's PIL firmware on simavr behind a pseudo-terminal,
so this path runs without a board.
"""

from __future__ import annotations

import time

import numpy as np

from quad3dof.core.errors import InputError, RunFailure
from quad3dof.embedded import pil
from quad3dof.embedded.chain import Chain
from quad3dof.embedded.reference import Float32Chain, StepOutput

DEFAULT_BAUD = 1_000_000  # the PIL firmware's UART0: 16 MHz / (8 (1 + 1)) with U2X0 [bit/s]
TIMEOUT_S = 2.0  # longest wait for an answer [s]
SYNC_S = 0.3  # first wait for a reset's echo [s]
BOOT_S = 3.0  # a board reset by opening its port: the Mega's bootloader waits ~1-2 s [s]
#: the probe step's input (phi, theta, psi, p, q, r) [rad, rad/s]: every channel non-zero
PROBE_Y = (0.05, -0.04, 0.1, 0.2, -0.15, 0.05)
PROBE_TOLERANCE_RPM = 0.5  # another controller is off by far more; PIL and the reference agree to the bit


class HilCommander:
    """A board on a serial port as the loop's commander (twin.loop.Commander).

    Args:
        chain: the exported chain the board must run (checked by a probe step).
        port: the serial device (a board's /dev/ttyACM0, or the pty `quad3dof emulate` prints).
        baud: its rate [bit/s].

    Raises:
        InputError: the port does not open ("port"); pyserial missing ("toolchain").
        RunFailure: no answer, a short answer, or another controller on the board.
    """

    impl = "hil"

    def __init__(self, chain: Chain, port: str, baud: int = DEFAULT_BAUD) -> None:
        try:
            import serial  # pyserial
        except ImportError:
            raise InputError("toolchain", "pyserial (pip install pyserial)", "not installed") from None
        self.chain, self.port, self.baud = chain, port, baud
        try:
            self._ser = serial.Serial(port, baud, timeout=TIMEOUT_S, write_timeout=TIMEOUT_S)
        except (serial.SerialException, ValueError, OverflowError, OSError) as exc:
            raise InputError("port", "a serial device with a board running the PIL firmware", f"{port} ({exc})") \
                from None
        self.round_trips_s: list[float] = []
        try:
            self._sync()
            self._probe()
            self.reset()
            self.round_trips_s.clear()
        except BaseException:
            self.close()
            raise

    def _port(self, action, what: str):
        """action() on the port; RunFailure naming the port when it went away (pyserial's
        SerialException, termios.error and OSError)."""
        try:
            return action()
        except Exception as exc:
            raise RunFailure("hil", f"{self.port}: the port failed while {what} ({type(exc).__name__}: {exc})") \
                from None

    def _read(self, n: int, what: str, timeout_s: float | None = None) -> bytes:
        timeout_s = TIMEOUT_S if timeout_s is None else timeout_s

        def read() -> bytes:
            self._ser.timeout = timeout_s
            return self._ser.read(n)
        data = self._port(read, f"reading {what}")
        if len(data) != n:
            raise RunFailure("hil", f"{self.port}: {len(data)} of the {n} bytes of {what} within {timeout_s:g} s "
                             "(a board that stopped, another firmware, or another baud rate)")
        return data

    def _write(self, data: bytes) -> None:
        def write() -> None:
            self._ser.write(data)
            self._ser.flush()
        self._port(write, "writing")

    def _echoed(self, timeout_s: float) -> bytes:
        self._write(pil.RESET)

        def read() -> bytes:
            self._ser.timeout = timeout_s
            return self._ser.read(1)
        return self._port(read, "waiting for a reset's echo")

    def _flush_input(self) -> None:
        self._port(self._ser.reset_input_buffer, "flushing its input")

    def _sync(self) -> None:
        self._flush_input()
        if self._echoed(SYNC_S) == pil.RESET_ECHO:
            return

        def settle() -> None:  # the bootloader's time, then the firmware's ready byte (or nothing)
            self._ser.timeout = BOOT_S
            self._ser.read(1)
        self._port(settle, "waiting for the board to boot")
        self._write(pil.RESET * pil.STEP_REQUEST_BYTES)  # completes a partial frame; the rest are resets
        time.sleep(SYNC_S)
        self._flush_input()
        got = self._echoed(TIMEOUT_S)
        if got != pil.RESET_ECHO:
            raise RunFailure("hil", f"{self.port}: no PIL firmware answers (a reset {pil.RESET!r} should be echoed "
                             f"{pil.RESET_ECHO!r}; found {got!r} within {TIMEOUT_S:g} s)")

    def _probe(self) -> None:
        ref = Float32Chain(self.chain)
        ref.reset()
        want = ref.step(np.array(PROBE_Y), np.zeros(3)).rpm_unclipped
        got = self.step(np.array(PROBE_Y), np.zeros(3)).rpm_unclipped
        if not np.all(np.abs(got.astype(float) - want.astype(float)) <= PROBE_TOLERANCE_RPM):
            raise RunFailure("hil", f"{self.port}: the board runs another controller than this run's "
                             f"{self.chain.controller} (probe step: expected {np.round(want, 1).tolist()} rpm, found "
                             f"{np.round(got, 1).tolist()}); flash this run's export (quad3dof export)")

    def reset(self) -> None:
        """quad3dof_reset on the board."""
        self._write(pil.RESET)
        got = self._read(1, "the reset's echo")
        if got != pil.RESET_ECHO:
            raise RunFailure("hil", f"{self.port}: the board answered {got!r} to a reset (expected {pil.RESET_ECHO!r}; "
                             "a framing error)")

    def step(self, y, ref) -> StepOutput:
        """One quad3dof_step on the board."""
        t0 = time.perf_counter()
        self._write(pil.step_frame(y, ref))
        data = self._read(pil.ANSWER_BYTES, "a step's answer")
        self.round_trips_s.append(time.perf_counter() - t0)
        return pil.step_answer(self.chain, data)

    def command(self, k: int, y: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotor commands before the clip [rpm] and torques [N m] (float64 of the board's floats)."""
        out = self.step(y, ref)
        return out.rpm_unclipped.astype(float), out.torque_nm.astype(float)

    def figures(self) -> dict:
        """The link's round trips (wall time); the board's cycles, flash and RAM are not seen from here."""
        r = np.array(self.round_trips_s) * 1e3
        return {"impl": "hil", "port": self.port, "baud": self.baud, "cycles_per_step_max": None,
                "round_trip_ms_max": float(r.max()) if r.size else None,
                "round_trip_ms_mean": float(r.mean()) if r.size else None,
                "period_ms": self.chain.period_s * 1e3, "flash_bytes": None, "ram_bytes": None}

    def close(self) -> None:
        """Close the port."""
        ser = getattr(self, "_ser", None)
        if ser is not None:
            ser.close()

    def __enter__(self) -> HilCommander:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
