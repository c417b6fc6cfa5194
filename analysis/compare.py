"""``rayso compare A B``: two finished studies on the same held-out games, side by side.

A and B are results folders (``results/<profile>/`` of a sweep, or a published
``docs/results/<profile>/``). Written to ``out``:

- ``compare.csv``: one row per grid setting both studies trained (grid, w, costs, seed): each
  study's learned-manager score, regret and cost over the held-out games, and the paired
  per-game difference B − A of each with its 95% CI; the score's verdict is ``A better`` /
  ``B better`` (scores are losses: the CI lies above / below 0) or ``not decidable`` (the CI
  holds 0). With one training draw the CI is the bootstrap over games; with several
  (``analysis.draws``: draw k of A is paired with draw k of B, on the same held-out games) it is
  the across-draw CI (``stats.across_draws``: draws resampled, and the games within them), and
  the row gives how many draws B is better at;
- ``compare.md``: that table, the seven claims side by side, the Tier I resource-value tables
  (over shared draws also each resource's value B − A, paired by draw),
  the distilled rule trees with their fidelity, and the figure;
- ``fig4_compare.png``: Fig 4 of both studies on one figure (the share of games choosing each
  option at each step, for the learned manager of the Figs 3–4 evaluation);
- ``curves_compare.png`` and compare.md's section on stability across draws (``analysis.stability``):
  each study's spread over its draws and the draws that fail to learn, at each shared setting,
  and both studies' learning curves at the default setting, when both keep curves.csv.

Refused, before anything is written, with a ``ValueError`` naming what differs: a folder without
a file the comparison needs; studies not evaluated on the same held-out games (the Figs 3–4
games, or the games of a shared setting at a draw); studies of other draws; studies that share
no grid setting.

``--draw K`` compares draw K of each study alone (``at_draw``): a study of one draw is its draw 0,
so ``--draw 0`` pairs a one-draw study with draw 0 of a study of several. A study's rule tree and
Tier I table describe its draw 0 and are shown only at draw 0; the claims are each study's own
verdicts at that draw.
"""

from __future__ import annotations

import argparse
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.across import band  # noqa: E402
from analysis.claims import CLAIM_TEXT  # noqa: E402
from analysis.draws import DRAW, with_draw  # noqa: E402
from analysis.stability import CURVES_FIGURE, draw_curves, spread, training_curves  # noqa: E402
from analysis.tier1_section import across_draws, tier1_section  # noqa: E402
from rayso.common import stats  # noqa: E402
from rayso.common.io import atomic_write, csv_file, read_json, write_csv, write_text  # noqa: E402
from rayso.common.schema import MANIFEST_FILE, OPTIONS  # noqa: E402
from rayso.common.seeding import draw_seed  # noqa: E402

SETTING = ("grid", "w", "vision_cost", "comm_cost", "seed")  # a grid setting and its training seed
NEEDED = (MANIFEST_FILE, "summary.csv", "trial_games.csv", "heuristics.json", "option_by_step.csv")
TABLE_FILE, REPORT_FILE, FIGURE_FILE = "compare.csv", "compare.md", "fig4_compare.png"
CURVES_FILE = "curves.csv"  # optional: each trial's training curve (rayso.sweep.trial.CURVES_FILE)
METRICS = ("score", "regret", "cost")


@dataclass
class Study:
    name: str
    folder: Path
    manifest: dict
    games: pd.DataFrame  # the learned manager of every trial, per held-out game, with its setting
    heuristics: dict
    option_by_step: pd.DataFrame
    tier1: dict | None  # tier1_eval.json's resource-value table, if the folder (or its checkpoint) has it
    tier1_draws: dict | None  # the same table across the study's draws (tier1_draws.csv), if it has several
    summary: pd.DataFrame  # summary.csv, every draw's rows (draw column), seeds as draw 0's
    curves: pd.DataFrame | None  # curves.csv (every trial's training curve), if the folder has it


