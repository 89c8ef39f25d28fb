"""The documented figures, re-measured by the commands that make them.

Under the lock (`requirements-lock.txt` installed, `support.LOCKED`) each figure must be what
the docs print, to the printed digit. On other versions (CI's unlocked install, a user's own
environment) each is held within the tolerance stated beside it: a fit is a nonconvex
optimisation whose result moves with the last bits of NumPy, SciPy and MuJoCo, so no rounding
argument bounds it; the tolerances are a few times the moves seen between releases.
"""

from __future__ import annotations

import json
import re

import pytest

from support import LOCK_MISMATCHES, LOCKED, REPO, SHARED, fil_missing, needs_pil, needs_shared

pytestmark = [needs_shared, pytest.mark.slow]

MANIFEST = SHARED / "rig-data" / "manifest.toml"
#: unlocked: percentage points on a mean fit, and on one axis's fit (the releases of NumPy and
#: SciPy before the lock moved the split's mean by 1.1 points, the training's by 1.8, an axis by 3.2)
MEAN_FIT_POINTS, AXIS_FIT_POINTS = 3.0, 8.0
#: unlocked: deg on an RMSE of a few deg (the same releases moved it by 0.06 deg)
RMSE_DEG = 0.3
#: unlocked: relative, on the emulated chip's cycle counts (they follow the float values the
#: twin feeds the chain: the same releases moved a maximum by 1.2 %)
CYCLES_REL = 0.05


def _close(doc: float, got: float, tol: float, what: str) -> None:
    """Equal to the printed digit under the lock, else within tol."""
    if LOCKED:
        digits = len(str(doc).split(".")[1]) if "." in str(doc) else 0
        assert round(got, digits) == doc, f"{what}: the docs say {doc}, the command gives {got:.{digits}f}"
    else:
        assert abs(got - doc) <= tol, (f"{what}: the docs say {doc}, the command gives {got} (unlocked: "
                                       f"{', '.join(LOCK_MISMATCHES[:4])}; tolerance {tol})")


def test_the_split_validation_figures_are_what_identify_prints(tmp_path, capsys):
    """README, docs/identification.md and docs/verified.md: the default open-loop identification
    of the shared manifest, its 3 held-out 3-DoF runs and its training windows."""
    from quad3dof.cli import main

    assert main(["identify", "--manifest", str(MANIFEST), "--kind", "open-loop", "--out", str(tmp_path / "fit.toml")]) == 0
    out = capsys.readouterr().out
    val = re.search(r"validation, axes moving >= 10 deg: mean fit ([-\d.]+) % over (\d+); the (\d+) that move less: "
                    r"mean RMSE ([\d.]+) deg", out)
    train = re.search(r"training, axes moving >= 10 deg: mean fit ([-\d.]+) % over (\d+)", out)
    axes = dict(re.findall(r"(roll|pitch|yaw) ([-\d.]+) %", out.split("validation 3dof:", 1)[1].splitlines()[0]))
    assert val and train and set(axes) == {"roll", "pitch", "yaw"}, out
    readme = (REPO / "README.md").read_text()
    ident = (REPO / "docs" / "identification.md").read_text()
    verified = (REPO / "docs" / "verified.md").read_text()
    doc_mean = float(re.search(r"\*\*([\d.]+) %\*\* over the 6 moving axes, ([\d.]+) deg RMSE", readme).group(1))
    doc_rmse = float(re.search(r"\*\*[\d.]+ %\*\* over the 6 moving axes, ([\d.]+) deg RMSE", readme).group(1))
    row = re.search(r"\*\*([\d.]+) %\*\* over the 6 moving axes \(roll ([-\d.]+), pitch ([-\d.]+), yaw ([-\d.]+) % "
                    r"mean per axis\); the 3 that move less: ([\d.]+) deg RMSE", ident)
    doc_train = float(re.search(r"\| its training \| ([\d.]+) % over 32 moving axes", ident).group(1))
    doc_verified = float(re.search(r"3-DoF runs held out \| ([\d.]+) % over the moving axes", verified).group(1))
    assert row, "docs/identification.md: no split row"
    assert int(val.group(2)) == 6 and int(val.group(3)) == 3 and int(train.group(2)) == 32, out
    for doc in (doc_mean, float(row.group(1)), doc_verified):
        _close(doc, float(val.group(1)), MEAN_FIT_POINTS, "the split's mean fit [%]")
    for doc in (doc_rmse, float(row.group(5))):
        _close(doc, float(val.group(4)), RMSE_DEG, "the split's RMSE of the axes that move less [deg]")
    for axis, doc in zip(("roll", "pitch", "yaw"), row.group(2, 3, 4)):
        _close(float(doc), float(axes[axis]), AXIS_FIT_POINTS, f"the split's {axis} fit [%]")
    _close(doc_train, float(train.group(1)), MEAN_FIT_POINTS, "the training windows' mean fit [%]")


