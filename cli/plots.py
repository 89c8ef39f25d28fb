"""Plots as PNG (an entry-point module: only the CLI imports it): a comparison's box plots
(matplotlib) and a compare's per-log page (Pillow, which matplotlib brings).

A compare page is drawn with Pillow rather than matplotlib because it is made once per log
(41 logs of the shared rig data) and matplotlib takes about 0.2 s a page here, Pillow about
0.02 s.  It is drawn at SUPERSAMPLE times its size and box-reduced, so lines are smooth and
the bytes depend only on the data (no dates, no randomness).
"""

from __future__ import annotations

import io
import math
import struct
import zlib

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from quad3dof.cli.traces import AXIS_RGB, LOG_ROTOR_RGB, LOG_RGB, ROTOR_RGB, CompareTrace, band_rgb
from quad3dof.twin.model import AXES
from quad3dof.twin.units import DEG_PER_RAD

#: a compare page's size (width, height) [px]
PAGE_SIZE = (1100, 1000)
#: drawn at this many times the size, then box-reduced (anti-aliasing)
SUPERSAMPLE = 2
#: page layout [px at 1x]: margins, the title's height, each panel's caption and plot height
_LEFT, _RIGHT, _TOP, _BOTTOM = 80, 20, 62, 50
_CAPTION, _PANEL = 30, 146
_WHITE, _FRAME, _GRID, _TEXT, _MUTED = (255, 255, 255), (90, 90, 90), (226, 226, 226), (25, 25, 25), (120, 120, 120)
#: rotor lines from wide to thin, so that equal commands show as nested stripes [px]
_ROTOR_WIDTHS = (2.6, 2.0, 1.5, 1.0)
#: smallest span of a panel's y axis, so that a flat series is not blown up to noise [deg], [rpm]
_MIN_SPAN_DEG, _MIN_SPAN_RPM = 0.5, 20.0


def box_plot_png(scenario: str, rows: list) -> bytes:
    """PNG bytes of the roll/pitch RMSE per controller in one scenario (paper Fig. 15 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_c: dict[str, list[float]] = {}
    for r in rows:
        if r.scenario == scenario:
            by_c.setdefault(r.controller, []).append(r.rmse_roll_pitch_deg)
    order = sorted(by_c, key=lambda c: sorted(by_c[c])[len(by_c[c]) // 2])
    fig, ax = plt.subplots(figsize=(8, 4), dpi=100)
    ax.boxplot([by_c[c] for c in order], tick_labels=order, showmeans=True)
    ax.set_ylabel("RMSE, mean of roll and pitch [deg]")
    ax.set_title(f"{scenario}: {len(next(iter(by_c.values())))} Monte Carlo samples per controller")
    ax.grid(axis="y", alpha=0.3)
    plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def nice_ticks(lo: float, hi: float, target: int = 5) -> list[float]:
    """Round tick values (1, 2 or 5 times a power of ten apart) inside [lo, hi], about `target` of them."""
    span = hi - lo
    if not (math.isfinite(span) and span > 0):
        return [lo]
    raw = span / max(target - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1.0, 2.0, 5.0, 10.0)), key=lambda st: abs(span / st - (target - 1)))
    first = math.ceil(lo / step - 1e-9)
    return [round(k * step, 12) for k in range(first, int(math.floor(hi / step + 1e-9)) + 1)]


def _label(v: float) -> str:
    return f"{v:.6g}" if abs(v) >= 1e-9 else "0"


class _Page:
    """A supersampled canvas with 1x coordinates: lines are drawn at SUPERSAMPLE times the size,
    text (anti-aliased by FreeType already) at 1x on the reduced image."""

    def __init__(self, size: tuple[int, int] = PAGE_SIZE) -> None:
        w, h = size
        self.img = Image.new("RGB", (w * SUPERSAMPLE, h * SUPERSAMPLE), _WHITE)
        self.draw = ImageDraw.Draw(self.img)
        self.fonts = {size: ImageFont.load_default(size=size) for size in (12, 13, 15, 17)}
        self.texts: list[tuple[tuple[float, float], str, int, tuple[int, int, int], str]] = []

    def text(self, xy: tuple[float, float], text: str, size: int = 13, fill=_TEXT, anchor: str = "la") -> float:
        """Draw text (on the reduced page); returns its width [px at 1x]."""
        self.texts.append((xy, text, size, fill, anchor))
        return float(self.fonts[size].getlength(text))

    def line(self, xs: np.ndarray, ys: np.ndarray, fill, width: float) -> None:
        """A polyline in page coordinates (x increasing), broken where a value is not finite."""
        ok = np.isfinite(xs) & np.isfinite(ys)
        w = max(1, round(width * SUPERSAMPLE))
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            pts = _envelope(xs[a:b] * SUPERSAMPLE, ys[a:b] * SUPERSAMPLE)
            if len(pts) == 1:
                pts = np.concatenate([pts, pts])
            self.draw.line(pts.ravel().tolist(), fill=fill, width=w)

    def fill_between(self, xs: np.ndarray, lo: np.ndarray, hi: np.ndarray, fill) -> None:
        """The area between two curves in page coordinates (x increasing), broken where either is not
        finite."""
        ok = np.isfinite(xs) & np.isfinite(lo) & np.isfinite(hi)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a < 2:
                continue
            x = xs[a:b] * SUPERSAMPLE
            upper = np.stack([x, hi[a:b] * SUPERSAMPLE], 1)
            lower = np.stack([x[::-1], lo[a:b][::-1] * SUPERSAMPLE], 1)
            pts = np.concatenate([upper, lower])
            self.draw.polygon(pts.ravel().tolist(), fill=fill)

    def rect(self, box: tuple[float, float, float, float], outline, width: float = 1.0, fill=None) -> None:
        self.draw.rectangle(tuple(v * SUPERSAMPLE for v in box), outline=outline, width=round(width * SUPERSAMPLE),
                            fill=fill)

    def png(self) -> bytes:
        page = self.img.reduce(SUPERSAMPLE)
        draw = ImageDraw.Draw(page)
        for xy, text, size, fill, anchor in self.texts:
            draw.text(xy, text, font=self.fonts[size], fill=fill, anchor=anchor)
        return png_bytes(np.asarray(page))


def _envelope(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The points (k, 2) of a polyline (x increasing) that draw the same as all of them: where
    there are more points than pixel columns, each column's first, lowest, highest and last."""
    if len(xs) <= 2 * (xs[-1] - xs[0] + 1):
        return np.stack([xs, ys], axis=1)
    col = np.floor(xs - xs[0]).astype(np.int64)
    starts = np.flatnonzero(np.diff(col, prepend=-1))
    counts = np.diff(starts, append=len(xs))
    keep = (ys == np.repeat(np.minimum.reduceat(ys, starts), counts)) | \
        (ys == np.repeat(np.maximum.reduceat(ys, starts), counts))
    keep[starts] = True
    keep[starts + counts - 1] = True
    return np.stack([xs[keep], ys[keep]], axis=1)