def base_seeds(summary: pd.DataFrame) -> pd.DataFrame:
    """``summary`` with each trial's Tier II seed as its draw-0 seed: draw k trains a setting at
    ``draw_seed(seed, k)`` (design.md §8.1), and a setting is the same setting at every draw. A
    seed that is no draw's seed of a draw-0 seed is kept (the setting then lacks that draw)."""
    draws = sorted(int(d) for d in summary[DRAW].unique())
    if len(draws) == 1:
        return summary
    base = {int(x) for x in summary.loc[summary[DRAW] == draws[0], "seed"]}
    back = {(k, draw_seed(b, k)): b for k in draws for b in base}
    return summary.assign(seed=[back.get((int(d), int(x)), x) for d, x in zip(summary[DRAW], summary["seed"])])


def load_study(folder: str | os.PathLike) -> Study:
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"results folder `{folder}` does not exist")
    found = {n: csv_file(folder, n) if n.endswith(".csv") else folder / n for n in NEEDED}
    missing = [n for n, path in found.items() if path is None or not path.is_file()]
    if missing:
        why = " (a sweep from before trial_games.csv was written: rerun it)" if "trial_games.csv" in missing else ""
        raise ValueError(f"`{folder}` holds no {', '.join(missing)}{why}")
    summary = base_seeds(with_draw(pd.read_csv(folder / "summary.csv")))
    settings = summary[summary["manager"] == "learned"][[DRAW, "trial", *SETTING]].drop_duplicates([DRAW, "trial"])
    games = with_draw(pd.read_csv(found["trial_games.csv"])).drop(columns=["grid"])
    games = games.rename(columns={"seed": "game_seed"}).merge(settings, on=[DRAW, "trial"])
    if "manager" in games:  # trial_games.csv may hold other managers' games too
        games = games[games["manager"] == "learned"].drop(columns="manager")
    manifest = read_json(folder / MANIFEST_FILE)
    curves = csv_file(folder, CURVES_FILE)
    return Study(
        folder.name,
        folder,
        manifest,
        games,
        read_json(folder / "heuristics.json"),
        pd.read_csv(found["option_by_step.csv"]),
        tier1_section(folder),
        across_draws(folder, tier1_section(folder)),
        summary,
        with_draw(pd.read_csv(curves)) if curves is not None and curves.is_file() else None,
    )


def at_draw(study: Study, k: int) -> Study:
    """Draw ``k`` of ``study`` alone: its games, summary, option steps and curves at that draw, and
    its claims as judged at that draw; the rule tree and the Tier I table (draw 0's) only if k is 0."""
    draws = draws_of(study)
    if k not in draws:
        raise ValueError(f"`{study.folder}` has no draw {k} (its draws: {', '.join(map(str, draws))})")
    one = lambda frame: frame if frame is None or DRAW not in frame else frame[frame[DRAW] == k]  # noqa: E731
    heuristics = dict(study.heuristics)
    per_draw = heuristics.get("claims_per_draw")
    if per_draw:  # a study of several draws: each draw's own verdicts, in claim order
        heuristics["claims"] = [{"id": i, "status": v} for i, v in enumerate(per_draw[draws.index(k)], 1)]
    if k != 0:
        heuristics = {key: v for key, v in heuristics.items() if key not in ("tree", "units")}
    return replace(
        study,
        name=f"{study.name} (draw {k})" if len(draws) > 1 else study.name,
        games=one(study.games),
        option_by_step=one(with_draw(study.option_by_step)),
        tier1=study.tier1 if k == 0 else None,
        tier1_draws=None,
        summary=one(study.summary),
        curves=one(study.curves),
        heuristics=heuristics,
    )


def draws_of(study: Study) -> list[int]:
    return sorted(int(d) for d in study.games[DRAW].unique())


def _setting_label(key: tuple) -> str:
    grid, w, cv, cc, seed = key
    return f"{grid} w={w:g} c_v={cv:g} c_c={cc:g} seed {seed}"


