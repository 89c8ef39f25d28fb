"""The documented figures, re-measured by the commands that make them.

Under the lock (`requirements-lock.txt` installed on the platform the figures were measured on,
`support.LOCKED`) each figure must be what the docs print, to the printed digit. On other
versions (CI's unlocked install, a user's own environment) each is held within the tolerance
stated beside it: a fit is a nonconvex optimisation whose result moves with the last bits of
NumPy, SciPy and MuJoCo, so no rounding argument bounds it; the tolerances are a few times the
moves seen between releases.
"""

from __future__ import annotations

import json
import re
import subprocess

import pytest

from support import LOCKED, REPO, SHARED, figure_matches, fil_missing, find, needs_pil, needs_shared

pytestmark = pytest.mark.slow

MANIFEST = SHARED / "rig-data" / "manifest.toml"
#: unlocked: percentage points on a mean fit, and on one axis's fit (the releases of NumPy and
#: SciPy before the lock moved the split's mean by 1.1 points, the training's by 1.8, an axis by 3.2)
MEAN_FIT_POINTS, AXIS_FIT_POINTS = 3.0, 8.0
#: unlocked: deg on an RMSE of a few deg (the same releases moved it by 0.06 deg)
RMSE_DEG = 0.3
#: unlocked: relative, on the emulated chip's cycle counts (they follow the float values the
#: twin feeds the chain: the same releases moved a maximum by 1.2 %)
CYCLES_REL = 0.05
#: the compiler the firmware sizes and cycle counts were measured with (docs/embedded.md)
AVR_GCC = "5.4.0"


def _exact_firmware() -> bool:
    """Flash and RAM are avr-gcc's, not the Python packages': exact where it is the documented one."""
    out = subprocess.run(["avr-gcc", "--version"], capture_output=True, text=True).stdout
    return LOCKED and f" {AVR_GCC}" in out.splitlines()[0]


def _table(page: str, head: str) -> dict[str, list[str]]:
    """A docs table whose header row starts with `head`: first cell (unquoted) -> the other cells."""
    text = (REPO / "docs" / page).read_text()
    assert head in text, f"docs/{page}: no table headed {head!r}"
    rows = {}
    for line in text.split(head, 1)[1].split("\n\n", 1)[0].splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[1:]
    return rows


def _number(cell: str) -> str:
    """A table cell's figure as printed: '14 699' -> '14699', '4.6 % of 22.5 ms' -> '4.6'."""
    return cell.split("%")[0].replace(" ", "")


@needs_shared
def test_the_split_validation_figures_are_what_identify_prints(tmp_path, capsys):
    """README, docs/identification.md and docs/verified.md: the default open-loop identification
    of the shared manifest, its 3 held-out 3-DoF runs and its training windows."""
    from quad3dof.cli import main

    assert main(["identify", "--manifest", str(MANIFEST), "--kind", "open-loop", "--out", str(tmp_path / "fit.toml")]) == 0
    out = capsys.readouterr().out
    val = find(r"validation, axes moving >= 10 deg: mean fit ([-\d.]+) % over (\d+); the (\d+) that move less: "
               r"mean RMSE ([\d.]+) deg", out, "identify's output")
    train = find(r"training, axes moving >= 10 deg: mean fit ([-\d.]+) % over (\d+)", out, "identify's output")
    axes = dict(re.findall(r"(roll|pitch|yaw) ([-\d.]+) %", find(r"validation 3dof:(.*)", out, "identify's output").group(1)))
    assert set(axes) == {"roll", "pitch", "yaw"}, out
    assert (val.group(2), val.group(3), train.group(2)) == ("6", "3", "32"), out
    readme = find(r"\*\*([\d.]+) %\*\* over the 6 moving axes,\s+([\d.]+) deg RMSE", (REPO / "README.md").read_text(),
                  "README.md")
    row = find(r"\*\*([\d.]+) %\*\* over the 6 moving axes \(roll ([-\d.]+), pitch ([-\d.]+), yaw ([-\d.]+) % "
               r"mean per axis\); the 3 that move less: ([\d.]+) deg RMSE", (REPO / "docs" / "identification.md").read_text(),
               "docs/identification.md")
    doc_train = find(r"\| its training \| ([\d.]+) % over 32 moving axes", (REPO / "docs" / "identification.md").read_text(),
                     "docs/identification.md").group(1)
    verified = find(r"3-DoF runs held out \| ([\d.]+) % over the moving axes", (REPO / "docs" / "verified.md").read_text(),
                    "docs/verified.md").group(1)
    for doc in (readme.group(1), row.group(1), verified):
        figure_matches(doc, float(val.group(1)), MEAN_FIT_POINTS, "the split's mean fit [%]")
    for doc in (readme.group(2), row.group(5)):
        figure_matches(doc, float(val.group(4)), RMSE_DEG, "the split's RMSE of the axes that move less [deg]")
    for axis, doc in zip(("roll", "pitch", "yaw"), row.group(2, 3, 4)):
        figure_matches(doc, float(axes[axis]), AXIS_FIT_POINTS, f"the split's {axis} fit [%]")
    figure_matches(doc_train, float(train.group(1)), MEAN_FIT_POINTS, "the training windows' mean fit [%]")


