"""An export folder: the C files, the Arduino sketch, the Makefile, and a check that they build.

    DIR/quad3dof_controller.h, .c   the chain (codegen)
    DIR/quad3dof_pil_main.c         the UART frame loop `run --impl pil` runs (atmega2560)
    DIR/quad3dof/quad3dof.ino       the Arduino sketch (50 Hz timer, UM7 AHRS, ESC PWM) with copies of the C files
    DIR/Makefile                    `make` builds the firmware with avr-gcc (target host: the shared library)
    DIR/export.json                 what was exported: controller, source, constants, flash and RAM

The folder is written beside DIR and renamed into place once it built, so a refused export
leaves nothing half-written; when the compiler refuses the C, the generated files are kept in
a temporary folder named in the error.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import tempfile
from pathlib import Path

from quad3dof.embedded import codegen, pil, sil, toolchain
from quad3dof.embedded.chain import Chain
from quad3dof.core.errors import InputError

TARGETS = ("atmega2560", "host")
#: the sketch's Timer1: the Mega's 16 MHz crystal over its prescaler of 64 [Hz], and its 16-bit compare register
TIMER1_HZ = 16_000_000 / 64
TIMER1_MAX_COUNTS = 65_536
SKETCH = "quad3dof"
MANIFEST = "export.json"


@dataclasses.dataclass(frozen=True)
class Export:
    """Attributes:
        folder: the export folder.
        files: the files written, relative to it.
        target: atmega2560 or host.
        flash_bytes, ram_bytes: the PIL firmware's (atmega2560), else None.
    """

    folder: Path
    files: tuple[str, ...]
    target: str
    flash_bytes: int | None
    ram_bytes: int | None


#: `make sketch`: the Arduino core's build of the sketch, with the board's flags of its platform.txt
#: (Arduino Mega 2560: atmega2560 at 16 MHz) minus -flto.  WString.cpp is left out: under Debian's
#: avr-gcc 5.4 its DOUBLE_BUF_SIZE is not a constant expression, and the sketch uses no String.
SKETCH_RULES = [
    "ARDUINO_AVR ?= /usr/share/arduino/hardware/arduino/avr",
    "CORE = $(ARDUINO_AVR)/cores/arduino",
    "SKETCH_FLAGS = -mmcu=atmega2560 -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_MEGA2560 -DARDUINO_ARCH_AVR "
    "-Os -ffunction-sections -fdata-sections -I$(CORE) -I$(ARDUINO_AVR)/variants/mega -Iquad3dof",
    "SKETCH_CXX = -std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics -Wno-error=narrowing",
    "CORE_C = $(wildcard $(CORE)/*.c)", "CORE_CXX = $(filter-out $(CORE)/WString.cpp,$(wildcard $(CORE)/*.cpp))",
    "CORE_S = $(wildcard $(CORE)/*.S)",
    "CORE_O = $(patsubst $(CORE)/%,sketch-build/core/%.o,$(CORE_C) $(CORE_CXX) $(CORE_S))", "",
    "sketch: sketch-build/quad3dof.elf", "\tavr-size -A sketch-build/quad3dof.elf", "",
    "sketch-build/core/%.c.o: $(CORE)/%.c", "\t@mkdir -p $(@D)", "\tavr-gcc -c $(SKETCH_FLAGS) -std=gnu11 $< -o $@", "",
    "sketch-build/core/%.cpp.o: $(CORE)/%.cpp", "\t@mkdir -p $(@D)",
    "\tavr-g++ -c $(SKETCH_FLAGS) $(SKETCH_CXX) $< -o $@", "",
    "sketch-build/core/%.S.o: $(CORE)/%.S", "\t@mkdir -p $(@D)",
    "\tavr-gcc -c $(SKETCH_FLAGS) -x assembler-with-cpp $< -o $@", "",
    "sketch-build/core.a: $(CORE_O)", "\tavr-ar rcs $@ $^", "",
    "sketch-build/quad3dof.elf: quad3dof/quad3dof.ino quad3dof/quad3dof_controller.c quad3dof/quad3dof_controller.h "
    "sketch-build/core.a",
    "\tavr-g++ -c $(SKETCH_FLAGS) $(SKETCH_CXX) -x c++ -include Arduino.h quad3dof/quad3dof.ino "
    "-o sketch-build/sketch.o",
    "\tavr-gcc -c $(SKETCH_FLAGS) -std=gnu11 quad3dof/quad3dof_controller.c -o sketch-build/controller.o",
    "\tavr-gcc -mmcu=atmega2560 -Os -Wl,--gc-sections -o $@ sketch-build/sketch.o sketch-build/controller.o "
    "sketch-build/core.a -lm", ""]


def timer1_counts(period_s: float) -> int:
    """Timer1 counts per tick of the sketch; InputError ("rate_hz") unless the period is a whole
    number of them that the 16-bit compare register holds."""
    counts = TIMER1_HZ * period_s
    if abs(counts - round(counts)) > 1e-6 or not 1 <= round(counts) <= TIMER1_MAX_COUNTS:
        raise InputError("rate_hz", f"a rate whose period is a whole number of the sketch's 4 us Timer1 counts, "
                         f"at most {TIMER1_MAX_COUNTS} (e.g. 50, 100, 125 Hz)", f"{1.0 / period_s:g} Hz")
    return int(round(counts))


def makefile(target: str) -> str:
    """The Makefile: the firmware with avr-gcc (atmega2560) or the shared library (host)."""
    avr = " ".join(pil.AVR_FLAGS)
    host = " ".join(sil.HOST_FLAGS)
    lines = ["# quad3dof export: `make` builds " + ("the PIL firmware quad3dof_pil.elf with avr-gcc (the controller "
             "behind the UART frame loop that `quad3dof run --impl pil` runs) and prints its size;"
             if target == "atmega2560" else "the host shared library (what `quad3dof run --impl sil` calls);"),
             "# the Arduino sketch quad3dof/ builds in the Arduino IDE, with arduino-cli (board arduino:avr:mega), or",
             "# here: `make sketch` compiles it with the Arduino AVR core (Debian's arduino-core-avr, or",
             "# ARDUINO_AVR=DIR)",
             "# into sketch-build/quad3dof.elf, the firmware a lab flashes, and prints its size.",
             f"AVR_CFLAGS = {avr}", f"HOST_CFLAGS = {host}", "",
             f"all: {'quad3dof_pil.elf size' if target == 'atmega2560' else 'libquad3dof_controller.so'}", "",
             "quad3dof_pil.elf: quad3dof_pil_main.c quad3dof_controller.c quad3dof_controller.h",
             "\tavr-gcc $(AVR_CFLAGS) quad3dof_pil_main.c quad3dof_controller.c -o $@ -lm", "",
             "size: quad3dof_pil.elf", "\tavr-size -A quad3dof_pil.elf", "",
             "libquad3dof_controller.so: quad3dof_controller.c quad3dof_controller.h",
             "\tcc $(HOST_CFLAGS) quad3dof_controller.c -o $@ -lm", "",
             *(SKETCH_RULES if target == "atmega2560" else []),
             "clean:", "\trm -rf quad3dof_pil.elf libquad3dof_controller.so sketch-build", "",
             ".PHONY: all size clean sketch", ""]
    return "\n".join(lines)


def check_folder(out: Path) -> None:
    """Refuse an output folder that exists with files other than an export's (InputError "out")."""
    if out.exists() and not out.is_dir():
        raise InputError("out", "a folder for the export (or a new path)", f"{out} is a file")
    if out.is_dir():
        mine = {MANIFEST, SKETCH, codegen.HEADER, codegen.SOURCE, pil.FIRMWARE_MAIN, "Makefile", "quad3dof_pil.elf",
                "libquad3dof_controller.so", "sketch-build"}
        other = sorted(p.name for p in out.iterdir() if p.name not in mine)
        if other or (any(out.iterdir()) and not (out / MANIFEST).is_file()):
            raise InputError("out", "a new or empty folder, or an earlier export", f"{out} holds "
                             f"{', '.join(other) if other else 'files of no export'}")