def check_comparable(a: Study, b: Study) -> list[tuple]:
    """The shared settings, or ``ValueError`` naming why the two cannot be compared."""
    ea = (a.manifest.get("games"), a.manifest.get("seed"))
    eb = (b.manifest.get("games"), b.manifest.get("seed"))
    if ea != eb:
        raise ValueError(
            f"`{a.folder}` and `{b.folder}` were not evaluated on the same held-out games: "
            f"{ea[0]} games from seed {ea[1]} against {eb[0]} from seed {eb[1]} (manifest.json)"
        )
    if draws_of(a) != draws_of(b):
        raise ValueError(
            f"`{a.folder}` and `{b.folder}` are studies of other training draws ({draws_of(a)} and {draws_of(b)}): "
            "draw k of one is compared with draw k of the other"
        )
    keys_a = set(a.games[list(SETTING)].itertuples(index=False, name=None))
    keys_b = set(b.games[list(SETTING)].itertuples(index=False, name=None))
    shared = sorted(keys_a & keys_b)
    if not shared:
        raise ValueError(
            f"`{a.folder}` and `{b.folder}` share no grid setting ({len(keys_a)} and {len(keys_b)} settings; "
            f"first of each: {_setting_label(min(keys_a))}; {_setting_label(min(keys_b))})"
        )
    for key in shared:
        for d in draws_of(a):
            sa, sb = (set(_at(s, key, d)["game_seed"]) for s in (a, b))
            if not sa or not sb:
                study = a if not sa else b
                raise ValueError(f"`{study.folder}` has no games at {_setting_label(key)} at draw {d}")
            if sa != sb:
                at = f" at draw {d}" if len(draws_of(a)) > 1 else ""
                raise ValueError(
                    f"`{a.folder}` and `{b.folder}` were not evaluated on the same held-out games at "
                    f"{_setting_label(key)}{at} ({len(sa)} and {len(sb)} games, {len(sa & sb)} shared)"
                )
    return shared


def _at(study: Study, key: tuple, draw: int | None = None) -> pd.DataFrame:
    mask = (study.games[list(SETTING)] == pd.Series(key, index=list(SETTING))).all(axis=1)
    if draw is not None:
        mask &= study.games[DRAW] == draw
    return study.games[mask]


def verdict(ci: stats.Interval) -> str:
    """Of a B − A score difference (losses): which study is better, if the CI decides it."""
    if ci.contains(0.0):
        return "not decidable"
    return "B better" if ci.high < 0 else "A better"


def _pairs(a: Study, b: Study, key: tuple) -> list[pd.DataFrame]:
    """Per draw, the two studies' games at ``key`` paired on the held-out game seed."""
    return [_at(a, key, d).merge(_at(b, key, d), on="game_seed", suffixes=("_a", "_b")) for d in draws_of(a)]


def difference(pairs: list[pd.DataFrame], metric: str) -> stats.Interval:
    """B − A of ``metric`` with its CI: over the games of one draw, or across several draws."""
    per_game = [(p[f"{metric}_b"] - p[f"{metric}_a"]).to_numpy() for p in pairs]
    if len(pairs) == 1:
        return stats.bootstrap_ci(per_game[0])
    return stats.across_draws([g.mean() for g in per_game], per_game)


Pairs = dict[tuple, list[pd.DataFrame]]  # shared setting -> per draw, its games paired on the game seed


