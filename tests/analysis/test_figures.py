"""analysis/: synthetic CSVs in, every figure out as a readable PNG with content and a PDF."""

from __future__ import annotations

import argparse

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from matplotlib.container import BarContainer, ErrorbarContainer
from scipy import stats as scipy_stats
from support.synthetic import make_draws

from analysis import across, draws, figures
from analysis.fig_managers import option_shares_by_step, score_table
from rayso.common import schema
from rayso.common.grids import paper_cost_pairs
from rayso.common.io import write_csv
from rayso.common.schema import GAME_COLUMNS, OPTIONS, STEP_COLUMNS, SUMMARY_COLUMNS
from rayso.heuristics import settings
from rayso.heuristics.settings import manager_order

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
    settings += [("costs", 1.0, cv, cc, s) for cv, cc in paper_cost_pairs() for s in range(3)]
    rng.shuffle(settings)  # the figures must not rely on the CSV's row order
    for grid, w, cv, cc, seed in settings:
        scores = {}
        for m in ("random", "learned"):
            shares = rng.dirichlet([4, 1, 1, 1]) if m == "learned" else np.full(4, 0.25)
            regret, cost = rng.normal(40, 2), 50 * (shares[1] * cv + shares[2] * cc + shares[3] * (cv + cc))
            score = scores[m] = regret + w * cost
            # asymmetric CIs, as a bootstrap gives them
            low, high = score - rng.uniform(0.5, 2), score + rng.uniform(2, 4)
            diff = score - scores["random"] if m == "learned" else np.nan
            rows.append(
                (
                    grid,
                    trial,
                    w,
                    cv,
                    cc,
                    seed,
                    m,
                    score,
                    rng.uniform(1, 5),
                    low,
                    high,
                    diff,
                    diff - 1.5,
                    diff + 2.5,
                    regret,
                    cost,
                    *shares,
                    100,
                )
            )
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


@pytest.mark.parametrize("table, column", [("games", "regret"), ("steps", "option"), ("summary", "share_comm")])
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
    costs = settings.aggregate_settings(summary, "costs")
    learned_costs = costs[costs["manager"] == "learned"]
    assert [(r.vision_cost, r.comm_cost) for r in learned_costs.itertuples()] == list(paper_cost_pairs())
    assert set(learned_costs["err_kind"]) == {"95% t CI over seeds"} and set(learned_costs["seeds"]) == {3}
    pair = summary[(summary["grid"] == "costs") & (summary["manager"] == "learned") & (summary["vision_cost"] == 0.3)]
    first = learned_costs[learned_costs["vision_cost"] == 0.3].iloc[0]
    assert first["score"] == pytest.approx(pair["score"].mean())
    half = scipy_stats.t.ppf(0.975, 2) * pair["score"].std(ddof=1) / np.sqrt(3)
    assert first["score_ci_low"] == pytest.approx(pair["score"].mean() - half)
    assert first["score_ci_high"] == pytest.approx(pair["score"].mean() + half)
    half = scipy_stats.t.ppf(0.975, 2) * pair["diff_random"].std(ddof=1) / np.sqrt(3)
    assert first["diff_random_ci_high"] == pytest.approx(pair["diff_random"].mean() + half)
    assert first["label"] == "c_v=0.3, c_c=0.1"
    weights = settings.aggregate_settings(summary, "weight_ratio")
    # one seed: the trial's own bootstrap CI over its games, as summary.csv holds it
    assert set(weights["err_kind"]) == {"95% bootstrap CI over games (BCa, seed 0)"}
    one = summary[(summary["grid"] == "weight_ratio") & (summary["manager"] == "learned")].sort_values("w")
    learned_w = weights[weights["manager"] == "learned"]
    np.testing.assert_allclose(learned_w["score_ci_low"], one["score_ci_low"])
    np.testing.assert_allclose(learned_w["diff_random_ci_high"], one["diff_random_ci_high"])
    assert np.all(np.diff(learned_w["w"]) > 0)
    renorm = settings.resource_shares(learned_costs)
    assert np.allclose(renorm.sum(axis=1), 1)


def test_a_setting_mean_skips_a_seed_that_recorded_nothing_as_pandas_does():
    """A trial's NaN (a share it never recorded) is left out of its setting's mean, bit for bit
    as pandas' ``mean`` leaves it; a column NaN for every seed stays NaN."""
    summary = _summary(np.random.default_rng(3))
    costs = summary["grid"] == "costs"
    summary.loc[costs & (summary["seed"] == summary["seed"].min()), "regret"] = np.nan
    summary.loc[costs, "share_vision"] = np.nan
    agg = settings.aggregate_settings(summary, "costs")
    expected = summary[costs].groupby(["vision_cost", "comm_cost", "manager"])["regret"].agg(lambda x: x.mean())
    got = agg.set_index(["vision_cost", "comm_cost", "manager"])["regret"]
    assert got.notna().all() and (got == expected.loc[got.index]).all()
    assert agg["share_vision"].isna().all()