def _pil_table() -> dict[str, list[str]]:
    """docs/embedded.md's PIL table: log (below data/) -> its cells."""
    text = (REPO / "docs" / "embedded.md").read_text()
    table = text.split("| log (below `data/`) | controller | cycles mean |", 1)[1].split("\n\n", 1)[0]
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[1:]
    return rows


@needs_pil
def test_the_pil_table_is_what_compare_impl_pil_gives(tmp_path, capsys):
    """docs/embedded.md's per-log PIL table (cycles mean and max, worst ms and share of the period,
    flash and RAM) against `compare --kind closed-loop --impl pil --json` itself."""
    from quad3dof.cli import main

    rows = _pil_table()
    assert len(rows) == 15, rows
    assert main(["compare", "--manifest", str(MANIFEST), "--kind", "closed-loop", "--impl", "pil", "--json",
                 "--out", str(tmp_path / "c")]) == 0
    figures = json.loads(capsys.readouterr().out)["embedded"]
    by_log = {path.split(": data/", 1)[1]: f for path, f in figures.items()}
    assert set(by_log) == set(rows), (sorted(by_log), sorted(rows))
    for log, cells in rows.items():
        f = by_log[log]
        mean, cmax = (float(c.replace(" ", "")) for c in cells[1:3])
        _close(mean, round(f["cycles_per_step_mean"]), CYCLES_REL * mean, f"{log}: cycles mean")
        _close(cmax, f["cycles_per_step_max"], CYCLES_REL * cmax, f"{log}: cycles max")
        _close(float(cells[3]), f["step_ms_at_16mhz"], CYCLES_REL * float(cells[3]) + 0.005, f"{log}: worst ms")
        share = float(cells[4].split("%")[0])
        _close(share, 100 * f["period_share"], CYCLES_REL * share + 0.05, f"{log}: worst share of the period [%]")
        # the firmware's size is avr-gcc's, not the Python packages': exact everywhere
        assert (int(cells[5].replace(" ", "")), int(cells[6])) == (f["flash_bytes"], f["ram_bytes"]), log


def test_the_fault_matrix_tables_are_what_faults_writes(tmp_path):
    """docs/faults.md's two tables are the full matrix's faults.md, row for row (the verdicts,
    peaks and recovery times of every cell; the command is deterministic for a seed)."""
    from quad3dof.cli import main

    assert main(["faults", "--jobs", "2", "--out", str(tmp_path)]) == 0
    doc = (REPO / "docs" / "faults.md").read_text()
    rows = [line for line in (tmp_path / "faults.md").read_text().splitlines() if line.startswith("| ")]
    assert len(rows) > 40, rows
    if not LOCKED:  # unlocked: a peak or a recovery time may move in its last digits; the verdicts may not
        rows = [re.sub(r"\d+\.?\d*", "#", r) for r in rows]
        doc = re.sub(r"\d+\.?\d*", "#", doc)
    assert [r for r in rows if r not in doc] == []