def setting_rows(paired: Pairs) -> pd.DataFrame:
    rows = []
    for key, pairs in paired.items():
        row = dict(zip(SETTING, key))
        row["games"] = len(pairs[0])
        row["draws"] = len(pairs)
        for m in METRICS:
            ci = difference(pairs, m)
            mean_a = float(sum(p[f"{m}_a"].mean() for p in pairs) / len(pairs))
            mean_b = float(sum(p[f"{m}_b"].mean() for p in pairs) / len(pairs))
            row.update(
                {f"{m}_a": mean_a, f"{m}_b": mean_b, f"{m}_diff": ci.mean}
                | {f"{m}_diff_ci_low": ci.low, f"{m}_diff_ci_high": ci.high}
            )
            if m == "score":
                row["verdict"] = verdict(ci)
                row["draws_b_better"] = sum(p["score_b"].mean() < p["score_a"].mean() for p in pairs)
                if len(pairs) > 1:  # rliable's P(B better than A) over the draws, with its CI
                    poi = stats.improvement_across_draws(
                        [p["score_b"].mean() for p in pairs], [p["score_a"].mean() for p in pairs], better=stats.LOWER
                    )
                    row.update(p_b_better=poi.mean, p_b_better_ci_low=poi.low, p_b_better_ci_high=poi.high)  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


def _figs34_trial(study: Study) -> str | None:
    """The trial whose learned manager played the Figs 3–4 games (manifest.json)."""
    m = re.search(r"trial (\S+)", str(study.manifest.get("manager_source", "")))
    return m.group(1) if m else None