def test_seeds_that_agree_exactly_keep_the_ci_over_games_not_a_zero_width_t_ci():
    # A real sweep's random manager: every training seed evaluates it on the same games, so its
    # three rows are equal and a t CI over them would have zero width.
    summary = _summary(np.random.default_rng(1))
    costs = (summary["grid"] == "costs") & (summary["manager"] == "random")
    first = summary[costs].groupby(["vision_cost", "comm_cost"]).transform("first")
    for col in ("score", "score_ci_low", "score_ci_high", "regret", "cost"):
        summary.loc[costs, col] = first[col]
    agg = settings.aggregate_settings(summary, "costs")
    rand, learned = agg[agg["manager"] == "random"], agg[agg["manager"] == "learned"]
    assert set(rand["err_kind"]) == {"95% bootstrap CI over games (BCa, seed 0)"}
    assert (rand["score_ci_high"] - rand["score_ci_low"] > 2.5).all()
    one = summary[costs].drop_duplicates(["vision_cost", "comm_cost"]).set_index(["vision_cost", "comm_cost"])
    key = list(zip(rand["vision_cost"], rand["comm_cost"]))
    np.testing.assert_allclose(rand["score_ci_low"], one.loc[key, "score_ci_low"])
    # the learned manager's seeds differ: still the t CI over seeds
    assert set(learned["err_kind"]) == {"95% t CI over seeds"}


# ---------------------------------------------------------------- the drawn data, read back from the artists


def _bars(ax) -> list[BarContainer]:
    return [c for c in ax.containers if isinstance(c, BarContainer)]


def _errorbars(ax) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """label -> (x, y, bar low, bar high) of each errorbar as drawn: the data line and the
    vertical segments of its LineCollection."""
    out = {}
    for c in ax.containers:
        if isinstance(c, ErrorbarContainer):
            line, _caps, (bars, *_) = c.lines
            segs = np.array(bars.get_segments())  # (n, 2, 2): [[x, y_low], [x, y_high]]
            x = segs[:, 0, 0] if line is None else np.asarray(line.get_xdata(), float)  # fmt="none": no line
            y = None if line is None else np.asarray(line.get_ydata(), float)
            out[c.get_label()] = (x, y, segs[:, 0, 1], segs[:, 1, 1])
    return out


@pytest.fixture
def tables():
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(3)
    yield {"games": _games(rng), "steps": _steps(rng), "summary": _summary(rng)}
    plt.close("all")


def test_fig3_bar_heights_are_the_score_table(tables):
    table = score_table(tables["games"])
    ax = figures.build_figures(tables)["fig3_scores"].axes[0]
    regret, cost = _bars(ax)
    np.testing.assert_allclose([p.get_height() for p in regret], table["regret"])
    np.testing.assert_allclose([p.get_height() for p in cost], table["weighted_cost"])
    np.testing.assert_allclose([p.get_y() + p.get_height() for p in cost], table["score"])
    assert [t.get_text() for t in ax.get_xticklabels()][0] == "learned (DQN)"
    # the score's error bar spans the 95% CI of the mean over games
    ((x, _, low, high),) = [v for k, v in _errorbars(ax).items() if "95% CI" in k]
    np.testing.assert_allclose(x, np.arange(len(table)) + 0.12)
    np.testing.assert_allclose(low, table["score"] - table["score_ci95"])
    np.testing.assert_allclose(high, table["score"] + table["score_ci95"])


@pytest.mark.parametrize("name, grid", [("fig5_score_vs_w", "weight_ratio"), ("fig7_score_vs_costs", "costs")])
def test_fig5_fig7_error_bars_are_aggregate_settings(tables, name, grid):
    agg = settings.aggregate_settings(tables["summary"], grid)
    ax = figures.build_figures(tables)[name].axes[0]
    drawn = _errorbars(ax)
    assert len(drawn) == 2
    for manager in ("learned", "random"):
        rows = agg[agg["manager"] == manager]
        ((label, (x, y, low, high)),) = [(k, v) for k, v in drawn.items() if k.startswith(f"{manager} manager")]
        np.testing.assert_allclose(y, rows["score"])
        np.testing.assert_allclose(low, rows["score_ci_low"])
        np.testing.assert_allclose(high, rows["score_ci_high"])
        expected_x = rows["w"] if grid == "weight_ratio" else np.arange(len(rows))
        np.testing.assert_allclose(x, expected_x)
        # the legend says which CI the bars show
        kind = "95% bootstrap CI over games" if grid == "weight_ratio" else "95% t CI over seeds"
        assert kind in label and kind in set(rows["err_kind"]).pop()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(drawn)


