"""analysis.tables: the paper-ready tables follow from the report, parse as booktabs LaTeX and
round-trip as CSV; one draw and several."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
from support.synthetic import (
    make_draws,
    make_games,
    make_option_by_step,
    make_steps,
    make_summary,
    with_default_steps,
    write_results,
)

from analysis import report, tables
from rayso.common.io import write_csv

UNESCAPED = re.compile(r"(?<!\\)[_%&#$]")  # a LaTeX special character without its backslash
MATH = re.compile(r"\$(\\leq|\\geq|<|>)\$")  # the comparisons, set in math mode


def _body(tex: str) -> list[str]:
    """The rows between \\midrule and \\bottomrule; the checks of a booktabs tabular on the way."""
    lines = [x for x in tex.splitlines() if not x.startswith("%")]  # the caption comment
    assert lines[0].startswith(r"\begin{tabular}{") and lines[-1] == r"\end{tabular}"
    assert lines[1] == r"\toprule" and lines[3] == r"\midrule" and lines[-2] == r"\bottomrule"
    assert [x for x in lines if "rule" in x] == [r"\toprule", r"\midrule", r"\bottomrule"]
    columns = len(re.search(r"\\begin\{tabular\}\{([lr]+)\}", lines[0]).group(1))
    for row in lines[2:3] + lines[4:-2]:
        assert row.endswith(r" \\"), row
        cells = re.split(r" (?<!\\)& ", row.removesuffix(r" \\"))
        assert len(cells) == columns, row
        assert not [c for c in cells if UNESCAPED.search(MATH.sub("", c))], row
    return lines[4:-2]


def test_latex_is_a_booktabs_tabular_with_its_names_escaped():
    frame = pd.DataFrame(
        {
            "manager": ["always_none", "learned"],
            "share_none": [0.5, 0.25],
            "note": ["95% CI & more", "a <= b, c_v > 1, {x} #1 $2"],
            "games": [10, 20],
        }
    )
    tex = tables.to_latex(frame, caption="shares_by manager (%)")
    assert tex.splitlines()[0] == r"% shares\_by manager (\%)"
    body = _body(tex)
    assert len(body) == 2
    assert r"manager & share\_none & note & games \\" in tex
    assert body[0] == r"always\_none & 0.5 & 95\% CI \& more & 10 \\"
    assert body[1] == r"learned & 0.25 & a $\leq$ b, c\_v $>$ 1, \{x\} \#1 \$2 & 20 \\"
    assert re.search(r"\\begin\{tabular\}\{lrlr\}", tex)  # numbers right, text left
    assert tables.latex_escape("a\\b") == r"a\textbackslash{}b"


def _study(tmp_path, k: int):
    games, steps, summary = make_games(), make_steps(games=40), make_summary()
    obs = with_default_steps(make_option_by_step(summary), steps)
    one = {"games": games, "steps": steps, "summary": summary, "option_by_step": obs}
    study = make_draws(k, one, shift=2.0) if k > 1 else one
    for name, frame in study.items():
        write_csv(tmp_path / f"{name}.csv", frame)
    report.write_report(tmp_path, draw_figures=False)
    return one, json.loads((tmp_path / report.JSON_FILE).read_text())


@pytest.mark.parametrize("k", [1, 3])
def test_tables_are_written_listed_and_round_trip(tmp_path, k):
    one, content = _study(tmp_path, k)
    expected = tables.files(tables.NAMES)
    assert content["tables"] == expected
    md = (tmp_path / report.REPORT_FILE).read_text()
    for rel in expected:
        assert (tmp_path / rel).is_file() and f"[`{rel}`]({rel})" in md
    frames = tables.paper_tables(content)  # from heuristics.json: the content the report renders
    assert sorted(frames) == sorted(tables.NAMES)
    written = tables.write_tables(tmp_path / "again", frames)
    assert len(written) == 2 * len(frames)
    for name, frame in frames.items():
        back = pd.read_csv(tmp_path / "again" / tables.FOLDER / f"{name}.csv")
        assert list(back.columns) == list(frame.columns) and len(back) == len(frame)
        for col in frame.columns:
            if pd.api.types.is_numeric_dtype(frame[col]):
                np.testing.assert_allclose(back[col].to_numpy(float), frame[col].to_numpy(float), rtol=1e-5)
            else:
                assert list(back[col].fillna("")) == list(frame[col].fillna("")), (name, col)
        body = _body((tmp_path / tables.FOLDER / f"{name}.tex").read_text())
        assert len(body) == len(frame)

    claims = pd.read_csv(tmp_path / tables.FOLDER / "claims.csv")
    assert {int(c["id"]): c["status"] for c in content["claims"]} == dict(
        claims.groupby("claim")["verdict"].first().items()
    )
    assert "shown" not in set(claims["role"].dropna())  # shown conditions decide nothing
    row = claims[claims["condition"].str.startswith("learned - best")].iloc[0]
    assert row["comparison"] == "<" and row["limit"] == 0 and row["draws_passing"] == f"{k}/{k}"
    assert row["ci_low"] <= row["mean"] <= row["ci_high"]
    tex = (tmp_path / tables.FOLDER / "claims.tex").read_text()
    assert r"learned - best (always\_none" in tex and r"25\% value(both)" in tex

    fig3 = pd.read_csv(tmp_path / tables.FOLDER / "fig3.csv").set_index("manager")
    base = one["games"].groupby("manager")["score"].mean()
    # one draw: the games' mean; three: draw d's learned scores are 2 d higher, mean shift 2
    assert fig3.loc["learned", "score"] == pytest.approx(base["learned"] + (2.0 if k > 1 else 0.0), rel=1e-5)
    assert fig3.loc["random", "score"] == pytest.approx(base["random"], rel=1e-5)
    assert (fig3["score_ci_low"] <= fig3["score"]).all() and (fig3["score"] <= fig3["score_ci_high"]).all()
    assert ("draws" in fig3) == (k > 1)

    fig7 = pd.read_csv(tmp_path / tables.FOLDER / "fig7.csv")
    learned = one["summary"][(one["summary"]["grid"] == "costs") & (one["summary"]["manager"] == "learned")]
    assert len(fig7) == learned[["vision_cost", "comm_cost"]].drop_duplicates().shape[0]
    first = learned[learned["vision_cost"] == 10.0]["score"].mean() + (2.0 if k > 1 else 0.0)
    assert fig7.loc[0, "setting"] == "c_v=10, c_c=0.1" and fig7.loc[0, "learned_score"] == pytest.approx(first)
    fig8 = pd.read_csv(tmp_path / tables.FOLDER / "fig8.csv")
    np.testing.assert_allclose(fig8[["share_none", "share_vision", "share_comm", "share_both"]].sum(axis=1), 1.0)
    np.testing.assert_allclose(fig8[["resource_vision", "resource_comm", "resource_both"]].sum(axis=1), 1.0)


def test_one_draw_tables_hold_the_report_numbers(tmp_path):
    games, _, summary = write_results(tmp_path)
    report.write_report(tmp_path, draw_figures=False)
    content = json.loads((tmp_path / report.JSON_FILE).read_text())
    fig3 = pd.read_csv(tmp_path / tables.FOLDER / "fig3.csv").set_index("manager")
    for r in content["managers"]:  # the report's Fig 3 rows: mean and its normal CI over games
        assert fig3.loc[r["manager"], "score"] == pytest.approx(r["score"], rel=1e-5)
        assert fig3.loc[r["manager"], "score_ci_high"] == pytest.approx(r["score"] + r["score_ci95"], rel=1e-5)
    fig5 = pd.read_csv(tmp_path / tables.FOLDER / "fig5.csv")
    scores = content["sweep_scores"]["weight_ratio"]
    np.testing.assert_allclose(fig5["diff_random_ci_high"], [r["diff_random_ci_high"] for r in scores], rtol=1e-5)
    fig6 = pd.read_csv(tmp_path / tables.FOLDER / "fig6.csv")
    np.testing.assert_allclose(fig6["share_none"], [r["share_none"] for r in content["static"]["weight_ratio"]])
