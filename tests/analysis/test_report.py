"""analysis.report: the report's numbers follow from the CSVs."""

from __future__ import annotations

import argparse
import json
import pickle

import pytest
from support.synthetic import T, make_draws, make_games, make_observations, make_steps, write_results

from analysis.claims import check_claims
from analysis.report import fmt, main
from rayso.common import stats as rstats
from rayso.common.grids import paper_cost_pairs
from rayso.common.io import write_csv


def _md_row(md: str, first_cell: str) -> list[str]:
    line = next(x for x in md.splitlines() if x.startswith(f"| {first_cell} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_report_tables_agree_with_the_csvs(tmp_path, capsys):
    games, steps, summary = write_results(tmp_path)
    report, data = main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    assert (report, data) == (tmp_path / "report.md", tmp_path / "heuristics.json")
    assert str(report) in capsys.readouterr().out
    md, content = report.read_text(), json.loads(data.read_text())

    means = games.groupby("manager")[["regret", "cost", "score"]].mean()
    managers = {r["manager"]: r for r in content["managers"]}
    assert list(managers) == ["learned", "always_none", "always_vision", "always_comm", "always_both", "random", "tree"]
    for m, row in managers.items():
        assert row["score"] == pytest.approx(means.loc[m, "score"])
        assert row["regret"] == pytest.approx(means.loc[m, "regret"])
        cells = _md_row(md, m)
        assert cells[2] == fmt(means.loc[m, "regret"]) and cells[5] == fmt(means.loc[m, "score"])

    learned = summary[summary["manager"] == "learned"]
    for grid in ("weight_ratio", "costs"):
        table = content["static"][grid]
        expected = learned[learned["grid"] == grid].groupby(["w", "vision_cost", "comm_cost"])["share_none"].mean()
        assert len(table) == len(expected)
        for row in table:
            assert row["share_none"] == pytest.approx(expected.loc[(row["w"], row["vision_cost"], row["comm_cost"])])
    assert content["static"]["costs"][0]["vision_cost"] == 10.0  # the paper's order

    assert content["phases"]["main"]["phases"][0]["start"] == 0
    settings = content["phases"]["settings"]
    assert len(settings) == 3 + len(paper_cost_pairs())
    assert {len(s["phases"]) for s in settings if s["grid"] == "weight_ratio" and s["w"] < 1} == {3}
    assert settings[0]["rule"] in md

    expected_claims = {c.claim_id: c.status for c in check_claims({"games": games, "steps": steps, "summary": summary})}
    assert {c["id"]: c["status"] for c in content["claims"]} == expected_claims
    for c in content["claims"]:
        assert _md_row(md, str(c["id"]))[1] == c["status"]
    assert len(expected_claims) == 7 and expected_claims[4] == "not decidable"  # 3 of the 11 w
    assert "w=0.0251" in _md_row(md, "4")[3]  # ... and the report names the missing settings

    # paired differences to the learned manager, from games.csv
    from rayso.common import stats as rstats

    diff = rstats.paired_diff(games, "always_none", "learned")
    assert managers["always_none"]["diff_learned"] == pytest.approx(diff.mean)
    assert _md_row(md, "always_none")[7] == f"{fmt(diff.mean)} [{fmt(diff.low)}, {fmt(diff.high)}]"
    # claim 7's value table: value(o) = regret(none) - regret(o), price = always_o's cost
    for row in content["resource_values"]:
        o = row["option"]
        regret = (
            games[games["manager"] == "always_none"]["regret"].mean()
            - games[games["manager"] == f"always_{o}"]["regret"].mean()
        )
        assert row["value"] == pytest.approx(regret) and row["price"] == means.loc[f"always_{o}", "cost"]
        assert _md_row(md, o)[1].startswith(fmt(row["value"]) + " [") and _md_row(md, o)[5] == row["verdict"]
    # learned vs random per setting, with the t CI over the 3 seeds
    first = content["sweep_scores"]["costs"][0]
    pair = summary[(summary["grid"] == "costs") & (summary["vision_cost"] == 10.0) & (summary["manager"] == "learned")]
    assert first["seeds"] == 3 and first["ci"] == "95% t CI over seeds"
    assert first["diff_random"] == pytest.approx(pair["diff_random"].mean())
    assert first["diff_random_ci_low"] == pytest.approx(rstats.t_ci(pair["diff_random"]).low)
    # the report's line above that table names the CI of each column as aggregate_settings gave it
    line = [x for x in md.splitlines() if x.startswith("Scores per setting")][-1]  # the costs grid's
    assert first["random_ci_kind"] in line and first["ci"] in line

    tree = content["tree"]
    assert tree["depth"] <= 3 and tree["fidelity_by_depth"][str(tree["depth"])] >= 0.97
    assert tree["rules"].strip().splitlines()[0] in md and "held-out fidelity" in md
    manager = pickle.loads((tmp_path / "tree_manager.pkl").read_bytes())
    assert manager(*make_observations(1, seed=9)[:2]).shape == (T,)

    for name in ("fig3_scores", "fig4_option_by_step", "fig8_shares_vs_costs"):
        assert f"](figures/{name}.png)" in md and (tmp_path / "figures" / f"{name}.png").is_file()
    assert content["figures"]["fig5_score_vs_w"] == "figures/fig5_score_vs_w.png"


def test_report_from_games_only(tmp_path):
    write_csv(tmp_path / "games.csv", make_games())
    report, data = main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    content = json.loads(data.read_text())
    assert "skipped" in content["tree"] and "decisions.npz" in report.read_text()
    assert [c["status"] for c in content["claims"]] == ["pass", "pass"] + ["not decidable"] * 4 + ["pass"]
    assert "summary.csv absent" in _md_row(report.read_text(), "5")[3]


def test_report_shows_the_ci_too_wide_to_decide(tmp_path):
    games = make_games(always_none=(38, 0), always_both=(38, 50))  # both is worth nothing
    write_csv(tmp_path / "games.csv", games)
    report, data = main(
        argparse.Namespace(
            profile="quick",
            results=str(tmp_path),
        )
    )
    md, content = report.read_text(), json.loads(data.read_text())
    claim2 = next(c for c in content["claims"] if c["id"] == 2)
    value = claim2["details"]["conditions"]["claim2.value_both"]
    assert claim2["status"] == "not decidable" and value["ci_low"] < 0 < value["ci_high"]
    cells = _md_row(md, "2")
    assert cells[1] == "not decidable" and "too wide" in cells[3]
    ci = f"[{value['ci_low']:.4g}, {value['ci_high']:.4g}]"
    assert ci in cells[3]
    assert _md_row(md, "7")[1] == "fail"  # value(both) ~ 0 against a price of 50
    assert content["phases"]["main"] is None and content["static"]["by_manager"] is None
    assert "not drawn" in report.read_text() and not (tmp_path / "tree_manager.pkl").exists()


def test_report_refuses_an_empty_folder_and_a_bad_csv(tmp_path):
    with pytest.raises(ValueError, match="holds none of"):
        main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    make_games().drop(columns=["cost"]).to_csv(tmp_path / "games.csv", index=False)
    with pytest.raises(ValueError, match=r"games\.csv.*`cost`"):
        main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    assert not (tmp_path / "report.md").exists()


def test_several_draws_report_the_probability_of_improvement(tmp_path):
    # learned scores ~75.1 + 0.5 d at draw d: worse than always_none (70) at every draw, better
    # than always_vision, always_both and random (80, 88, 80); always_comm (~75.9) in between
    games = make_games(learned=(45.0, 30.0), always_comm=(60.0, 16.0))
    tables = make_draws(4, {"games": games, "steps": make_steps(games=30)}, shift=0.5)
    for name, frame in tables.items():
        write_csv(tmp_path / f"{name}.csv", frame)
    report, data = main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    md, content = report.read_text(), json.loads(data.read_text())
    improvement = content["improvement"]
    rows = {r["baseline"]: r for r in improvement["rows"]}
    assert list(rows) == ["always_none", "always_vision", "always_comm", "always_both", "random"]
    assert rows["always_none"]["p_learned_better"] == 0.0 and rows["always_none"]["ci_high"] < 0.5
    for b in ("always_vision", "always_both", "random"):
        assert rows[b]["p_learned_better"] == 1.0 and rows[b]["ci_low"] > 0.5
    assert rows["always_comm"]["p_learned_better"] == 0.5  # two draws below it, two above
    assert rows["always_comm"]["ci_low"] < 0.5 < rows["always_comm"]["ci_high"]
    assert improvement["kind"] == rstats.POI_KIND and "lower score" in improvement["better"]
    reading = improvement["reading"]
    assert "3 of 5 baselines" in reading and "below 0.5 against always_none" in reading and "1 with a CI" in reading
    assert f"Reading: {reading}." in md
    cells = _md_row(md, "always_both")
    assert cells[1] == f"{fmt(1.0)} [{fmt(1.0)}, {fmt(1.0)}]" and len(cells[2].split(", ")) == 4
    assert "](figures/fig_profiles.png)" in md and (tmp_path / "figures" / "fig_profiles.png").is_file()


def test_one_draw_reports_no_probability_of_improvement(tmp_path):
    write_csv(tmp_path / "games.csv", make_games())
    report, data = main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    assert "improvement" not in json.loads(data.read_text())
    assert "Probability of improvement" not in report.read_text()