def write(chain: Chain, out: Path, target: str) -> Export:
    """Write and build the export into `out` (see the module's docstring).

    Raises:
        InputError: unknown target, an output folder with other files; MissingTool; CompileError.
    """
    if target not in TARGETS:
        raise InputError("target", f"one of {', '.join(TARGETS)}", target)
    check_folder(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        flash = ram = None
        if target == "atmega2560":
            _, flash, ram = pil.build_firmware(chain, work)
            if flash > pil.FLASH_BYTES or ram > pil.RAM_BYTES:
                raise InputError("firmware", f"at most {pil.FLASH_BYTES} B flash and {pil.RAM_BYTES} B RAM "
                                 f"({pil.MCU})", f"{flash} B flash, {ram} B RAM")
            sketch = work / SKETCH
            sketch.mkdir()
            text = pil.package_text("sketch.ino").replace("@CONTROLLER@", chain.controller)
            text = text.replace("@TIMER1_COUNTS@", str(timer1_counts(chain.period_s)))
            (sketch / f"{SKETCH}.ino").write_text(text.replace("@RATE_HZ@", f"{1.0 / chain.period_s:.9g}"),
                                                  encoding="utf-8")
            for name in (codegen.HEADER, codegen.SOURCE):
                shutil.copyfile(work / name, sketch / name)
        else:
            sil.build_library(chain, work)
        (work / "Makefile").write_text(makefile(target), encoding="utf-8")
        doc = {"controller": chain.controller, "kind": chain.kind, "rate_hz": 1.0 / chain.period_s, "target": target,
               "source": list(chain.source), "flash_bytes": flash, "ram_bytes": ram,
               "flags": dict(chain.flags), "constants": {c.name: {"value": c.value, "unit": c.unit, "doc": c.doc}
                                                         for c in chain.constants}}
        (work / MANIFEST).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    except toolchain.CompileError as exc:
        err = toolchain.kept_copy(exc, work)
        shutil.rmtree(work, ignore_errors=True)
        raise err from None
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    if out.is_dir():
        shutil.rmtree(out)
    work.rename(out)
    files = tuple(sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()))
    return Export(out, files, target, flash, ram)