def png_bytes(rgb: np.ndarray, level: int = 3) -> bytes:
    """An 8-bit RGB image (h, w, 3) as PNG bytes: no row filter (a plot is mostly flat colour,
    which deflates as well unfiltered, in half the time of Pillow's adaptive filters), no
    ancillary chunks, so equal pixels give equal bytes."""
    h, w, _ = rgb.shape
    rows = np.empty((h, 1 + 3 * w), dtype=np.uint8)
    rows[:, 0] = 0  # filter type None
    rows[:, 1:] = np.ascontiguousarray(rgb, dtype=np.uint8).reshape(h, 3 * w)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8 bits, RGB, deflate, no filter method, no interlace
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows.tobytes(), level))
            + chunk(b"IEND", b""))


def _panel(page: _Page, top: float, caption: str, legend: list[tuple[tuple[int, int, int], str]],
           t_s: np.ndarray, series: list[tuple[np.ndarray, tuple[int, int, int], float]], min_span: float,
           x_labels: bool, motors_on_s: float | None, empty: str = "", motors_label: bool = False,
           band: tuple[np.ndarray, np.ndarray, tuple[int, int, int]] | None = None) -> None:
    """One panel: its caption and legend above, the frame, grid and tick labels, the series (and a
    band (low, high, colour) shaded under them)."""
    w = PAGE_SIZE[0]
    x0, x1, y0, y1 = _LEFT, w - _RIGHT, top + _CAPTION, top + _CAPTION + _PANEL
    page.text((x0, top + _CAPTION - 6), caption, size=15, anchor="ld")
    x = float(w - _RIGHT)
    for rgb, name in reversed(legend):  # right-aligned: a short line of the series' colour, then its name
        x -= page.text((x, top + _CAPTION - 6), name, size=13, anchor="rd") + 6
        page.line(np.array([x - 22.0, x]), np.array([top + _CAPTION - 12.0] * 2), rgb, 3.0)
        x -= 36
    t_lo, t_hi = float(t_s[0]), float(t_s[-1]) if t_s[-1] > t_s[0] else float(t_s[0]) + 1.0
    shown = [s[0] for s in series] + ([band[0], band[1]] if band is not None else [])
    vals = np.concatenate([v[np.isfinite(v)] for v in shown]) if shown else np.zeros(0)
    lo, hi = (float(vals.min()), float(vals.max())) if len(vals) else (-1.0, 1.0)
    if hi - lo < min_span:
        mid = 0.5 * (hi + lo)
        lo, hi = mid - 0.5 * min_span, mid + 0.5 * min_span
    pad = 0.06 * (hi - lo)
    lo, hi = lo - pad, hi + pad

    def px(t):
        return x0 + (np.asarray(t, dtype=float) - t_lo) / (t_hi - t_lo) * (x1 - x0)

    def py(v):
        return y1 - (np.asarray(v, dtype=float) - lo) / (hi - lo) * (y1 - y0)

    for v in nice_ticks(lo, hi, 5) if not empty else ():
        yy = float(py(v))
        page.line(np.array([x0, x1], dtype=float), np.array([yy, yy]), _GRID, 1.0)
        page.text((x0 - 6, yy), _label(v), size=12, fill=_MUTED, anchor="rm")
    for v in nice_ticks(t_lo, t_hi, 9):
        xx = float(px(v))
        page.line(np.array([xx, xx]), np.array([y0, y1], dtype=float), _GRID, 1.0)
        if x_labels:
            page.text((xx, y1 + 6), _label(v), size=12, fill=_MUTED, anchor="ma")
    if motors_on_s is not None and t_lo <= motors_on_s <= t_hi:
        xx = float(px(motors_on_s))
        page.line(np.array([xx, xx]), np.array([y0, y1], dtype=float), _MUTED, 1.5)
        if motors_label:
            page.text((xx + 4, y1 - 3), "motors on", size=12, fill=_MUTED, anchor="ld")
    if empty:
        page.text((0.5 * (x0 + x1), 0.5 * (y0 + y1)), empty, size=15, fill=_MUTED, anchor="mm")
    if band is not None:
        page.fill_between(px(t_s), py(band[0]), py(band[1]), band[2])
    for values, rgb, width in series:
        page.line(px(t_s), py(values), rgb, width)
    page.rect((x0, y0, x1, y1), _FRAME)