@needs_shared
@needs_pil
def test_the_pil_table_is_what_compare_impl_pil_gives(tmp_path, capsys):
    """docs/embedded.md's per-log PIL table (cycles mean and max, worst ms and share of the period,
    flash and RAM) against `compare --kind closed-loop --impl pil --json` itself."""
    from quad3dof.cli import main

    rows = _table("embedded.md", "| log (below `data/`) | controller | cycles mean |")
    assert len(rows) == 15, rows
    assert main(["compare", "--manifest", str(MANIFEST), "--kind", "closed-loop", "--impl", "pil", "--json",
                 "--out", str(tmp_path / "c")]) == 0
    figures = json.loads(capsys.readouterr().out)["embedded"]
    by_log = {path.partition(": data/")[2]: f for path, f in figures.items()}
    assert set(by_log) == set(rows), (sorted(by_log), sorted(rows))
    for log, cells in rows.items():
        f = by_log[log]
        got = (round(f["cycles_per_step_mean"]), f["cycles_per_step_max"], f["step_ms_at_16mhz"], 100 * f["period_share"])
        for what, cell, value in zip(("cycles mean", "cycles max", "worst ms", "worst share [%]"), cells[1:5], got):
            figure_matches(_number(cell), value, CYCLES_REL * float(_number(cell)) + 0.01, f"{log}: {what}")
        if _exact_firmware():
            assert (int(_number(cells[5])), int(cells[6])) == (f["flash_bytes"], f["ram_bytes"]), log


def test_the_fault_matrix_tables_are_what_faults_writes(tmp_path):
    """docs/faults.md's two tables are the full matrix's faults.md, row for row (the verdicts,
    peaks and recovery times of every cell; the command is deterministic for a seed)."""
    from quad3dof.cli import main

    assert main(["faults", "--jobs", "2", "--out", str(tmp_path)]) == 0
    made = (tmp_path / "faults.md").read_text()
    doc = (REPO / "docs" / "faults.md").read_text()

    def tables(text: str) -> list[str]:
        """The tables' rows, in order; unlocked, a peak or a recovery time may move in its last
        digits, the verdicts may not."""
        rows = [line for line in text.splitlines() if line.startswith("| ") and line.split("|")[1].strip() != "fault"]
        return rows if LOCKED else [re.sub(r"\d+\.?\d*", "#", r) for r in rows]

    made_rows = tables(made)
    assert len(made_rows) > 40, made
    start = tables(doc).index(made_rows[0])
    assert tables(doc)[start:start + len(made_rows)] == made_rows


