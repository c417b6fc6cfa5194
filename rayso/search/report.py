"""A finished search -> results/search/<name>/: trials.csv, metric_by_key.png, best.yaml.

trials.csv has one row per trial: every searched value, the metric, the resource values (tier1)
or the score parts (tier2) at the trial's last report, the games it trained, its wall time,
whether ASHA stopped it early and its status. The best trial is the best metric among trials that
trained their full budget (an early-stopped trial is judged on fewer games); its config is
printed as a profile block to paste into tune_configs/<stage>.yaml.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import yaml

from rayso.common.io import atomic_write, write_csv, write_text
from rayso.search.config import METRICS, SearchConfig, nest, sampled_value

TRIALS = "trials.csv"
FIGURE = "metric_by_key.png"
BEST = "best.yaml"


def trials_frame(search: SearchConfig, results) -> pd.DataFrame:
    """One row per trial of a Tune ``ResultGrid`` (or a list of ``Result``)."""
    budget = search.budget_games
    rows = []
    for r in results:
        m = dict(r.metrics or {})
        cfg = r.config or {}
        row: dict[str, Any] = {"trial": m.get("trial_id") or Path(str(r.path)).name}
        for d in search.dims:
            v = sampled_value(search, d.key, cfg.get(d.key))
            row[d.key] = json.dumps(v) if isinstance(v, (list, tuple)) else v
        for key in METRICS[search.settings.stage]:
            row[key] = m.get(key, float("nan"))
        games = int(m.get("games", 0) or 0)
        row.update(
            {
                "games_trained": games,
                "env_steps": int(m.get("env_steps", 0) or 0),
                "reports": int(m.get("training_iteration", 0) or 0),
                "wall_s": float(m.get("wall_s", float("nan"))),
                "stopped_early": bool(r.error is None and 0 < games < budget),
                "status": "error"
                if r.error is not None
                else ("done" if games >= budget else ("stopped" if games else "no report")),
            }
        )
        rows.append(row)
    frame = pd.DataFrame(rows)
    if len(frame):
        frame = frame.sort_values(
            search.settings.metric, ascending=search.settings.mode == "min", na_position="last", kind="stable"
        ).reset_index(drop=True)
    return frame


def best_row(search: SearchConfig, frame: pd.DataFrame) -> pd.Series | None:
    """The best metric among full-budget trials (else among all that reported)."""
    metric = search.settings.metric
    done = frame[(frame["status"] == "done") & frame[metric].notna()]
    pool = done if len(done) else frame[frame[metric].notna()]
    if not len(pool):
        return None
    idx = pool[metric].idxmin() if search.settings.mode == "min" else pool[metric].idxmax()
    return pool.loc[idx]


def best_profile(search: SearchConfig, row: pd.Series) -> str:
    """A YAML profile block: the fixed overrides and the best trial's searched values."""
    s = search.settings
    values = dict(s.overrides)
    for d in search.dims:
        v = row[d.key]
        if isinstance(v, np.bool_):
            v = bool(v)
        elif isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating,)):
            v = float(v)
        if isinstance(v, float):
            v = float(f"{v:.3g}")
        values[d.key] = sampled_value(search, d.key, v)
    parts = [f"{s.metric} {row[s.metric]:.2f}"]
    if s.stage == "tier1":
        parts.append("values " + " / ".join(f"{o} {row[f'value_{o}']:+.1f}" for o in ("vision", "comm", "both")))
    header = (
        f"# best of search `{search.name}` (trial {row['trial']}, {int(row['games_trained'])} games, "
        f"{row['wall_s']:.0f} s): {', '.join(parts)} on {s.eval_games} held-out games\n"
    )
    body = yaml.safe_dump({f"search_{search.name}": nest(values)}, sort_keys=False, default_flow_style=False)
    return header + body


def draw(search: SearchConfig, frame: pd.DataFrame, path: Path) -> Path:
    """The metric against each searched key; early-stopped trials hollow."""
    matplotlib.use("Agg")

    metric = search.settings.metric
    k = len(search.dims)
    cols = min(4, k)
    rows = math.ceil(k / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), squeeze=False)
    done = frame["status"] == "done"
    for ax, d in zip(axes.flat, search.dims):
        x = frame[d.key]
        numeric = d.kind in ("uniform", "loguniform") or pd.api.types.is_numeric_dtype(x)
        if numeric:
            xs = x.astype(float)
        else:
            cats = [json.dumps(list(v)) if isinstance(v, tuple) else str(v) for v in d.values]
            xs = x.astype(str).map({c: i for i, c in enumerate(cats)}).astype(float)
            xs = xs + np.random.default_rng(0).uniform(-0.08, 0.08, len(xs))
            ax.set_xticks(range(len(cats)), cats, fontsize=7)
        if frame[metric].notna().sum() == 0:
            ax.set_xlabel(d.key, fontsize=8)
            continue
        ax.scatter(xs[done], frame.loc[done, metric], color="C0", s=22, label="full budget")
        ax.scatter(xs[~done], frame.loc[~done, metric], facecolors="none", edgecolors="C3", s=22, label="stopped early")
        if numeric and d.log and (xs[frame[metric].notna()] > 0).all():
            ax.set_xscale("log")
        ax.set_xlabel(d.key, fontsize=8)
        ax.set_ylabel(metric, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[k:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"search `{search.name}`: {metric} ({search.settings.mode}) over {len(frame)} trials", fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)
    return path


def write_report(search: SearchConfig, results, out: Path | None = None) -> tuple[pd.DataFrame, str | None]:
    """trials.csv, the figure and best.yaml under ``out``; (frame, best profile block)."""
    out = Path(out or search.results_dir)
    frame = trials_frame(search, results)
    write_csv(out / TRIALS, frame)
    if len(frame):
        draw(search, frame, out / FIGURE)
    row = best_row(search, frame) if len(frame) else None
    block = best_profile(search, row) if row is not None else None
    if block:
        write_text(out / BEST, block)
    return frame, block
