"""The C tools an export runs with: the host compiler (SIL), avr-gcc and avr-size (the
firmware), libsimavr (PIL).  Each is looked up when needed, or `MissingTool` names it and
the Debian package that has it."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from quad3dof.core.errors import InputError

#: the Debian packages of the whole toolchain (the README's install line)
DEBIAN_PACKAGES = ("gcc-avr", "avr-libc", "simavr", "libsimavr-dev")
INSTALL_LINE = "sudo apt-get install -y " + " ".join(DEBIAN_PACKAGES)
SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")


class MissingTool(InputError):
    """A tool the command needs is not installed (exit 2, naming it and its package)."""

    def __init__(self, tool: str, package: str) -> None:
        super().__init__("toolchain", f"{tool} (Debian package {package}: {INSTALL_LINE})", "not found")
        self.tool = tool


class CompileError(InputError):
    """A compiler refused the generated C: its first error line, the file kept for reading."""

    def __init__(self, compiler: str, first_line: str, kept: Path) -> None:
        super().__init__(f"{compiler} on {kept} (kept)", "C that compiles", first_line)


@dataclasses.dataclass(frozen=True)
class AvrToolchain:
    """Attributes:
        gcc: avr-gcc.
        size: avr-size (flash and RAM of the firmware)."""

    gcc: str
    size: str


def host_compiler() -> str:
    """$CC, else cc, gcc or clang on PATH."""
    for name in [os.environ.get("CC", ""), "cc", "gcc", "clang"]:
        path = shutil.which(name) if name else None
        if path:
            return path
    raise MissingTool("a host C compiler (cc)", "gcc")


def avr() -> AvrToolchain:
    """avr-gcc (with avr-libc's headers) and avr-size."""
    gcc, size = shutil.which("avr-gcc"), shutil.which("avr-size")
    if gcc is None:
        raise MissingTool("avr-gcc", "gcc-avr")
    if size is None:
        raise MissingTool("avr-size", "binutils-avr")
    probe = subprocess.run([gcc, "-mmcu=atmega2560", "-E", "-x", "c", "-", "-o", os.devnull],
                           input="#include <avr/io.h>\n", capture_output=True, text=True)
    if probe.returncode != 0:
        raise MissingTool("avr-libc (avr/io.h)", "avr-libc")
    return AvrToolchain(gcc, size)


#: where Debian's arduino-core-avr puts the Arduino AVR core ($ARDUINO_AVR names another)
ARDUINO_AVR = Path("/usr/share/arduino/hardware/arduino/avr")
ARDUINO_PACKAGE = "arduino-core-avr"


def arduino_core() -> Path:
    """The Arduino AVR core the exported sketch builds against: $ARDUINO_AVR, else Debian's
    arduino-core-avr (the folder with cores/arduino/Arduino.h and variants/mega)."""
    root = Path(os.environ.get("ARDUINO_AVR") or ARDUINO_AVR)
    if not (root / "cores" / "arduino" / "Arduino.h").is_file() or not (root / "variants" / "mega").is_dir():
        raise MissingTool(f"the Arduino AVR core ({root}/cores/arduino/Arduino.h)", ARDUINO_PACKAGE)
    return root


def simavr_headers() -> Path:
    """The folder that holds simavr/sim_avr.h (libsimavr-dev)."""
    if not SIMAVR_HEADER.is_file():
        raise MissingTool("libsimavr headers (simavr/sim_avr.h)", "libsimavr-dev")
    return SIMAVR_HEADER.parent


def kept_copy(exc: CompileError, folder: Path) -> CompileError:
    """The same error, its files copied out of a folder about to be removed (kept for reading)."""
    kept = Path(tempfile.mkdtemp(prefix="quad3dof-c-failed-"))
    shutil.copytree(folder, kept, dirs_exist_ok=True)
    name = Path(exc.where.split(" on ")[1].removesuffix(" (kept)")).name
    return CompileError(exc.where.split(" on ")[0], str(exc.found), kept / name)


def compile_c(cmd: list[str], kept: Path) -> None:
    """Run a compile command; CompileError with the compiler's first error line."""
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        lines = [ln for ln in (res.stderr or res.stdout).splitlines() if ln.strip()]
        first = next((ln for ln in lines if "error" in ln), lines[0] if lines else f"exit {res.returncode}")
        raise CompileError(Path(cmd[0]).name, first.strip(), kept)