@needs_shared
def test_the_closed_loop_table_is_what_compare_gives(tmp_path, capsys):
    """docs/identification.md's closed-loop re-run table (RMSE from motors-on per log and axis)
    against `compare --kind closed-loop --json` on the shipped rig."""
    from quad3dof.cli import main

    assert main(["compare", "--manifest", str(MANIFEST), "--kind", "closed-loop", "--json",
                 "--out", str(tmp_path / "c")]) == 0
    runs = json.loads(capsys.readouterr().out)["closed_loop"]
    doc = {}
    for first, cells in _table("identification.md", "| log | roll | pitch | yaw | within 2.5 deg? why not |").items():
        # the first cell as the page prints it, less its outer backticks: "data_film_1` (3-DoF ...)",
        # "RCP `Roll/Scenario_I` (...)", "data_film_squre_15"
        doc[find(r"^(?:RCP `)?([A-Za-z0-9_/]+)", first, "docs/identification.md's closed-loop table").group(1)] = cells[:3]
    assert len(doc) == len(runs) == 23, (sorted(doc), len(runs))
    for run in runs:
        path = run["score"]["path"]
        name = path.rsplit("/", 1)[1].removesuffix(".mat")
        if "RCP/PID/" in path:
            name = f"{path.split('RCP/PID/', 1)[1].split('/', 1)[0]}/Scenario_I"
        assert name in doc, (name, sorted(doc))
        for axis, cell in zip(("roll", "pitch", "yaw"), doc[name]):
            got = run["score"]["rmse_deg"].get(axis)
            assert (cell == "") == (got is None), (name, axis, cell, got)
            if got is not None:
                figure_matches(cell, got, RMSE_DEG, f"{name} {axis} RMSE [deg]")


def _run_embedded(tmp_path, controller: str, impl: str) -> dict:
    from quad3dof.cli import main

    out = tmp_path / controller
    code = main(["run", "regulation", "--controller", controller, "--impl", impl, "--no-record", "--out", str(out)])
    run = json.loads((out / "regulation.json").read_text())
    assert code == (0 if run["status"] == "passed" else 1), (controller, code, run["status"])
    return run


@needs_pil
def test_the_pil_regulation_table_is_what_run_impl_pil_gives(tmp_path):
    """docs/embedded.md's per-controller PIL table against `run regulation --controller NAME
    --impl pil` (the JSON's `embedded` object)."""
    rows = _table("embedded.md", "| controller | cycles min | cycles mean | cycles max |")
    assert len(rows) == 8, rows
    for controller, cells in rows.items():
        e = _run_embedded(tmp_path, controller, "pil")["embedded"]
        got = (e["cycles_per_step_min"], round(e["cycles_per_step_mean"]), e["cycles_per_step_max"],
               e["step_ms_mean_at_16mhz"], e["step_ms_at_16mhz"], 100 * e["period_share"])
        for what, cell, value in zip(("cycles min", "cycles mean", "cycles max", "mean ms", "worst ms", "share [%]"),
                                     cells[:6], got):
            figure_matches(_number(cell), value, CYCLES_REL * float(_number(cell)) + 0.01, f"{controller}: {what}")
        if _exact_firmware():
            assert (int(_number(cells[6])), int(_number(cells[7]))) == (e["flash_bytes"], e["ram_bytes"]), controller


@pytest.mark.skipif(fil_missing() is not None, reason=fil_missing() or "")
def test_the_fil_regulation_table_is_what_run_impl_fil_gives(tmp_path):
    """docs/embedded.md's per-controller FIL table (verdict, overruns, the step's and the tick's
    awake cycles, the share of the period, flash and RAM) against `run regulation --impl fil`."""
    rows = _table("embedded.md", "| controller | verdict (pil) | overruns |")
    assert len(rows) == 8, rows
    for controller, cells in rows.items():
        run = _run_embedded(tmp_path, controller, "fil")
        e = run["embedded"]
        assert cells[0].split()[0] == run["status"] and int(cells[1]) == e["overruns"], (controller, run["status"])
        got = (round(e["cycles_per_step_mean"]), e["cycles_per_step_max"], round(e["cycles_per_tick_mean"]),
               e["cycles_per_tick_max"], 100 * e["period_share"])
        for what, cell, value in zip(("step mean", "step max", "awake mean", "awake max", "share [%]"), cells[2:7], got):
            figure_matches(_number(cell), value, CYCLES_REL * float(_number(cell)) + 0.05, f"{controller}: {what}")
        if _exact_firmware():
            assert (int(_number(cells[8])), int(_number(cells[9]))) == (e["flash_bytes"], e["ram_bytes"]), controller
