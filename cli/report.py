"""The identification report: one self-contained HTML page a person opens in a browser (an
entry-point module: matplotlib draws the plots, embedded as PNG).

It shows the fit per family (training and validation), the identified terms with their units,
and for every window the log's angles against the twin's replay, training and validation
apart."""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quad3dof.identification import fit, replay, rigfile, scores  # noqa: E402
from quad3dof.identification.windows import Window  # noqa: E402
from quad3dof.core import outputs  # noqa: E402
from quad3dof.twin.variants import AXES  # noqa: E402

AXIS_COLOURS = {"roll": "#d62728", "pitch": "#2ca02c", "yaw": "#1f77b4"}
STYLE = """body{font-family:sans-serif;margin:2em;max-width:1200px}table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}th{background:#eee}td.l{text-align:left}
.grid{display:flex;flex-wrap:wrap;gap:10px}.grid figure{margin:0;width:560px}figcaption{font-size:13px}"""


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _window_plot(w: Window, predicted: np.ndarray, fit_percent: dict[str, float]) -> str:
    """One panel per free axis, each on its own scale: the log black, the twin in the axis's colour."""
    free = [j for j, a in enumerate(AXES) if a in w.log.free]
    fig, axes = plt.subplots(len(free), 1, figsize=(5.6, 1.2 + 1.5 * len(free)), sharex=True, squeeze=False)
    t = w.log.t_s[w.start:w.stop] - w.log.t_s[w.start]
    for ax, j in zip(axes[:, 0], free):
        axis = AXES[j]
        ax.plot(t, np.degrees(w.log.attitude[w.start:w.stop, j]), color="black", lw=2.2, label="log")
        fit_pc = fit_percent.get(axis, math.nan)
        ax.plot(t, np.degrees(predicted[:, j]), color=AXIS_COLOURS[axis], lw=1.6,
                label=f"twin ({fit_pc:.0f} %)" if math.isfinite(fit_pc) else "twin (no fit: the log is flat)")
        ax.set_ylabel(f"{axis} [deg]", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=9, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
        ax.tick_params(labelsize=9)
    axes[-1, 0].set_xlabel("time from the window's start [s]", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def _family_table(title: str, fams: dict[str, dict[str, float]]) -> str:
    rows = "".join(f"<tr><td class='l'>{html.escape(f)}</td>" + "".join(
        f"<td>{fams[f][a]:.1f}</td>" if a in fams[f] and math.isfinite(fams[f][a]) else
        "<td title='a window fit that is not finite: a flat log or a failed replay'>n/a</td>" if a in fams[f] else
        "<td></td>" for a in AXES)
        + "</tr>" for f in fams)
    return (f"<h3>{html.escape(title)}</h3><table><tr><th>family</th>" + "".join(f"<th>{a} [%]</th>" for a in AXES)
            + f"</tr>{rows}</table>")


def write(path, result: fit.Identification, skipped: Sequence[tuple[str, str]], title: str) -> None:
    """Write the report of an identification (atomically)."""
    pred_t = replay.simulate(result.train, [result.parameters], result.timestep_s)[0]
    pred_v = replay.simulate(result.validate, [result.parameters], result.timestep_s)[0] if result.validate else []
    share = "prior share" if result.method == "twin" else "prior share (no prior: NLS)"
    terms = "".join(f"<tr><td class='l'>{e.name}</td><td>{e.value:.6g}</td><td>[{e.low:.4g}, {e.high:.4g}]</td>"
                    f"<td class='l'>{e.unit}</td><td>{e.prior_share:.2f}</td>"
                    f"<td class='l'>{html.escape(e.reason)}</td></tr>" for e in result.estimates)
    g = rigfile.gamma_of(result).as_dict()
    gamma_row = "".join(f"<td>{v:.5g}</td>" for v in g.values())
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>",
             f"<p>Method {result.method}: {len(result.train)} training and {len(result.validate)} validation windows; "
             f"{result.nfev} evaluations in {result.elapsed_s:.1f} s ("
             + ", ".join(f"{k} {v:.1f} s" for k, v in result.stage_s.items())
             + f"); weighted cost {result.cost:.5g}; physics step {result.timestep_s * 1000:g} ms. NRMSE fit = "
             "100 (1 - |y - y_hat| / |y - mean(y)|) per free axis, each window replayed whole from its start.</p>",
             "<p>Starts: " + "; ".join(f"{html.escape(st.origin)}: cost {st.cost0:.4g} -> {st.cost:.4g}"
                                       for st in result.starts) + "</p>",
             _family_table("Training fit per family (mean NRMSE fit)", scores.family_means(result.train,
                                                                                               result.scores_train))]
    if result.validate:
        parts.append(_family_table("Validation: windows the fit did not see",
                                   scores.family_means(result.validate, result.scores_validate)))
    parts.append("<p>By the reference fit's rule (an axis is scored by its fit when its logged angle moves "
                 f"{scores.MOVING_DEG:g} deg or more in the window, by RMSE otherwise): training, "
                 f"{html.escape(scores.moving_score(result.scores_train).text())}"
                 + (f"; validation, {html.escape(scores.moving_score(result.scores_validate).text())}"
                    if result.validate else "") + ".</p>")
    parts.append("<h3>Identified terms</h3><table><tr><th>term</th><th>value</th><th>95 % interval</th><th>unit</th>"
                 f"<th>{share}</th><th>held by its prior because</th></tr>{terms}</table>")
    parts.append("<h3>Gamma of the identified twin (its reduced model; gains --gammas FILE)</h3><table><tr>"
                 + "".join(f"<th>{k}</th>" for k in g) + f"</tr><tr>{gamma_row}</tr></table>")
    for label, ws, preds, scored in (("Training windows", result.train, pred_t, result.scores_train),
                                     ("Validation windows", result.validate, pred_v, result.scores_validate)):
        if not ws:
            continue
        figs = "".join(
            f"<figure><img alt='{html.escape(w.log.source)}' src='{_window_plot(w, q, s.fit_percent)}'>"
            f"<figcaption>{html.escape(w.log.source.split(': ')[-1])} ({w.family}, ended by {w.ended_by})"
            f"</figcaption></figure>" for w, q, s in zip(ws, preds, scored))
        parts.append(f"<h2>{label}: the log (black) against the twin's replay</h2><div class='grid'>{figs}</div>")
    if skipped:
        parts.append("<h3>Logs left out</h3><ul>" + "".join(
            f"<li>{html.escape(p)}: {html.escape(w)}</li>" for p, w in skipped) + "</ul>")
    parts.append("</body></html>\n")
    outputs.write_text(path, "".join(parts))