def test_fig8_bars_are_the_resource_shares(tables):
    agg = settings.aggregate_settings(tables["summary"], "costs")
    learned = agg[agg["manager"] == "learned"]
    shares = settings.resource_shares(learned)
    ax = figures.build_figures(tables)["fig8_shares_vs_costs"].axes[0]
    bars = _bars(ax)
    assert [b.get_label() for b in bars] == ["vision", "communication", "both"]
    bottom = np.zeros(len(learned))
    for bar, option in zip(bars, schema.RESOURCE_OPTIONS):
        np.testing.assert_allclose([p.get_height() for p in bar], shares[option])
        np.testing.assert_allclose([p.get_y() for p in bar], bottom)
        bottom += shares[option].to_numpy()
    np.testing.assert_allclose(bottom, 1.0)
    assert [t.get_text() for t in ax.get_xticklabels()] == list(learned["label"])


# ---------------------------------------------------------------- several training draws


def _pixels(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


def test_one_draw_figures_are_the_same_with_or_without_a_draw_column(tables):
    plain = {name: _pixels(fig) for name, fig in figures.build_figures(tables).items()}
    tagged = figures.build_figures({name: draws.tag(frame, 0) for name, frame in tables.items()})
    assert set(tagged) == set(plain) == set(figures.FIGURES)  # no across-draw figure for one draw
    for name, fig in tagged.items():
        np.testing.assert_array_equal(_pixels(fig), plain[name], err_msg=name)


@pytest.fixture
def three_draws():
    import matplotlib.pyplot as plt

    per = []
    for d in range(3):
        rng = np.random.default_rng(10 + d)
        per.append({"games": _games(rng), "steps": _steps(rng), "summary": _summary(rng)})
    yield make_draws(3, per, shift=2.0)
    plt.close("all")


def test_several_draws_draw_figs_3_4_across_draws_and_the_profiles(three_draws):
    per_draw = draws.split(three_draws)
    built = figures.build_figures(three_draws)
    assert set(built) == {*figures.FIGURES, *figures.DRAW_FIGURES}

    table = across.managers_table(per_draw)
    ax = built["fig3_scores"].axes[0]
    regret, cost = _bars(ax)
    np.testing.assert_allclose([p.get_y() + p.get_height() for p in cost], table["score"])
    means = np.mean([d["games"].groupby("manager")["score"].mean()[table["manager"]] for d in per_draw], axis=0)
    np.testing.assert_allclose(table["score"], means)  # the mean over draws of each draw's mean
    ((label, (x, _, low, high)),) = _errorbars(ax).items()
    np.testing.assert_allclose(low, table["score_ci_low"])
    np.testing.assert_allclose(high, table["score_ci_high"])
    assert "training draws" in label and (high - low > 0).all()

    shares = across.shares_by_step(per_draw)
    ax = built["fig4_option_by_step"].axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    own = np.mean([option_shares_by_step(d["steps"])["both"].to_numpy() for d in per_draw], axis=0)
    np.testing.assert_allclose(lines["both"].get_ydata(), own)
    np.testing.assert_allclose(lines["none"].get_ydata(), shares["mean"]["none"])
    assert len(ax.collections) == len(schema.OPTIONS)  # one band per option

    profiles = across.profiles(per_draw)
    ax = built["fig_profiles"].axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    np.testing.assert_allclose(lines["learned (DQN)"].get_ydata(), profiles["managers"]["learned"]["profile"])
    assert "lower is better" in ax.get_xlabel() and "≤ τ" in ax.get_ylabel()

    # Figs 5-8: each draw's setting means, then the mean over draws with its band
    rows = across.settings_table(per_draw, "costs")
    learned = rows[rows["manager"] == "learned"]
    one = [settings.aggregate_settings(d["summary"], "costs") for d in per_draw]
    own = np.mean([a[a["manager"] == "learned"]["score"].to_numpy() for a in one], axis=0)
    np.testing.assert_allclose(learned["score"], own)
    drawn = _errorbars(built["fig7_score_vs_costs"].axes[0])
    ((label, (_, y, low, _high)),) = [(k, v) for k, v in drawn.items() if k.startswith("learned")]
    np.testing.assert_allclose(y, learned["score"])
    np.testing.assert_allclose(low, learned["score_ci_low"])
    assert "training draws" in label and "draws per setting: 3" in label
    bars = _bars(built["fig6_shares_vs_w"].axes[0])
    weights = across.settings_table(per_draw, "weight_ratio")
    none = weights[weights["manager"] == "learned"]["share_none"]
    np.testing.assert_allclose([p.get_height() for p in bars[0]], none)


def test_several_draws_are_written_with_the_profiles(tmp_path, three_draws):
    written = figures.draw_figures(tmp_path, three_draws)
    assert {p.name for p in written} >= {"fig_profiles.png", "fig_profiles.pdf", "fig3_scores.png"}
