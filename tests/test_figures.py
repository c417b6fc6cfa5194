"""analysis/: synthetic CSVs in, every figure out as a readable PNG with content and a PDF."""

from __future__ import annotations

import argparse

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from analysis import fig_sweeps, figures
from analysis.fig_managers import manager_order, option_shares_by_step, score_table
from rayso.io import write_csv
from rayso.schema import GAME_COLUMNS, OPTIONS, STEP_COLUMNS, SUMMARY_COLUMNS

GAMES, STEPS, W = 60, 50, 1.0
MANAGERS = ("random", "always_none", "always_vision", "always_comm", "always_both", "learned")
WEIGHTS = np.logspace(-2, 2, 11)


def _games(rng) -> pd.DataFrame:
    rows = []
    for k, m in enumerate(MANAGERS):
        regret = rng.normal(40 + 3 * k, 4, GAMES)
        cost = rng.uniform(0, 10, GAMES) * (m != "always_none")
        for g in range(GAMES):
            rows.append((m, g, 1000 + g, regret[g], cost[g], regret[g] + W * cost[g]))
    return pd.DataFrame(rows, columns=GAME_COLUMNS)


def _steps(rng) -> pd.DataFrame:
    rows = []
    for g in range(GAMES):
        for t in range(STEPS):
            p = [0.1, 0.2, 0.1, 0.6] if t < 8 else [0.8, 0.05, 0.1, 0.05]
            rows.append(("learned", g, t, OPTIONS[rng.choice(4, p=p)], 1.0, 0.2))
    return pd.DataFrame(rows, columns=STEP_COLUMNS)


def _summary(rng) -> pd.DataFrame:
    rows, trial = [], 0
    settings = [("weight_ratio", w, 0.2, 0.1, s) for w in WEIGHTS for s in range(1)]
    settings += [("costs", 1.0, cv, cc, s) for cv, cc in fig_sweeps.COST_PAIRS for s in range(3)]
    rng.shuffle(settings)  # the figures must not rely on the CSV's row order
    for grid, w, cv, cc, seed in settings:
        for m in ("learned", "random"):
            shares = rng.dirichlet([4, 1, 1, 1]) if m == "learned" else np.full(4, 0.25)
            regret, cost = rng.normal(40, 2), 50 * (shares[1] * cv + shares[2] * cc + shares[3] * (cv + cc))
            rows.append((grid, trial, w, cv, cc, seed, m, regret + w * cost, rng.uniform(1, 5),
                         regret, cost, *shares, 100))
        trial += 1
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


@pytest.fixture
def results(tmp_path):
    rng = np.random.default_rng(0)
    write_csv(tmp_path / "games.csv", _games(rng))
    write_csv(tmp_path / "steps.csv", _steps(rng))
    write_csv(tmp_path / "summary.csv", _summary(rng))
    return tmp_path


def test_every_figure_is_written_with_content(results, capsys):
    written = figures.main(argparse.Namespace(results=str(results)))
    expected = {results / "figures" / f"{name}.{fmt}" for name in figures.FIGURES for fmt in ("png", "pdf")}
    assert set(written) == expected
    for path in expected:
        assert path.is_file(), path
    for name in figures.FIGURES:
        image = mpimg.imread(results / "figures" / f"{name}.png")
        assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 500, name
        rgb = (image[..., :3].reshape(-1, 3) * 255).astype(np.int64)
        # Not one colour, and more than a blank frame: many distinct colours, some dark ink.
        assert len(np.unique(rgb @ np.array([1 << 16, 1 << 8, 1]))) > 50, name
        assert (rgb.mean(axis=1) < 0.3 * 255).mean() > 0.002, name
        pdf = (results / "figures" / f"{name}.pdf").read_bytes()
        assert pdf.startswith(b"%PDF") and len(pdf) > 5000, name
    assert str(results / "figures" / "fig3_scores.png") in capsys.readouterr().out
    # Atomic writes leave no temporary files behind.
    assert not [p for p in (results / "figures").iterdir() if p.name.startswith(".")]


def test_only_the_figures_the_csvs_allow(tmp_path):
    rng = np.random.default_rng(1)
    summary = _summary(rng)
    write_csv(tmp_path / "summary.csv", summary[summary["grid"] == "costs"])
    written = figures.draw_figures(tmp_path)
    assert sorted({p.stem for p in written}) == ["fig7_score_vs_costs", "fig8_shares_vs_costs"]


@pytest.mark.parametrize("table, column", [("games", "regret"), ("steps", "option"),
                                           ("summary", "share_comm")])
def test_missing_column_is_named(results, table, column):
    file = results / f"{table}.csv"
    pd.read_csv(file).drop(columns=[column]).to_csv(file, index=False)
    with pytest.raises(ValueError, match=rf"{table}\.csv.*`{column}`"):
        figures.main(argparse.Namespace(results=str(results)))
    assert not (results / "figures").exists()  # nothing drawn from a bad folder


def test_unknown_option_is_refused(results):
    steps = pd.read_csv(results / "steps.csv")
    steps.loc[0, "option"] = "telepathy"
    steps.to_csv(results / "steps.csv", index=False)
    with pytest.raises(ValueError, match="steps.csv.*telepathy"):
        figures.load_results(results)


def test_processing_numbers():
    rng = np.random.default_rng(2)
    games = _games(rng)
    table = score_table(games)
    assert list(table["manager"]) == manager_order(MANAGERS) and table["manager"].iloc[0] == "learned"
    learned = games[games["manager"] == "learned"]
    row = table.iloc[0]
    assert row["regret"] == pytest.approx(learned["regret"].mean())
    assert row["weighted_cost"] == pytest.approx((learned["score"] - learned["regret"]).mean())
    assert row["score_ci95"] == pytest.approx(1.96 * learned["score"].std() / np.sqrt(GAMES))
    shares = option_shares_by_step(_steps(rng))
    assert shares.shape == (STEPS, 4) and np.allclose(shares.sum(axis=1), 1)
    assert shares.loc[:7, "both"].mean() > 0.45 and shares.loc[8:, "none"].mean() > 0.7

    summary = _summary(rng)
    costs = fig_sweeps.aggregate_settings(summary, "costs")
    learned_costs = costs[costs["manager"] == "learned"]
    assert [(r.vision_cost, r.comm_cost) for r in learned_costs.itertuples()] == list(fig_sweeps.COST_PAIRS)
    assert set(learned_costs["err_kind"]) == {"sd over seeds"} and set(learned_costs["seeds"]) == {3}
    pair = summary[(summary["grid"] == "costs") & (summary["manager"] == "learned")
                   & (summary["vision_cost"] == 0.3)]
    first = learned_costs[learned_costs["vision_cost"] == 0.3].iloc[0]
    assert first["score"] == pytest.approx(pair["score"].mean())
    assert first["score_err"] == pytest.approx(pair["score"].std(ddof=1))
    assert first["label"] == "c_v=0.3, c_c=0.1"
    weights = fig_sweeps.aggregate_settings(summary, "weight_ratio")
    assert set(weights["err_kind"]) == {"sd over games"}  # one seed: the trial's sd over games
    assert np.all(np.diff(weights[weights["manager"] == "learned"]["w"]) > 0)
    renorm = fig_sweeps.resource_shares(learned_costs)
    assert np.allclose(renorm.sum(axis=1), 1)
