"""`rayso compare`: two planted studies with known differences give the right paired verdicts;
studies that cannot be compared are refused with one line, exit 2 and nothing written."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pandas as pd
import pytest

from analysis.compare import REPORT_FILE, TABLE_FILE, compare
from analysis.stability import CURVES_FIGURE
from rayso.cli import main
from rayso.common.schema import OPTIONS
from rayso.common.seeding import draw_seed

GAMES, SEED = 300, 10**9
# (grid, trial, w, c_v, c_c, training seed)
SETTINGS = [
    ("weight_ratio", "weight_ratio_00", 0.1, 0.2, 0.1, 0),
    ("weight_ratio", "weight_ratio_01", 1.0, 0.2, 0.1, 0),
    ("costs", "costs_00", 1.0, 0.5, 0.1, 0),
]


def _plant(folder, name, shift=None, settings=SETTINGS, seed=SEED, games=GAMES):
    """A results folder whose learned manager scores base + shift[trial] + noise on each game;
    the base per game is the same in every study (the same held-out games)."""
    folder = folder / name
    folder.mkdir(parents=True)
    shift = shift or {}
    rows, summary, obs = [], [], []
    for grid, trial, w, cv, cc, s in settings:
        base = np.random.default_rng(zlib.crc32(trial.encode())).normal(60, 15, games)  # same games, same base
        noise = np.random.default_rng([zlib.crc32(name.encode()), zlib.crc32(trial.encode())]).normal(0, 1.0, games)
        score = base + shift.get(trial, 0.0) + noise
        cost = np.full(games, 5.0)
        rows.append(
            pd.DataFrame(
                {
                    "grid": grid,
                    "trial": trial,
                    "game": np.arange(games),
                    "seed": seed + np.arange(games),
                    "regret": score - w * cost,
                    "cost": cost,
                    "score": score,
                }
            )
        )
        for manager in ("learned", "random"):
            summary.append(
                {
                    "grid": grid,
                    "trial": trial,
                    "w": w,
                    "vision_cost": cv,
                    "comm_cost": cc,
                    "seed": s,
                    "manager": manager,
                    "score": float(score.mean()) + (5.0 if manager == "random" else 0.0),
                    "diff_random_ci_high": -4.0 if manager == "learned" else np.nan,  # learned beats random
                }
            )
        for t in range(50):
            for i, option in enumerate(OPTIONS):
                count = (games // 2 if t < 10 else games // 8) if option == "both" else games // 6
                obs.append(
                    {"grid": grid, "trial": trial, "w": w, "vision_cost": cv, "comm_cost": cc, "seed": s}
                    | {"manager": "learned", "t": t, "option": option, "count": count + i}
                )
    pd.concat(rows).to_csv(folder / "trial_games.csv", index=False)
    pd.DataFrame(summary).to_csv(folder / "summary.csv", index=False)
    pd.DataFrame(obs).to_csv(folder / "option_by_step.csv", index=False)
    manifest = {"games": games, "seed": seed, "manager_source": "trial weight_ratio_01 (weight_ratio_01_w=1)"}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    claims = [{"id": i, "status": "pass" if i != 3 or name == "a" else "fail", "numbers": ""} for i in range(1, 8)]
    tree = {"depth": 2, "fidelity_by_depth": {"2": 0.61}, "majority_fidelity": 0.4, "forest_fidelity": 0.7}
    tree["rules"] = f"|--- t <= 9.5\n|   |--- option: both   ({name})\n"
    (folder / "heuristics.json").write_text(json.dumps({"claims": claims, "tree": tree}))
    regret = {"none": 70.0, "vision": 60.0, "comm": 65.0, "both": 50.0}
    values = {o: regret["none"] - regret[o] for o in OPTIONS}
    learned = {"regret": regret, "value": values}
    price = dict(zip(OPTIONS, (0.0, 10.0, 5.0, 15.0)))
    (folder / "tier1_eval.json").write_text(
        json.dumps({"resource_value": {"price": price, "rows": {"learned": learned}}})
    )
    return folder


def test_planted_differences_get_their_verdicts(tmp_path):
    """B is 3 better at w=0.1, the same at w=1 (noise only) and 2 worse at the costs setting."""
    a = _plant(tmp_path, "a")
    b = _plant(tmp_path, "b", shift={"weight_ratio_00": -3.0, "costs_00": +2.0})
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == 0
    rows = pd.read_csv(out / TABLE_FILE).set_index("w")
    by = {(r.grid, r.w): r for r in pd.read_csv(out / TABLE_FILE).itertuples()}
    assert by[("weight_ratio", 0.1)].verdict == "B better"
    assert by[("weight_ratio", 0.1)].score_diff == pytest.approx(-3.0, abs=0.25)
    same = by[("weight_ratio", 1.0)]
    assert same.verdict == "not decidable" and same.score_diff_ci_low < 0 < same.score_diff_ci_high
    assert same.score_diff_ci_high - same.score_diff_ci_low > 0.1  # a real interval, not a point
    assert by[("costs", 1.0)].verdict == "A better"
    assert by[("costs", 1.0)].score_diff_ci_low > 0
    assert set(rows["games"]) == {GAMES}
    text = (out / REPORT_FILE).read_text()
    head = "**Score: B better at 1, A better at 1, not decidable at 1 of 3 distinct settings; mean B − A "
    assert head in text
    mean = float(text.split(head)[1].split(" ")[0])
    assert mean == pytest.approx(rows["score_diff"].mean(), abs=1e-3) and mean == pytest.approx(-1 / 3, abs=0.25)
    assert (
        "| 3 | Early steps favour vision and both; later steps favour none and communication (Fig 4). | pass | fail |"
        in text
    )
    assert "(a)" in text and "(b)" in text  # both rule trees
    assert (out / "fig4_compare.png").stat().st_size > 1000


def test_a_setting_in_both_grids_counts_once_in_the_headline(tmp_path):
    twice = SETTINGS + [("costs", "costs_01", 1.0, 0.2, 0.1, 0)]  # the w grid's default setting again
    a = _plant(tmp_path, "a", settings=twice)
    b = _plant(tmp_path, "b", settings=twice, shift={"weight_ratio_00": 4.0, "weight_ratio_01": 4.0, "costs_01": 4.0})
    out = tmp_path / "cmp"
    compare(a, b, out)
    assert len(pd.read_csv(out / TABLE_FILE)) == 4
    text = (out / REPORT_FILE).read_text()
    assert "A better at 2, not decidable at 1 of 3 distinct settings (a setting in both grids counted once" in text


def test_only_shared_settings_are_compared(tmp_path):
    a = _plant(tmp_path, "a")
    b = _plant(tmp_path, "b", settings=SETTINGS[1:] + [("costs", "costs_01", 1.0, 0.1, 0.5, 0)])
    rows = pd.read_csv(compare(a, b, tmp_path / "cmp")[1])
    assert sorted(zip(rows["grid"], rows["w"], rows["vision_cost"])) == [
        ("costs", 1.0, 0.5),
        ("weight_ratio", 1.0, 0.2),
    ]


def _refused(capsys, argv, out, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


@pytest.mark.parametrize(
    ("b_kwargs", "needle"),
    [
        ({"seed": SEED + 5}, "not evaluated on the same held-out games"),
        ({"games": GAMES - 1}, "not evaluated on the same held-out games"),
        ({"settings": [("costs", "costs_05", 1.0, 0.1, 10.0, 0)]}, "share no grid setting"),
    ],
)
def test_incomparable_studies_are_refused(tmp_path, capsys, b_kwargs, needle):
    a, b = _plant(tmp_path, "a"), _plant(tmp_path, "b", **b_kwargs)
    out = tmp_path / "cmp"
    _refused(capsys, ["compare", str(a), str(b), "--out", str(out)], out, needle)


def test_a_setting_played_on_other_games_is_refused(tmp_path, capsys):
    a, b = _plant(tmp_path, "a"), _plant(tmp_path, "b")
    games = pd.read_csv(b / "trial_games.csv")
    games.loc[games["trial"] == "costs_00", "seed"] += 7
    games.to_csv(b / "trial_games.csv", index=False)
    out = tmp_path / "cmp"
    _refused(capsys, ["compare", str(a), str(b), "--out", str(out)], out, "at costs w=1 c_v=0.5 c_c=0.1 seed 0")


def test_a_study_without_per_trial_games_is_named(tmp_path, capsys):
    a, b = _plant(tmp_path, "a"), _plant(tmp_path, "b")
    (b / "trial_games.csv").unlink()
    out = tmp_path / "cmp"
    _refused(capsys, ["compare", str(a), str(b), "--out", str(out)], out, "holds no trial_games.csv")


def _plant_draws(folder, name, draws=5, shift=None, draw_shift=(0.0, 1.5, -1.0, 0.5, 2.0)):
    """A study of ``draws`` training draws: draw k is ``_plant``'s study with every score moved by
    ``draw_shift[k]`` (the draws differ), and by ``shift[trial]`` in every draw."""
    parts = []
    for d in range(draws):
        moved = {s[1]: (shift or {}).get(s[1], 0.0) + draw_shift[d] for s in SETTINGS}
        parts.append(_plant(folder / f".{name}_draws", f"{name}{d}", shift=moved))  # own noise per study and draw
    out = folder / name
    out.mkdir(parents=True)
    for f in parts[0].iterdir():
        if f.suffix == ".csv":
            frames = [pd.read_csv(p / f.name).assign(draw=d) for d, p in enumerate(parts)]
            pd.concat(frames).to_csv(out / f.name, index=False)
        else:
            (out / f.name).write_bytes(f.read_bytes())
    return out


def test_across_draws_b_better_at_every_draw(tmp_path):
    """Five draws; B is 3 better than A at weight_ratio_00 in every draw and equal elsewhere: that
    setting's across-draw CI lies below 0 (B better at 5/5 draws), the others' contain 0."""
    a = _plant_draws(tmp_path, "a")
    b = _plant_draws(tmp_path, "b", shift={"weight_ratio_00": -3.0})
    out = tmp_path / "cmp"
    compare(a, b, out)
    rows = pd.read_csv(out / TABLE_FILE).set_index("w")
    better = rows.loc[0.1]
    assert better["draws"] == 5 and better["draws_b_better"] == 5 and better["verdict"] == "B better"
    assert better["score_diff_ci_high"] < 0 and better["score_diff"] == pytest.approx(-3.0, abs=0.3)
    # rliable's P(B better than A) pairs every draw of B with every draw of A (not draw k with
    # draw k): the draws' own shifts (up to 3 apart) leave 1 of 25 pairs to A; its CI lies above 0.5
    assert better["p_b_better"] == pytest.approx(24 / 25) and better["p_b_better_ci_low"] > 0.5
    assert (rows.drop(index=0.1)["verdict"] == "not decidable").all()  # the draws' shifts cancel in B − A
    text = (out / REPORT_FILE).read_text()
    assert "over 5 training draws" in text and "stratified bootstrap CI over training draws" in text
    assert "| 5/5 | 0.96 [" in text and "P(B better than A) = " in text


def test_studies_of_other_draws_are_refused(tmp_path, capsys):
    a, b = _plant_draws(tmp_path, "a", draws=3), _plant_draws(tmp_path, "b", draws=4)
    out = tmp_path / "cmp"
    _refused(capsys, ["compare", str(a), str(b), "--out", str(out)], out, "studies of other training draws")


def test_a_draw_played_on_other_games_is_refused_naming_the_setting_and_draw(tmp_path, capsys):
    a, b = _plant_draws(tmp_path, "a", draws=3), _plant_draws(tmp_path, "b", draws=3)
    games = pd.read_csv(b / "trial_games.csv")
    games.loc[(games["trial"] == "costs_00") & (games["draw"] == 2), "seed"] += 7
    games.to_csv(b / "trial_games.csv", index=False)
    out = tmp_path / "cmp"
    _refused(
        capsys, ["compare", str(a), str(b), "--out", str(out)], out, "at costs w=1 c_v=0.5 c_c=0.1 seed 0 at draw 2"
    )


def _drawn_seeds(study):
    """``study`` as ``rayso sweep --draws`` writes it: draw k trained each setting at
    ``draw_seed(seed, k)``, so the seed column differs from draw to draw."""
    summary = pd.read_csv(study / "summary.csv")
    summary["seed"] = [draw_seed(int(s), int(d)) for s, d in zip(summary["seed"], summary["draw"])]
    summary.to_csv(study / "summary.csv", index=False)
    return study


def test_a_setting_is_the_same_setting_at_every_draw_whatever_its_drawn_seed(tmp_path):
    a = _drawn_seeds(_plant_draws(tmp_path, "a"))
    b = _drawn_seeds(_plant_draws(tmp_path, "b", shift={"weight_ratio_00": -3.0}))
    out = tmp_path / "cmp"
    compare(a, b, out)
    rows = pd.read_csv(out / TABLE_FILE).set_index("w")
    assert len(rows) == len(SETTINGS) and (rows["draws"] == 5).all()  # each setting paired at all 5 draws
    assert rows.loc[0.1, "draws_b_better"] == 5 and rows.loc[0.1, "verdict"] == "B better"
    assert set(rows["seed"]) == {s[-1] for s in SETTINGS}  # named by its draw-0 seed


def test_a_setting_missing_at_a_draw_is_refused_naming_it(tmp_path, capsys):
    a, b = _plant_draws(tmp_path, "a", draws=3), _plant_draws(tmp_path, "b", draws=3)
    games = pd.read_csv(b / "trial_games.csv")
    games[~((games["trial"] == "costs_00") & (games["draw"] == 1))].to_csv(b / "trial_games.csv", index=False)
    out = tmp_path / "cmp"
    _refused(capsys, ["compare", str(a), str(b), "--out", str(out)], out, "has no games at costs w=1 c_v=0.5")


def test_stability_across_draws_gives_each_studys_spread_failed_draws_and_curves(tmp_path):
    """A's draws spread as planted (shifts 0, 1.5, -1, 0.5, 2: sd 1.19, and each draw's noise);
    B's draw 2 fails to learn (its learned − random CI reaches above 0). Both keep curves.csv:
    A's manager starts after its workers' 100 games, B's (a joint run's) at 0; the figure is drawn."""
    a = _plant_draws(tmp_path, "a")
    b = _plant_draws(tmp_path, "b")
    summary = pd.read_csv(b / "summary.csv")
    failing = (summary["draw"] == 2) & (summary["manager"] == "learned")
    summary.loc[failing, "diff_random_ci_high"] = 0.5
    summary.to_csv(b / "summary.csv", index=False)
    for folder, before in ((a, 100.0), (b, 0.0)):
        rows = [
            {"draw": d, "grid": g, "trial": t, "games": n, "episode_return_mean": -80.0 + n / 10 + d,
             "worker_return_mean": np.nan, "workers_games_before": before}
            for d in range(5) for g, t, *_ in SETTINGS for n in (50, 100, 150)
        ]  # fmt: skip
        pd.DataFrame(rows).to_csv(folder / "curves.csv", index=False)
    out = tmp_path / "cmp"
    written = compare(a, b, out)
    text = (out / REPORT_FILE).read_text()
    section = text[text.index("## Stability across draws") : text.index("## The seven claims")]
    a_row = next(line for line in section.splitlines() if "weight_ratio w=1 " in line and "| a |" in line)
    b_row = next(line for line in section.splitlines() if "weight_ratio w=1 " in line and "| b |" in line)
    planted = pd.read_csv(a / "summary.csv")
    at = planted[(planted["trial"] == "weight_ratio_01") & (planted["manager"] == "learned")]
    sd = float(at["score"].std(ddof=1))
    assert sd == pytest.approx(np.std([0.0, 1.5, -1.0, 0.5, 2.0], ddof=1), abs=0.05)  # the draws' shifts
    assert f"| {sd:.4g} |" in a_row and a_row.endswith("| 0/5 |")
    assert b_row.endswith("| 1/5 (draw 2) |")
    assert out / CURVES_FIGURE in written and f"]({CURVES_FIGURE})" in section


def test_the_workers_of_both_studies_are_compared_draw_by_draw(tmp_path):
    """Each study's tier1_draws.csv: compare.md gives each resource's value in both studies and
    B − A paired by draw (B's workers value vision 2 less at every draw: exactly −2 [−2, −2])."""
    a, b = _plant_draws(tmp_path, "a"), _plant_draws(tmp_path, "b")
    for folder, less in ((a, 0.0), (b, 2.0)):
        rows = [
            {"draw": d, "option": o, "regret": r, "value": 80.0 - r}
            for d in range(5)
            for o, r in (("none", 80.0), ("vision", 70.0 + d + less), ("comm", 75.0), ("both", 60.0 - d))
        ]
        pd.DataFrame(rows).to_csv(folder / "tier1_draws.csv", index=False)
    compare(a, b, tmp_path / "cmp")
    text = (tmp_path / "cmp" / REPORT_FILE).read_text()
    assert "Across the 5 shared draws" in text
    rows = {line.split(" | ")[0][2:]: line.split(" | ")[1:] for line in text.splitlines() if line.startswith("| ")}
    vision, both = rows["vision"], rows["both"]
    assert vision[0].startswith("+8.0 [") and vision[1].startswith("+6.0 [")  # means over draws 10..6, 8..4
    assert vision[2:] == ["-2.0 [-2.0, -2.0]", "+2.0 [+2.0, +2.0] |"]  # the draws' own spread cancels
    assert both[0] == both[1] and both[2:] == ["+0.0 [+0.0, +0.0]", "+0.0 [+0.0, +0.0] |"]


def test_draw_k_of_each_study_alone(tmp_path, capsys):
    """`--draw K` compares draw K of each study: a one-draw study (its draw 0) against draw 0 of a
    study of three, or draw 2 of two studies of three, with each study's own verdicts at that draw
    and the rule tree (draw 0's) only at draw 0; a draw a study lacks is refused, naming it."""
    one = _plant(tmp_path, "one")
    a = _plant_draws(tmp_path, "a", draws=3)
    b = _plant_draws(tmp_path, "b", draws=3, shift={"weight_ratio_00": -3.0})
    heuristics = json.loads((b / "heuristics.json").read_text())
    per_draw = [["pass"] * 7, ["fail"] * 7, ["not decidable"] * 7]
    (b / "heuristics.json").write_text(json.dumps(heuristics | {"claims_per_draw": per_draw}))
    for first, k, out in ((one, 0, tmp_path / "cmp0"), (a, 2, tmp_path / "cmp2")):
        assert main(["compare", str(first), str(b), "--draw", str(k), "--out", str(out)]) == 0
        rows = pd.read_csv(out / TABLE_FILE)
        planted = rows.set_index(["grid", "w"]).loc[("weight_ratio", 0.1)]
        assert planted["draws"] == 1 and planted["verdict"] == "B better"
        assert planted["score_diff"] == pytest.approx(-3.0, abs=0.3)  # draw 2's own shift cancels in B − A
        text = (out / REPORT_FILE).read_text()
        assert f"`b (draw {k})` (B)" in text.splitlines()[0]
        claims = [line.rsplit(" | ", 2)[-1] for line in text.splitlines() if line.startswith("| 1 | The learned")]
        assert claims == [f"{per_draw[k][0]} |"]
        assert ("option: both   (b0)" in text) == (k == 0)
    capsys.readouterr()
    out = tmp_path / "cmp1"
    _refused(
        capsys, ["compare", str(one), str(b), "--draw", "1", "--out", str(out)], out, "has no draw 1 (its draws: 0)"
    )
