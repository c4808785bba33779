"""Report pictures of runs: what the paper's Figs. 3–5 show, plus K̂(t).

One column per run (one run, or two side by side): path against reference,
position errors, wheel torques, sliding variables, switching gains.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from host.runlog import read_steps


def draw_report(run_dirs: Sequence[str | Path], out_png: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [(Path(d), read_steps(d)) for d in run_dirs]
    fig, axes = plt.subplots(5, len(runs), figsize=(6.5 * len(runs), 17), squeeze=False)
    for col, (folder, c) in enumerate(runs):
        title = _title(folder)
        t = c["t_s"]
        has_truth = not np.all(np.isnan(c["x_true_m"]))
        x = c["x_true_m"] if has_truth else c["x_est_m"]
        y = c["y_true_m"] if has_truth else c["y_est_m"]
        ax = axes[0, col]
        ax.plot(c["x_ref_m"], c["y_ref_m"], "k--", lw=1, label="reference")
        ax.plot(x, y, "C0", lw=1.2, label="robot (true)" if has_truth else "robot (estimate)")
        ax.plot(x[:1], y[:1], "C0o")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{title}\n(a) path")
        ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]"), ax.legend(loc="upper right", fontsize=8)
        held = c["moving"] == 0 if "moving" in c else np.zeros_like(t, dtype=bool)
        for row in range(1, 5):  # grey where the motors were held (tracking or link lost, not armed)
            axes[row, col].fill_between(t, 0, 1, where=held, transform=axes[row, col].get_xaxis_transform(),
                                        color="0.88", lw=0, label="_held")
        ax = axes[1, col]
        ax.plot(t, c["x_ref_m"] - x, label="e_x")
        ax.plot(t, c["y_ref_m"] - y, label="e_y")
        ax.set_title("(b) position errors (grey: motion held)"), ax.set_ylabel("m"), ax.legend(fontsize=8)
        ax.set_yscale("symlog", linthresh=1e-3)
        ax = axes[2, col]
        ax.plot(t, c["tau_r_nm"], lw=0.6, label="τ_r")
        ax.plot(t, c["tau_l_nm"], lw=0.6, label="τ_l")
        ax.set_title("(c) wheel torques (applied)"), ax.set_ylabel("N·m"), ax.legend(fontsize=8)
        ax = axes[3, col]
        for i in (1, 2, 3):
            if not np.all(np.isnan(c[f"s_{i}"])):
                ax.plot(t, c[f"s_{i}"], lw=0.6, label=f"s_{i}")
        ax.set_title("(d) sliding variables (Fig. 5)"), ax.set_yscale("symlog", linthresh=1e-2)
        ax.legend(fontsize=8)
        ax = axes[4, col]
        for i in (1, 2, 3):
            if not np.all(np.isnan(c[f"k_hat_{i}"])):
                ax.plot(t, c[f"k_hat_{i}"], lw=0.8, label=f"K̂_{i}")
        ax.set_title("(e) switching gains K̂(t)"), ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out_png)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def _title(folder: Path) -> str:
    try:
        s = json.loads((folder / "summary.json").read_text())
        return (f"{s.get('controller')} on {s.get('scenario')} ({s.get('feedback', '')}): "
                f"RMS {1000 * s.get('rms_position_error_m', float('nan')):.2f} mm, "
                f"chatter {s.get('chattering_nm_per_s', float('nan')):.3g} N·m/s")
    except (OSError, ValueError):
        return folder.name