def compare_png(tr: CompareTrace) -> bytes:
    """One log's compare page as PNG bytes (PAGE_SIZE): each axis's angle (the log in black, the
    model in the axis's colour; a locked axis says so), the model-minus-log error, the rotor
    commands."""
    page = _Page()
    which = tr.model
    scores = ", ".join(f"{a} fit {tr.fit_percent[a]:.1f} % / RMSE {tr.rmse_deg[a]:.2f} deg"
                       for a in AXES if a in tr.fit_percent and a in tr.rmse_deg)
    page.text((_LEFT, 10), tr.title, size=17)
    status = f" ({tr.status})" if tr.status else ""
    page.text((_LEFT, 34), f"{tr.kind} on the {which}{status}: {scores or 'not scored'}", size=13, fill=_MUTED)
    top = _TOP
    for j, axis in enumerate(AXES):
        if axis in tr.free:
            series = [(tr.log_rad[:, j] * DEG_PER_RAD, LOG_RGB, 3.0),
                      (tr.model_rad[:, j] * DEG_PER_RAD, AXIS_RGB[axis], 1.6)]
            keys = [(LOG_RGB, "log"), (AXIS_RGB[axis], which)]
            band = None
            if tr.band_low_rad is not None and tr.band_high_rad is not None:
                tint = band_rgb(AXIS_RGB[axis])
                band = (tr.band_low_rad[:, j] * DEG_PER_RAD, tr.band_high_rad[:, j] * DEG_PER_RAD, tint)
                keys.append((tint, "90 % band"))
            _panel(page, top, f"{axis} [deg]", keys, tr.t_s, series,
                   _MIN_SPAN_DEG, False, tr.motors_on_s, motors_label=axis == tr.free[0], band=band)
        else:
            _panel(page, top, f"{axis} [deg]", [], tr.t_s, [], _MIN_SPAN_DEG, False, None,
                   empty=f"{axis} is locked on this log")
        top += _CAPTION + _PANEL
    err = [(tr.error_rad[:, j] * DEG_PER_RAD, AXIS_RGB[a], 1.6) for j, a in enumerate(AXES) if a in tr.free]
    _panel(page, top, f"{which} - log [deg]", [(AXIS_RGB[a], a) for a in AXES if a in tr.free], tr.t_s, err,
           _MIN_SPAN_DEG, False, tr.motors_on_s)
    top += _CAPTION + _PANEL
    rotors: list[tuple[np.ndarray, tuple[int, int, int], float]] = []
    legend: list[tuple[tuple[int, int, int], str]] = []
    if tr.model_rotor_rpm is None:
        caption = "rotor commands [rpm]: the log's, replayed"
        if tr.log_rotor_rpm is not None:
            rotors = [(tr.log_rotor_rpm[:, i], ROTOR_RGB[i], _ROTOR_WIDTHS[i]) for i in range(4)]
            legend = [(ROTOR_RGB[i], f"rotor {i + 1}") for i in range(4)]
    else:
        caption = f"rotor commands [rpm]: {which}'s" + (", log's in grey" if tr.log_rotor_rpm is not None
                                                         else " (the log has none)")
        if tr.log_rotor_rpm is not None:
            rotors = [(tr.log_rotor_rpm[:, i], LOG_ROTOR_RGB[i], 1.0) for i in range(4)]  # thin: a log is noisy
        rotors += [(tr.model_rotor_rpm[:, i], ROTOR_RGB[i], _ROTOR_WIDTHS[i]) for i in range(4)]
        legend = [(ROTOR_RGB[i], f"rotor {i + 1}") for i in range(4)]
    _panel(page, top, caption, legend, tr.t_s, rotors, _MIN_SPAN_RPM, True, tr.motors_on_s,
           empty="" if rotors else "no rotor commands")
    span = "the window's start" if tr.kind == "open loop" else "the log's first row"
    page.text((0.5 * (_LEFT + PAGE_SIZE[0] - _RIGHT), PAGE_SIZE[1] - 8),
              f"time from {span} [s] (t = {tr.start_s:g} s in the log)", size=13, anchor="md")
    return page.png()


