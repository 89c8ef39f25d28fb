"""Manifests: TOML files of `[[log]]` descriptions, in the schema of rig-data/manifest.toml.

Each entry names a `file` relative to the manifest, its `free` axes, an optional
`window_s = [t0, t1]`, and for .mat files the layout tables ([log.angles], [log.rates],
[log.omega], ...).  CSV files need only `file` (and optionally `free`, `window_s`).
"""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Sequence
from pathlib import Path

from quad3dof.identification import logs
from quad3dof.core import tomlfile
from quad3dof.core.errors import InputError, UnknownKey
from quad3dof.twin.model import AXES

ENTRY_KEYS = {"file", "origin", "kind", "experiment", "free", "sample_time_s", "time_scale_note",
              "effective_sample_time_s", "motors_on_s", "drop_leading_invalid", "leading_invalid_rows", "notes",
              "angles", "rates", "omega", "reference", "controller", "disturbance", "window_s"}
KINDS = ("open-loop", "closed-loop")


def load(path: Path | str) -> list[dict]:
    """The `[[log]]` entries of a manifest, validated at the top level."""
    path = Path(path)
    doc = tomlfile.read(path, "manifest TOML file")
    entries = doc.get("log")
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{path}: log", "one or more [[log]] tables", "none")
    for i, e in enumerate(entries):
        where = f"{path}: log[{i}]"
        if not isinstance(e, dict):
            raise InputError(where, "a [[log]] table", e)
        unknown = sorted(set(e) - ENTRY_KEYS)
        if unknown:
            raise UnknownKey(f"{where}.{unknown[0]}", unknown[0], ENTRY_KEYS)
        if not isinstance(e.get("file"), str):
            raise InputError(f"{where}.file", "a file path relative to the manifest", e.get("file"))
        if "kind" in e and e["kind"] not in KINDS:
            raise InputError(f"{where}.kind", f"one of {', '.join(KINDS)}", e["kind"])
    return entries


def select(entries: list[dict], kind: str | None = None, pattern: str | None = None) -> list[dict]:
    """Entries of a kind and/or whose file matches a glob pattern."""
    out = [e for e in entries if (kind is None or e.get("kind") == kind)
           and (pattern is None or fnmatch.fnmatch(e["file"], pattern))]
    return out


def read_entry(entry: dict, base_dir: Path, where: str) -> logs.Log:
    """Read one entry (.mat through its layout, .csv through the schema)."""
    file = Path(base_dir) / entry["file"]
    if file.suffix.lower() == ".csv":
        free = entry.get("free", list(AXES))
        if not isinstance(free, list) or not free or any(a not in AXES for a in free):
            raise InputError(f"{where}: free", "a list of axes from roll, pitch, yaw", free)
        log = logs.read_csv(file, tuple(a for a in AXES if a in free))
    else:
        log = logs.read_mat(entry, base_dir, where)
    if "window_s" in entry:  # named by the manifest entry (a CSV log's own source is the CSV file)
        log = dataclasses.replace(log, window=logs._window_rows(log.t_s, entry["window_s"], where))
    return log


def read_all(path: Path | str, kind: str | None = None, pattern: str | None = None) -> list[logs.Log]:
    """Read the selected entries of a manifest."""
    path = Path(path)
    entries = load(path)
    chosen = select(entries, kind, pattern)
    if not chosen:
        what = " and ".join(t for t in ((f"kind {kind}" if kind else ""), (f"a file matching {pattern!r}" if pattern
                                                                            else "")) if t) or "any"
        raise InputError(f"{path}", f"[[log]] entries of {what}", "none")
    return [read_entry(e, path.parent, f"{path}: {e['file']}") for e in chosen]


def read_described(path: Path | str, files: Sequence[Path | str]) -> list[logs.Log]:
    """Read .mat files through their entries in a manifest (each must be described there)."""
    path = Path(path)
    entries = load(path)
    by_file = {(path.parent / e["file"]).resolve(): e for e in entries}
    out = []
    for f in files:
        entry = by_file.get(Path(f).resolve())
        if entry is None:
            raise InputError(str(f), f"a .mat log described by a [[log]] entry of {path}", "no entry names it")
        out.append(read_entry(entry, path.parent, f"{path}: {entry['file']}"))
    return out


def convert_all(path: Path | str) -> tuple[list[tuple[Path, str]], list[str]]:
    """Every described log that has rotor commands as CSV text, read (and validated) before
    any is written: ([(relative .csv path, text)], [files skipped without rotor commands])."""
    path = Path(path)
    texts, skipped = [], []
    for e in load(path):
        log = read_entry(e, path.parent, f"{path}: {e['file']}")
        if log.omega_rpm is None:
            skipped.append(e["file"])
            continue
        texts.append((Path(e["file"]).with_suffix(".csv"), log.to_csv_text()))
    return texts, skipped