def draw_fig4(a: Study, b: Study, out: Path) -> Path | None:
    fig, ax = plt.subplots(figsize=(7, 4))
    drawn = False
    for study, style in ((a, "-"), (b, "--")):
        trial = _figs34_trial(study)
        obs = study.option_by_step
        obs = obs[(obs["trial"] == trial) & (obs["manager"] == "learned")]
        if not len(obs):
            continue
        counts = obs.pivot_table(index="t", columns="option", values="count", aggfunc="sum").fillna(0)
        shares = counts.div(counts.sum(axis=1), axis=0)
        for i, option in enumerate(OPTIONS):
            if option in shares:
                ax.plot(shares.index, shares[option], style, color=f"C{i}", label=f"{study.name}: {option}")
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xlabel("step")
    ax.set_ylabel("share of games")
    ax.set_title(f"Fig 4, learned manager: {a.name} (solid) and {b.name} (dashed)", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = atomic_write(out / FIGURE_FILE, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)
    return Path(path)


def _f(x: float) -> str:
    return f"{x:.4g}"


def trials_at(study: Study, key: tuple) -> dict[int, str]:
    """Draw -> the study's trial at setting ``key`` there."""
    rows = _at(study, key).drop_duplicates(DRAW)
    return {int(d): str(t) for d, t in zip(rows[DRAW], rows["trial"])}


def curves_setting(shared: list[tuple]) -> tuple:
    """The setting whose learning curves are drawn: the paper's default (w = 1 on the w grid), else
    the first shared one."""
    default = [k for k in shared if k[0] == "weight_ratio" and np.isclose(k[1], 1.0)]
    return (default or shared)[0]


def stability_lines(a: Study, b: Study, rows: pd.DataFrame, figure: Path | None, drawn: tuple) -> list[str]:
    """The section on stability across draws (``analysis.stability``)."""
    figure_line = (
        f"![Learning curves of both studies at {_setting_label(drawn)}]({CURVES_FIGURE})"
        if figure
        else "Learning curves not drawn: a study has no curves.csv at that setting."
    )
    if len(draws_of(a)) == 1:
        return ["## Stability across draws", "", "One training draw: no spread across draws.", "", figure_line, ""]
    out = [
        "## Stability across draws",
        "",
        "The learned manager's held-out mean score over the training draws at each shared setting: its "
        "spread, and the draws that fail to learn (the learned manager does not beat random there: the "
        "paired 95% CI over the held-out games of learned − random does not lie below 0; design.md §3.4).",
        "",
        "| setting | study | draws | mean | IQM | sd | IQR | draws failing to learn |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for _, r in distinct_settings(rows).iterrows():
        key = tuple(r[k] for k in SETTING)
        for s in (a, b):
            sp = spread(s.summary, trials_at(s, key))
            failing = f"{sp['failed']}/{sp['draws']}" + (
                f" (draw {', '.join(map(str, sp['failed_draws']))})" if sp["failed"] else ""
            )
            out.append(
                f"| {_setting_label(key)} | {s.name} | {sp['draws']} | {_f(sp['mean'])} | {_f(sp['iqm'])} | "
                f"{_f(sp['sd'])} | {_f(sp['iqr'])} | {failing} |"
            )
    return out + ["", figure_line, ""]


def distinct_settings(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per (w, costs, seed): the default setting lies in both grids and is counted once."""
    return rows.drop_duplicates(subset=[k for k in SETTING if k != "grid"], keep="first")


def _draw_means(paired: Pairs, rows: pd.DataFrame, side: str) -> np.ndarray:
    """(D, S): one side's mean score at each draw and distinct setting."""
    keys = [tuple(r[k] for k in SETTING) for _, r in distinct_settings(rows).iterrows()]
    return np.array([[p[f"score_{side}"].mean() for p in paired[key]] for key in keys]).T


def overall_improvement(paired: Pairs, rows: pd.DataFrame) -> stats.Interval | None:
    """P(B better than A) over the draws, the distinct settings as rliable's tasks; None for one draw."""
    if len(next(iter(paired.values()))) == 1:
        return None
    x, y = _draw_means(paired, rows, "b"), _draw_means(paired, rows, "a")
    return stats.improvement_across_draws(x, y, better=stats.LOWER)


def overall(paired: Pairs, rows: pd.DataFrame) -> stats.Interval:
    """The mean B − A score over the distinct settings: with one draw its t CI over the settings;
    with several, each draw's mean over the settings, and the across-draw CI of those."""
    if len(next(iter(paired.values()))) == 1:
        return stats.t_ci(distinct_settings(rows)["score_diff"].to_numpy())
    diff = _draw_means(paired, rows, "b") - _draw_means(paired, rows, "a")  # (D, S)
    return stats.across_draws(diff.mean(axis=1))


def headline(rows: pd.DataFrame, ci: stats.Interval, poi: stats.Interval | None = None) -> str:
    """Verdict counts over the distinct settings and the mean B − A over them with its CI."""
    once = distinct_settings(rows)
    n = {v: int((once["verdict"] == v).sum()) for v in ("A better", "B better", "not decidable")}
    over = "95% t CI over settings" if ci.kind == stats.T_KIND else ci.kind
    mean = f"mean B − A {_f(ci.mean)}" + (f" [{_f(ci.low)}, {_f(ci.high)}], {over}" if ci.defined else "")
    twice = f" (a setting in both grids counted once; {len(rows)} rows below)" if len(once) < len(rows) else ""
    return (
        f"**Score: B better at {n['B better']}, A better at {n['A better']}, not decidable at "
        f"{n['not decidable']} of {len(once)} distinct settings{twice}; {mean}"
        + (
            f"; P(B better than A) = {_f(poi.mean)} [{_f(poi.low)}, {_f(poi.high)}] over the draws, the settings "
            f"as tasks ({poi.kind})"
            if poi is not None
            else ""
        )
        + ".**"
    )


def tier1_across_lines(a: Study, b: Study) -> list[str]:
    """Both studies' workers across their shared draws: each resource's value per study (mean over
    draws, band) and B − A paired by draw (draw k of both is trained at Tier I seed k)."""
    if not (a.tier1_draws and b.tier1_draws):
        return []
    shared = sorted(set(a.tier1_draws["draw_ids"]) & set(b.tier1_draws["draw_ids"]))
    if len(shared) < 2:
        return []

    def per_draw(s: Study, option: str, key: str) -> np.ndarray:
        row = next(r for r in s.tier1_draws["rows"] if r["option"] == option)
        at = dict(zip(s.tier1_draws["draw_ids"], row[key]))
        return np.array([at[d] for d in shared])

    span = lambda i: f"{i.mean:+.1f} [{i.low:+.1f}, {i.high:+.1f}]"  # noqa: E731
    ra, rb = per_draw(a, "none", "regret_per_draw"), per_draw(b, "none", "regret_per_draw")
    rows, kind = [f"| none | | | | {span(band(rb - ra))} |"], ""
    for option in OPTIONS[1:]:
        va, vb = per_draw(a, option, "value_per_draw"), per_draw(b, option, "value_per_draw")
        ra, rb = per_draw(a, option, "regret_per_draw"), per_draw(b, option, "regret_per_draw")
        cells = [band(va), band(vb), band(vb - va), band(rb - ra)]
        kind = cells[0].kind
        rows.append(f"| {option} | " + " | ".join(span(c) for c in cells) + " |")
    return [
        "",
        f"Across the {len(shared)} shared draws (each study's `tier1_draws.csv`): mean over draws [{kind}]; "
        "B − A paired by draw.",
        "",
        "| option | value A | value B | value B − A | regret B − A |",
        "|---|---|---|---|---|",
        *rows,
    ]


def render(
    a: Study,
    b: Study,
    rows: pd.DataFrame,
    figure: Path | None,
    total: stats.Interval,
    poi: stats.Interval | None,
    stability: list[str],
) -> str:
    draws = len(draws_of(a))
    kind = stats.BOOTSTRAP_KIND if draws == 1 else f"{stats.DRAWS_GAMES_KIND}, draw k of A against draw k of B"
    out = [
        f"# `{a.name}` (A) against `{b.name}` (B)",
        "",
        f"Both evaluated on the same {a.manifest.get('games')} held-out games (seeds from "
        f"{a.manifest.get('seed')}) at each of {len(rows)} shared grid settings"
        + (f", over {draws} training draws" if draws > 1 else "")
        + ". Scores are losses (score = regret + w × cost, lower is better); B − A is the paired per-game "
        f"difference, mean [{kind}]; a verdict is given only where that CI excludes 0.",
        "",
        headline(rows, total, poi),
        "",
        "## Learned manager per setting",
        "",
    ]
    by_draw = draws > 1
    out += [
        "| setting | score A | score B | score B − A [95% CI] | verdict | "
        + ("B better at draws | P(B better) [95% CI] | " if by_draw else "")
        + "regret B − A | cost B − A |",
        "|---|---|---|---|---|---|---|" + ("---|---|" if by_draw else ""),
    ]
    for _, r in rows.iterrows():
        key = tuple(r[k] for k in SETTING)
        diff = {m: f"{_f(r[f'{m}_diff'])} [{_f(r[f'{m}_diff_ci_low'])}, {_f(r[f'{m}_diff_ci_high'])}]" for m in METRICS}
        at_draws = (
            f"{int(r['draws_b_better'])}/{int(r['draws'])} | {_f(r['p_b_better'])} "
            f"[{_f(r['p_b_better_ci_low'])}, {_f(r['p_b_better_ci_high'])}] | "
            if by_draw
            else ""
        )
        out.append(
            f"| {_setting_label(key)} | {_f(r['score_a'])} | {_f(r['score_b'])} | {diff['score']} | {r['verdict']} "
            f"| {at_draws}{diff['regret']} | {diff['cost']} |"
        )
    out += ["", *stability]
    out += ["## The seven claims", "", "| claim | claim text | A | B |", "|---|---|---|---|"]
    claims = [{c["id"]: c for c in s.heuristics.get("claims", [])} for s in (a, b)]
    for i, text in CLAIM_TEXT.items():
        out.append(f"| {i} | {text} | " + " | ".join(c.get(i, {}).get("status", "missing") for c in claims) + " |")
    out += ["", "## What the resources are worth to each study's workers", ""]
    if a.tier1 and b.tier1:
        out += [
            "Tier I held-out games; value = regret(none) − regret(option).",
            "",
            "| workers | "
            + " | ".join(f"regret {o}" for o in OPTIONS)
            + " | "
            + " | ".join(f"value {o}" for o in OPTIONS[1:])
            + " |",
            "|---|" + "---|" * (2 * len(OPTIONS) - 1),
        ]
        for s in (a, b):
            row = s.tier1["rows"]["learned"]
            out.append(
                f"| {s.name} | "
                + " | ".join(f"{row['regret'][o]:.1f}" for o in OPTIONS)
                + " | "
                + " | ".join(f"{row['value'][o]:+.1f}" for o in OPTIONS[1:])
                + " |"
            )
        price = a.tier1["price"]
        out.append("| price |" + " |" * len(OPTIONS) + " " + " | ".join(f"{price[o]:.1f}" for o in OPTIONS[1:]) + " |")
        out += tier1_across_lines(a, b)
    else:
        out.append("Not shown: a study's tier1_eval.json was not found.")
    out += ["", "## Fig 4", ""]
    out.append(
        f"![Fig 4 of both studies]({FIGURE_FILE})"
        if figure
        else "Not drawn: no option_by_step rows for the Figs 3–4 trial."
    )
    out += ["", "## The distilled rule trees", ""]
    for s in (a, b):
        units = (s.heuristics.get("units") or {}).get("managers") or []
        # A team of managers has one tree per manager (its report's section on each manager).
        trees = [(f"{s.name}, manager {u['unit']} (workers {u['group']})", u["tree"]) for u in units]
        for name, tree in trees or [(s.name, s.heuristics.get("tree") or {})]:
            out += _tree_lines(name, tree)
    return "\n".join(out)


def _tree_lines(name: str, tree: dict) -> list[str]:
    if not tree.get("rules"):
        return [f"**{name}**: no rule tree.", ""]
    depth = tree.get("depth")
    held = (tree.get("fidelity_by_depth") or {}).get(str(depth))

    def shown(x) -> str:
        return _f(x) if x is not None else "n/a"

    return [
        f"**{name}**: depth {depth}, held-out fidelity {shown(held)} "
        f"(majority {shown(tree.get('majority_fidelity'))}, forest {shown(tree.get('forest_fidelity'))})",
        "",
        "```",
        tree["rules"].rstrip(),
        "```",
        "",
    ]


def compare(
    a_dir: str | os.PathLike, b_dir: str | os.PathLike, out: str | os.PathLike, draw: int | None = None
) -> list[Path]:
    """Check, then write compare.csv, compare.md and the figure under ``out``; their paths. With
    ``draw``, draw ``draw`` of each study alone."""
    a, b = load_study(a_dir), load_study(b_dir)
    if draw is not None:
        a, b = at_draw(a, draw), at_draw(b, draw)
    shared = check_comparable(a, b)
    paired = {key: _pairs(a, b, key) for key in shared}  # the games of each setting and draw, paired once
    rows = setting_rows(paired)
    total, poi = overall(paired, rows), overall_improvement(paired, rows)  # all computed before any write
    drawn = curves_setting(shared)
    curves = [(s.name, training_curves(s.curves, trials_at(s, drawn))) for s in (a, b)]
    out = Path(out)
    figure = draw_fig4(a, b, out)
    curves_figure = draw_curves(curves, _setting_label(drawn), out)
    table = write_csv(out / TABLE_FILE, rows)
    stability = stability_lines(a, b, rows, curves_figure, drawn)
    report = write_text(out / REPORT_FILE, render(a, b, rows, figure, total, poi, stability) + "\n")
    return [Path(p) for p in (report, table, figure, curves_figure) if p is not None]


def main(args: argparse.Namespace) -> list[Path]:
    out = args.out or Path("results") / f"compare_{Path(args.a).name}_{Path(args.b).name}"
    written = compare(args.a, args.b, out, args.draw)
    for p in written:
        print(p)
    return written