#: the fault matrix's cell colours by verdict (RGB): held green, degraded amber, lost red, no effect grey
VERDICT_RGB = {"held": (120, 190, 120), "degraded": (240, 190, 90), "lost": (215, 80, 70), "no-effect": (170, 170, 170)}
#: a held or degraded cell fades toward white as its peak error falls below this [deg]
_FULL_SHADE_DEG = 10.0


def fault_matrix_png(rows: list[dict]) -> bytes:
    """The fault matrix as a heat map (PNG bytes): a row per fault and severity, a column per
    controller, each cell coloured by its verdict (a held or degraded cell the paler the smaller
    its peak error) and labelled as faults.md labels it."""
    from quad3dof.scenarios.faultmatrix import cell_text  # the matrix's own cell label

    ctl = list(dict.fromkeys(r["controller"] for r in rows))
    keys = list(dict.fromkeys((r["kind"], r["level"]) for r in rows))
    by = {(r["controller"], r["kind"], r["level"]): r for r in rows}
    label_w, cell_w, row_h, top, legend_h = 250, 118, 22, 58, 46
    size = (label_w + cell_w * len(ctl) + 20, top + row_h * len(keys) + legend_h)
    page = _Page(size)
    page.text((12, 12), "Fault matrix: verdict per fault, severity and controller (peak error [deg] / recovery [s], "
              "L: lost, seconds after the fault start)", size=15)
    for j, c in enumerate(ctl):
        page.text((label_w + (j + 0.5) * cell_w, top - 8), c, size=13, anchor="md")
    for i, (kind, level) in enumerate(keys):
        y = top + i * row_h
        page.text((label_w - 8, y + row_h / 2), "no fault" if kind == "none" else f"{kind} {level}", size=12,
                  anchor="rm")
        for j, c in enumerate(ctl):
            r = by.get((c, kind, level))
            box = (label_w + j * cell_w, y, label_w + (j + 1) * cell_w, y + row_h)
            if r is None:
                page.rect(box, _GRID)
                continue
            rgb: tuple[int, ...] = VERDICT_RGB[r["verdict"]]
            if r["verdict"] in ("held", "degraded") and r["peak_deg"] is not None:
                pale = 0.65 * (1.0 - min(r["peak_deg"], _FULL_SHADE_DEG) / _FULL_SHADE_DEG)
                rgb = tuple(int(round(v + (255 - v) * pale)) for v in rgb)
            page.rect(box, _WHITE, 1.0, fill=rgb)
            page.text(((box[0] + box[2]) / 2, y + row_h / 2), cell_text(r).replace("**", ""), size=12, anchor="mm")
    y = size[1] - legend_h + 16
    x = float(label_w)
    for verdict, rgb in VERDICT_RGB.items():
        page.rect((x, y, x + 16, y + 14), _FRAME, 1.0, fill=rgb)
        x += 22 + page.text((x + 22, y + 7), verdict, size=13, anchor="lm") + 18
    page.text((x + 10, y + 7), "(held and degraded paler for smaller peak errors)", size=12, fill=_MUTED, anchor="lm")
    return page.png()