def test_the_closed_loop_table_is_what_compare_gives(tmp_path, capsys):
    """docs/identification.md's closed-loop re-run table (RMSE from motors-on per log and axis)
    against `compare --kind closed-loop --json` on the shipped rig."""
    from quad3dof.cli import main

    assert main(["compare", "--manifest", str(MANIFEST), "--kind", "closed-loop", "--json",
                 "--out", str(tmp_path / "c")]) == 0
    runs = json.loads(capsys.readouterr().out)["closed_loop"]
    text = (REPO / "docs" / "identification.md").read_text()
    table = text.split("| log | roll | pitch | yaw | within 2.5 deg? why not |", 1)[1].split("\n\n", 1)[0]
    doc = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        doc[re.search(r"`([^`]+)`", cells[0]).group(1)] = cells[1:4]
    assert len(doc) == len(runs) == 23
    for run in runs:
        path = run["score"]["path"]
        name = path.rsplit("/", 1)[1].removesuffix(".mat")
        if "RCP/PID" in path:
            name = f"{path.split('RCP/PID/', 1)[1].split('/', 1)[0]}/Scenario_I"
        cells = doc[name]
        for axis, cell in zip(("roll", "pitch", "yaw"), cells):
            got = run["score"]["rmse_deg"].get(axis)
            assert (cell == "") == (got is None), (name, axis, cell, got)
            if got is not None:
                _close(float(cell), got, RMSE_DEG, f"{name} {axis} RMSE [deg]")


def _table(page: str, head: str) -> dict[str, list[str]]:
    """A docs table whose header row starts with `head`: first cell -> the other cells."""
    text = (REPO / "docs" / page).read_text()
    table = text.split(head, 1)[1].split("\n\n", 1)[0]
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[1:]
    return rows


def _count(cell: str) -> float:
    return float(cell.split("%")[0].replace(" ", ""))


@needs_pil
def test_the_pil_regulation_table_is_what_run_impl_pil_gives(tmp_path):
    """docs/embedded.md's per-controller PIL table against `run regulation --controller NAME
    --impl pil` (the JSON's `embedded` object)."""
    from quad3dof.cli import main

    rows = _table("embedded.md", "| controller | cycles min | cycles mean | cycles max |")
    assert len(rows) == 8, rows
    for controller, cells in rows.items():
        out = tmp_path / controller
        main(["run", "regulation", "--controller", controller, "--impl", "pil", "--no-record", "--out", str(out)])
        e = json.loads((out / "regulation.json").read_text())["embedded"]
        got = (e["cycles_per_step_min"], e["cycles_per_step_mean"], e["cycles_per_step_max"], e["step_ms_mean_at_16mhz"],
               e["step_ms_at_16mhz"], 100 * e["period_share"])
        for what, doc, value in zip(("cycles min", "cycles mean", "cycles max", "mean ms", "worst ms", "share %"),
                                    cells[:6], got):
            _close(_count(doc), round(value) if "cycles" in what else value, CYCLES_REL * _count(doc) + 0.01,
                   f"{controller}: {what}")
        assert (_count(cells[6]), _count(cells[7])) == (e["flash_bytes"], e["ram_bytes"]), controller


@pytest.mark.skipif(fil_missing() is not None, reason=fil_missing() or "")
def test_the_fil_regulation_table_is_what_run_impl_fil_gives(tmp_path):
    """docs/embedded.md's per-controller FIL table (overruns, the step's and the tick's awake
    cycles, the share of the period, flash and RAM) against `run regulation --impl fil`."""
    from quad3dof.cli import main

    rows = _table("embedded.md", "| controller | verdict (pil) | overruns |")
    assert len(rows) == 8, rows
    for controller, cells in rows.items():
        out = tmp_path / controller
        main(["run", "regulation", "--controller", controller, "--impl", "fil", "--no-record", "--out", str(out)])
        run = json.loads((out / "regulation.json").read_text())
        e = run["embedded"]
        assert cells[0].split()[0] == run["status"] and int(cells[1]) == e["overruns"], (controller, run["status"])
        got = (e["cycles_per_step_mean"], e["cycles_per_step_max"], e["cycles_per_tick_mean"], e["cycles_per_tick_max"],
               100 * e["period_share"])
        for what, doc, value in zip(("step mean", "step max", "awake mean", "awake max", "share %"), cells[2:7], got):
            _close(_count(doc), round(value) if "%" not in what else value, CYCLES_REL * _count(doc) + 0.05,
                   f"{controller}: {what}")
        assert (_count(cells[8]), _count(cells[9])) == (e["flash_bytes"], e["ram_bytes"]), controller
