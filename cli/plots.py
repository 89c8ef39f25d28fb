"""Box plots of a comparison as PNG (an entry-point module: only the CLI imports it)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def box_plot_png(scenario: str, rows: list) -> bytes:
    """PNG bytes of the roll/pitch RMSE per controller in one scenario (paper Fig. 15 style)."""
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
