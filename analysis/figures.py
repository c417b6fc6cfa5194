"""CSV -> figures: the entry point of ``rayso figures --results DIR``.

Load (``load_results``: every CSV present, columns checked) -> process and plot (one module per
figure family: ``fig_managers`` for Figs 3-4, ``fig_sweeps`` for Figs 5-8) -> save
(``save_figure``: PNG and PDF, each written atomically). Whatever the CSVs allow is drawn; a
figure whose data is absent is skipped, a CSV with a missing column is an error naming both.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from analysis import across, fig_managers, fig_sweeps  # noqa: E402
from analysis import draws as draws_mod  # noqa: E402
from rayso.common import schema  # noqa: E402
from rayso.common.io import atomic_write, csv_file  # noqa: E402
from rayso.common.schema import GAME_COLUMNS, OPTIONS, STEP_COLUMNS, SUMMARY_COLUMNS, UNIT_COLUMNS  # noqa: E402
from rayso.heuristics import settings  # noqa: E402

# results/<profile>/option_by_step.csv: per sweep trial, manager and step, how many evaluation
# games chose each option. The trial keys are those of summary.csv.
OPTION_BY_STEP_COLUMNS = (*SUMMARY_COLUMNS[: SUMMARY_COLUMNS.index("manager") + 1], "t", "option", "count")
TABLES = {
    "games": ("games.csv", GAME_COLUMNS),
    "steps": ("steps.csv", STEP_COLUMNS),
    "summary": ("summary.csv", SUMMARY_COLUMNS),
    "option_by_step": ("option_by_step.csv", OPTION_BY_STEP_COLUMNS),
    "units": ("units.csv", UNIT_COLUMNS),  # several managers only
    # every trial's per-game rows (learned, and random where the sweep keeps it: claim 5 per game)
    "trial_games": ("trial_games.csv", ("grid", "trial", "game", "seed", "regret", "cost", "score")),
    # every trial's training curve (its manager's, per iteration; rayso.sweep.trial.CURVE_COLUMNS)
    "curves": ("curves.csv", ("grid", "trial", "games", "episode_return_mean")),
}
FIGURES = (
    "fig3_scores",
    "fig4_option_by_step",
    "fig5_score_vs_w",
    "fig6_shares_vs_w",
    "fig7_score_vs_costs",
    "fig8_shares_vs_costs",
)
TEAM_FIGURES = ("fig4_option_by_step_units",)  # several managers (tier2.groups): Fig 4 per manager
DRAW_FIGURES = ("fig_profiles",)  # several training draws: the managers' performance profiles
FORMATS = ("png", "pdf")
DPI = 150


def read_table(path: str | os.PathLike, columns) -> pd.DataFrame:
    """Read one results CSV; ``ValueError`` naming the file and column if a column is missing
    or an ``option`` is not one of ``OPTIONS`` (integer options are mapped to their names)."""
    path = Path(path)
    frame = pd.read_csv(path)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(
            f"`{path}` is missing column(s) {', '.join(f'`{c}`' for c in missing)} (expected {', '.join(columns)})"
        )
    if "option" in frame.columns:
        if pd.api.types.is_numeric_dtype(frame["option"]):
            frame["option"] = frame["option"].map(dict(enumerate(OPTIONS)))
        bad = sorted(set(frame["option"].dropna()) - set(OPTIONS)) + (
            ["<empty>"] if frame["option"].isna().any() else []
        )
        if bad:
            raise ValueError(f"`{path}` column `option` holds {bad[:3]}, not one of {OPTIONS}")
    return frame


def load_results(results: str | os.PathLike) -> dict[str, pd.DataFrame]:
    """Every table of ``TABLES`` whose CSV (or its ``.xz``) exists in ``results``, keyed by table name."""
    results = Path(results)
    if not results.is_dir():
        raise FileNotFoundError(f"results folder `{results}` does not exist")
    paths = {name: (csv_file(results, file), columns) for name, (file, columns) in TABLES.items()}
    return {name: read_table(path, columns) for name, (path, columns) in paths.items() if path is not None}


def save_figure(fig: plt.Figure, stem: str | os.PathLike) -> list[Path]:
    """Write ``fig`` as ``<stem>.png`` and ``<stem>.pdf`` atomically and close it."""
    stem = Path(stem)
    try:
        return [
            atomic_write(stem.with_suffix(f".{fmt}"), lambda tmp, fmt=fmt: fig.savefig(tmp, format=fmt, dpi=DPI))
            for fmt in FORMATS
        ]
    finally:
        plt.close(fig)


def build_figures(tables: dict[str, pd.DataFrame]) -> dict[str, plt.Figure]:
    """The figures the tables allow, keyed by the names of ``FIGURES`` and ``TEAM_FIGURES``; with
    several training draws, Figs 3-8 across draws and ``DRAW_FIGURES`` (``_across_draws``)."""
    figs: dict[str, plt.Figure] = {}
    several = len(draws_mod.draw_ids(tables)) > 1
    if several:
        figs.update(_across_draws(draws_mod.split(tables)))
    games = tables.get("games")
    if games is not None and len(games) and "fig3_scores" not in figs:
        figs["fig3_scores"] = fig_managers.plot_scores(
            fig_managers.score_table(games), w=fig_managers.infer_weight(games)
        )
    steps = tables.get("steps")
    if steps is not None and (steps["manager"] == "learned").any():
        learned = steps[steps["manager"] == "learned"]
        if "fig4_option_by_step" not in figs:
            figs["fig4_option_by_step"] = fig_managers.plot_option_by_step(
                fig_managers.option_shares_by_step(steps), games=learned["game"].nunique()
            )
        if "unit" in steps.columns:
            figs["fig4_option_by_step_units"] = fig_managers.plot_option_by_step_units(steps)
    summary = tables.get("summary")
    if summary is not None and not several:
        weights = settings.aggregate_settings(summary, schema.WEIGHT_GRID)
        if len(weights):
            figs["fig5_score_vs_w"] = fig_sweeps.plot_score_vs_w(weights)
            if (weights["manager"] == "learned").any():
                figs["fig6_shares_vs_w"] = fig_sweeps.plot_shares_vs_w(weights)
        costs = settings.aggregate_settings(summary, schema.COSTS_GRID)
        if len(costs):
            figs["fig7_score_vs_costs"] = fig_sweeps.plot_score_vs_costs(costs)
            if (costs["manager"] == "learned").any():
                figs["fig8_shares_vs_costs"] = fig_sweeps.plot_shares_vs_costs(costs)
    return figs


def _across_draws(per_draw: list[dict[str, pd.DataFrame]]) -> dict[str, plt.Figure]:
    """Figs 3-8 across the study's draws (mean over draws, band across them) and the performance
    profiles, as far as every draw's tables allow."""
    figs: dict[str, plt.Figure] = {}
    if all(t.get("games") is not None and len(t["games"]) for t in per_draw):
        games = pd.concat([t["games"] for t in per_draw])
        figs["fig3_scores"] = fig_managers.plot_scores_across(
            across.managers_table(per_draw), w=fig_managers.infer_weight(games)
        )
        figs["fig_profiles"] = fig_managers.plot_profiles(across.profiles(per_draw))
    shares = across.shares_by_step(per_draw)
    if shares is not None:
        figs["fig4_option_by_step"] = fig_managers.plot_option_by_step_across(shares)
    # Figs 5-8 draw the across-draw rows as they draw aggregate_settings' rows of one draw
    sweeps = {
        schema.WEIGHT_GRID: (
            ("fig5_score_vs_w", fig_sweeps.plot_score_vs_w),
            ("fig6_shares_vs_w", fig_sweeps.plot_shares_vs_w),
        ),
        schema.COSTS_GRID: (
            ("fig7_score_vs_costs", fig_sweeps.plot_score_vs_costs),
            ("fig8_shares_vs_costs", fig_sweeps.plot_shares_vs_costs),
        ),
    }
    for grid, ((score, plot_score), (share, plot_shares)) in sweeps.items():
        rows = across.settings_table(per_draw, grid)
        if len(rows):
            figs[score] = plot_score(rows)
            if (rows["manager"] == "learned").any():
                figs[share] = plot_shares(rows)
    return figs


def draw_figures(results: str | os.PathLike, tables: dict[str, pd.DataFrame] | None = None) -> list[Path]:
    """Draw every figure the CSVs in ``results`` allow into ``results/figures/``; the paths."""
    results = Path(results)
    tables = load_results(results) if tables is None else tables
    written: list[Path] = []
    # Build all figures before writing any, so a failure leaves the old figures in place.
    for name, fig in build_figures(tables).items():
        written += save_figure(fig, results / "figures" / name)
    return written


def main(args: argparse.Namespace) -> list[Path]:
    written = draw_figures(args.results)
    if not written:
        print(f"no figures: `{args.results}` holds none of {', '.join(f for f, _ in TABLES.values())}")
    for path in written:
        print(path)
    return written


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", required=True)
    main(parser.parse_args())
