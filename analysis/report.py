"""The interpretation report: ``<results>/report.md`` and ``<results>/heuristics.json``.

Both files carry the same content, built once by ``build_report`` from whatever the results
folder holds: the CSVs (read through ``analysis.figures.load_results``, so columns are checked the
same way as for the figures) and, optionally, ``decisions.npz`` (the learned manager's decisions
with its full observations) for the rule tree. Every section whose data is absent says so
instead of disappearing. The paper-ready tables (``analysis.tables``) are written beside them from
the same content. All writes are atomic.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import across
from analysis import budget as budget_mod  # whether the Tier II budget is enough (curves.csv)
from analysis import claims as claims_mod
from analysis import draws as draws_mod
from analysis import figures as figs
from analysis import tables as tables_mod
from analysis import tier1_section as resource_value  # the Tier I resource-value table
from analysis.fig_managers import MANAGER_LABELS, score_table
from analysis.units import render_units, units_section
from rayso.common import stats
from rayso.common.io import display_path, write_json, write_text
from rayso.common.schema import COSTS_GRID, DECISIONS_FILE, OPTIONS, RESOURCE_OPTIONS, TRIALS_FILE, WEIGHT_GRID
from rayso.heuristics import phases as phases_mod
from rayso.heuristics import tree as tree_mod
from rayso.heuristics.settings import aggregate_settings, cost_pair_label
from rayso.heuristics.static import shares_by_manager, shares_by_setting
from rayso.heuristics.tree import DEPTH_RULE

DECISION_ARRAYS = ("full_obs", "t", "option", "game")
DECISION_SCALARS = ("num_agents", "num_landmarks", "base_vision")
REPORT_FILE = "report.md"
JSON_FILE = "heuristics.json"
FIGURE_TITLES = {
    "fig3_scores": "Fig 3 — score split into regret and weighted cost, per manager",
    "fig4_option_by_step": "Fig 4 — learned manager's option ratio at each step",
    "fig5_score_vs_w": "Fig 5 — score vs weight ratio w",
    "fig6_shares_vs_w": "Fig 6 — option shares vs weight ratio w",
    "fig7_score_vs_costs": "Fig 7 — score vs cost pair",
    "fig8_shares_vs_costs": "Fig 8 — resource shares vs cost pair (none excluded)",
    "fig_profiles": "Performance profiles across training draws",
}


# ---------------------------------------------------------------- inputs


def load_decisions(path: str | os.PathLike) -> dict[str, Any]:
    """``decisions.npz``: arrays full_obs (M, N*D), t, option, game (M,) and the scalars
    num_agents, num_landmarks, base_vision. ``ValueError`` naming the file and key if not."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in (*DECISION_ARRAYS, *DECISION_SCALARS) if k not in data.files]
        if missing:
            raise ValueError(f"`{path}` is missing array(s) {', '.join(f'`{k}`' for k in missing)}")
        out = {k: data[k] for k in DECISION_ARRAYS}
        out.update(
            num_agents=int(data["num_agents"]),
            num_landmarks=int(data["num_landmarks"]),
            base_vision=float(data["base_vision"]),
        )
    m = len(out["full_obs"])
    for k in DECISION_ARRAYS[1:]:
        if len(out[k]) != m:
            raise ValueError(f"`{path}`: `{k}` has {len(out[k])} rows, `full_obs` has {m}")
    return out


def load_trials(path: str | os.PathLike) -> pd.DataFrame:
    """``trials.json`` as a table (grid, trial, w, vision_cost, comm_cost, seed, status, error);
    ``ValueError`` naming the file if it is not one."""
    path = Path(path)
    try:
        rows = json.loads(path.read_text())["trials"]
        frame = pd.DataFrame(rows)
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"`{path}` is not a trials file ({err})") from None
    missing = [c for c in ("grid", "trial", "w", "vision_cost", "comm_cost", "status") if c not in frame]
    if len(frame) and missing:
        raise ValueError(f"`{path}` is missing key(s) {', '.join(f'`{c}`' for c in missing)}")
    return frame


# ---------------------------------------------------------------- content


def _managers_table(games: pd.DataFrame) -> list[dict]:
    """Fig 3's score table plus, per manager, the paired score difference to the learned
    manager on the shared seeds with its bootstrap CI."""
    table = score_table(games)
    has_learned = (games["manager"] == "learned").any()
    for col in ("diff_learned", "diff_learned_ci_low", "diff_learned_ci_high"):
        table[col] = np.nan
    for i, m in enumerate(table["manager"]):
        if has_learned and m != "learned":
            try:
                ci = stats.paired_diff(games, m, "learned")
            except ValueError:  # no shared seeds: no paired difference to show
                continue
            table.loc[i, ["diff_learned", "diff_learned_ci_low", "diff_learned_ci_high"]] = [ci.mean, ci.low, ci.high]
    return _records(table)


def _sweep_scores(summary: pd.DataFrame | None) -> dict[str, list[dict]]:
    """Per grid and setting: learned and random mean score with their CIs and the paired
    learned - random difference with its CI (mean and t CI over seeds with several seeds, the
    trial's bootstrap CI over games with one), as ``aggregate_settings`` gives them."""
    out = {}
    if summary is None:
        return out
    for grid in ("weight_ratio", COSTS_GRID):
        agg = aggregate_settings(summary, grid)
        if agg.empty:
            continue
        rows = []
        for key, g in agg.groupby(["w", "vision_cost", "comm_cost"], sort=False):
            row = {"w": key[0], "vision_cost": key[1], "comm_cost": key[2], "label": _setting_label(grid, *key)}
            for _, r in g.iterrows():
                m = r["manager"]
                row.update(
                    {
                        f"{m}_score": r["score"],
                        f"{m}_ci_low": r["score_ci_low"],
                        f"{m}_ci_high": r["score_ci_high"],
                        f"{m}_seeds": r["seeds"],
                        f"{m}_ci_kind": r["err_kind"],
                    }
                )
                if m == "learned":
                    row.update(
                        diff_random=r["diff_random"],
                        diff_random_ci_low=r["diff_random_ci_low"],
                        diff_random_ci_high=r["diff_random_ci_high"],
                        ci=r["err_kind"],
                        seeds=r["seeds"],
                    )
            rows.append(row)
        out[grid] = _clean(rows)
    return out


def _clean(obj: Any) -> Any:
    """JSON-ready: numpy scalars to Python, NaN/inf to None, tuples to lists."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_clean(v) for v in obj.tolist()]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return None if not math.isfinite(obj) else float(obj)
    return obj


def _records(frame: pd.DataFrame) -> list[dict]:
    return _clean(frame.to_dict("records"))


def _setting_label(grid: str, w: float, vision_cost: float, comm_cost: float) -> str:
    return cost_pair_label(vision_cost, comm_cost) if grid == COSTS_GRID else f"w={w:g}"


def _tree_section(results: Path, decisions: dict | None, seed: int, decisions_path: Path | None = None) -> dict:
    """The rule tree's section: the fit saved beside the decisions it was fitted to (the sweep fits
    it once, then plays it), else a fit made now (not saved: building the report writes nothing)."""
    saved = tree_mod.load_section(results, decisions_path or results / DECISIONS_FILE)
    if saved is not None:
        return saved
    missing = (
        f"no `{DECISIONS_FILE}` in the results folder: the rule tree needs the learned manager's "
        "decisions with full observations"
    )
    return tree_mod.distil(decisions, seed, missing=missing).section


def _across_section(per_draw: list[dict[str, pd.DataFrame]]) -> tuple[dict, dict]:
    """Several draws: the across-draw numbers of Fig 3 and Figs 5-8 (``analysis.across``), and the
    probability that the learned manager beats each baseline."""
    section: dict[str, Any] = {
        "settings": {grid: _records(across.settings_table(per_draw, grid)) for grid in (WEIGHT_GRID, COSTS_GRID)}
    }
    try:
        section["managers"] = _records(across.managers_table(per_draw))
        rows = across.improvement(per_draw)
    except ValueError:  # a draw without games.csv: no manager to compare
        section["managers"], rows = [], []
    improvement = {
        "better": "lower score (scores are losses): P(learned better than Y) = P(learned's draw mean < Y's)",
        "kind": stats.POI_KIND,
        "rows": _clean(rows),
        "reading": across.improvement_reading(rows),
    }
    return section, improvement


def build_report(
    results: str | os.PathLike,
    tables: dict[str, pd.DataFrame],
    decisions: dict | None = None,
    figure_paths=(),
    seed: int = 0,
    decisions_path: str | os.PathLike | None = None,
) -> dict:
    """The report's content as one JSON-ready dict (the markdown renders exactly this). It reads
    and fits nothing new but for a rule tree with no saved fit (``_tree_section``)."""
    results = Path(results)
    content: dict[str, Any] = {
        "results": display_path(results),
        "sources": sorted(figs.TABLES[name][0] if name in figs.TABLES else f"{name}.json" for name in tables)
        + ([DECISIONS_FILE] if decisions is not None else []),
        "score_convention": "every number is a loss: score = regret + w * cost, lower is better",
        "figures": {Path(p).stem: os.path.relpath(p, results) for p in figure_paths if Path(p).suffix == ".png"},
    }
    per_draw = draws_mod.split(tables)  # one draw: the study's own tables
    tables = per_draw[0]  # the sections before the claims describe draw 0
    games, steps = tables.get("games"), tables.get("steps")
    summary, option_by_step = tables.get("summary"), tables.get("option_by_step")

    content["managers"] = _managers_table(games) if games is not None else None
    content["sweep_scores"] = _sweep_scores(summary)
    content["resource_values"] = _clean(claims_mod.resource_values(games))
    content["static"] = {
        "by_manager": _records(shares_by_manager(steps)) if steps is not None else None,
        **{grid: _records(t) for grid, t in shares_by_setting(summary, option_by_step).items()},
    }
    main = None
    if steps is not None and (steps["manager"] == "learned").any():
        main = phases_mod.segment_phases(phases_mod.counts_from_steps(steps)).to_dict()
    settings = []
    if option_by_step is not None:
        for item in phases_mod.phases_per_setting(option_by_step):
            split = item.pop("split")
            settings.append(
                {
                    **item,
                    "label": _setting_label(item["grid"], item["w"], item["vision_cost"], item["comm_cost"]),
                    **split.to_dict(),
                }
            )
    content["phases"] = {"criterion": phases_mod.CRITERION, "main": _clean(main), "settings": _clean(settings)}
    saved_at = Path(decisions_path) if decisions_path is not None else None
    content["tree"] = _clean(_tree_section(results, decisions, seed, saved_at))
    content["resource_value"] = _clean(resource_value.tier1_section(results))
    content["resource_value_draws"] = _clean(resource_value.across_draws(results, content["resource_value"]))
    # Claims across the study's draws (one draw: today's single study); each draw's own verdicts beside.
    content["draws"] = len(per_draw)
    content["claims"] = [c.to_dict() for c in claims_mod.judge_claims(per_draw)]
    if len(per_draw) > 1:
        content["claims_per_draw"] = [[c.status for c in claims_mod.check_claims(d)] for d in per_draw]
        content["across_draws"], content["improvement"] = _across_section(per_draw)
    content["budget"] = _clean(budget_mod.budget_section(per_draw))
    content["units"] = _clean(units_section(tables, decisions, seed))
    content["thresholds"] = {
        "claims": claims_mod.THRESHOLDS,
        "phases": {
            "MAX_PHASES": phases_mod.MAX_PHASES,
            "MIN_SHIFT": phases_mod.MIN_SHIFT,
            "MIN_PHASE_STEPS": phases_mod.MIN_PHASE_STEPS,
            "DOMINANT_MIN_SHARE": phases_mod.DOMINANT_MIN_SHARE,
        },
        "tree": {"depth_rule": DEPTH_RULE},
    }
    content = _clean(content)
    content["tables"] = tables_mod.files(tables_mod.paper_tables(content))  # what write_report writes
    return content


# ---------------------------------------------------------------- markdown


def fmt(value: Any) -> str:
    """How every number appears in report.md: 4 significant digits; missing as "–"."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, np.integer)):
        return str(value)
    if isinstance(value, (float, np.floating)):
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


def md_table(records: list[dict], columns: list[str], headers: list[str] | None = None) -> str:
    headers = headers or columns
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(fmt(r.get(c)) for c in columns) + " |" for r in records]
    return "\n".join(lines)


def _figure(content: dict, name: str) -> list[str]:
    path = content["figures"].get(name)
    if path is None:
        return [f"*{FIGURE_TITLES[name]}: not drawn (its CSV is absent).*", ""]
    return [f"![{FIGURE_TITLES[name]}]({path})", ""]


SHARES = [f"share_{o}" for o in OPTIONS]
RESOURCE = [f"resource_{o}" for o in RESOURCE_OPTIONS]


def per_draw_table(claims: list[dict], per_draw: list[list[str]]) -> str:
    """Claim x draw: the across-draw verdict, then each draw's own, then how many draws pass."""
    header = ["claim", "across draws", *(f"draw {d}" for d in range(len(per_draw))), "draws passing"]
    rows = [
        [
            str(c["id"]),
            c["status"],
            *(draw[i] for draw in per_draw),
            f"{sum(d[i] == 'pass' for d in per_draw)}/{len(per_draw)}",
        ]
        for i, c in enumerate(claims)
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join([*lines, *("| " + " | ".join(r) + " |" for r in rows)])


def claims_table(claims: list[dict]) -> str:
    """The claims table of report.md (``check_claims``' dicts)."""
    return md_table(claims, ["id", "status", "text", "numbers"], ["claim", "result", "claim text", "deciding numbers"])


def managers_table(managers: list[dict]) -> str:
    """The Fig 3 managers table of report.md (``_managers_table``' rows)."""
    rows = [
        {
            **r,
            "name": MANAGER_LABELS.get(r["manager"], r["manager"]),
            "diff": "–"
            if r.get("diff_learned") is None
            else f"{fmt(r['diff_learned'])} [{fmt(r['diff_learned_ci_low'])}, {fmt(r['diff_learned_ci_high'])}]",
        }
        for r in managers
    ]
    return md_table(
        rows,
        ["manager", "games", "regret", "cost", "weighted_cost", "score", "score_ci95", "diff"],
        [
            "manager",
            "games",
            "regret",
            "cost (unweighted)",
            "w × cost",
            "score",
            "score CI",
            "score − learned [95% CI]",
        ],
    )


def improvement_section(content: dict) -> list[str]:
    """Several draws: P(learned better) against each baseline, with its CI and a reading, and the
    performance profiles."""
    improvement = content.get("improvement") or {}
    out = ["### Probability of improvement across draws", ""]
    rows = improvement.get("rows") or []
    if not rows:
        return [*out, "*games.csv of every draw is needed to compare the managers across draws.*", ""]
    out += [
        f"{improvement['better']}: rliable's probability of improvement over each draw's mean score on the "
        f"held-out games (every pair of draws compared, ties counting half); CI: {improvement['kind']}. "
        "Figs 3-8 are drawn across draws; the tables of the sections below describe draw 0, and "
        f"`{tables_mod.FOLDER}/` holds the across-draw numbers.",
        "",
        md_table(
            [
                {
                    **r,
                    "p": f"{fmt(r['p_learned_better'])} [{fmt(r['ci_low'])}, {fmt(r['ci_high'])}]",
                    "learned": ", ".join(fmt(v) for v in r["learned_draw_means"]),
                    "other": ", ".join(fmt(v) for v in r["baseline_draw_means"]),
                }
                for r in rows
            ],
            ["baseline", "p", "learned", "other"],
            ["baseline Y", "P(learned better than Y) [95% CI]", "learned score per draw", "Y's score per draw"],
        ),
        "",
        f"Reading: {improvement['reading']}.",
        "",
    ]
    return out + _figure(content, "fig_profiles") if "fig_profiles" in content["figures"] else out


def tables_section(content: dict) -> list[str]:
    """The paper-ready tables written beside this report."""
    paths = content.get("tables") or []
    if not paths:
        return []
    draws = content.get("draws", 1)
    what = "the across-draw numbers (mean over draws and its band)" if draws > 1 else "this study's numbers"
    return [
        "## Paper-ready tables",
        "",
        f"The claims and Figs 3, 5-8 as CSV and LaTeX (booktabs), with {what}:",
        "",
        *(f"- [`{p}`]({p})" for p in paths),
        "",
    ]


def render_markdown(content: dict) -> str:
    out = [
        f"# rayso heuristics report: `{content['results']}`",
        "",
        f"Read: {', '.join(content['sources']) or 'nothing'}. Score convention: {content['score_convention']}.",
        "",
    ]

    out += [
        "## Claims of the paper (design.md §6)",
        "",
        "Verdicts: **pass** (every condition decided for the claim), **fail** (a condition decided "
        "against it, or a setting it needs errored or missing), **not decidable** (a CI that contains "
        "its limit, shown with the CI that is too wide, or absent data); not decidable is never a pass. "
        "Managers are compared on the same held-out seeds: paired per-game differences, mean "
        f"[95% CI]; CIs: {content['thresholds']['claims']['CI']}. Thresholds are the `CLAIM*` "
        f"constants of `{claims_mod.__name__.replace('.', '/')}.py` (listed at the end).",
        "",
    ]
    draws = content.get("draws", 1)
    if draws > 1:
        out += [
            f"**{draws} training draws.** Each verdict below reads the across-draw CI (the mean over draws, "
            "a stratified bootstrap over draws and their games); the IQM and each draw's own value are shown "
            "beside it, and each draw's own verdict in the table after it. Figs 3–8 and `tables/` are across "
            "draws; the tables of option shares, phases, the rule tree and the resources' value describe draw 0.",
            "",
        ]
    out += [claims_table(content["claims"]), ""]
    if draws > 1:
        out += [per_draw_table(content["claims"], content["claims_per_draw"]), ""]
        out += improvement_section(content)

    out += ["### Claim 7: what each resource is worth against its price", ""]
    values = content.get("resource_values")
    if not values:
        out += ["*games.csv lacks the static managers always_none/vision/comm/both.*", ""]
    else:
        out += [
            "From the Figs 3-4 games of the static schemes: value(o) = regret(always none) - "
            "regret(always o), paired per game, mean [95% bootstrap CI]; price(o) = max_steps × c(o) "
            "(the cost of an always-o game). Judged: value >= 0.5 price for vision and both; "
            "communication is shown.",
            "",
        ]
        rows = [
            {**r, "value_ci": f"{fmt(r['value'])} [{fmt(r['value_ci_low'])}, {fmt(r['value_ci_high'])}]"}
            for r in values
        ]
        out += [
            md_table(
                rows,
                ["option", "value_ci", "price", "value_over_price", "limit", "verdict"],
                ["option", "value [95% CI]", "price", "value / price", "0.5 × price", "verdict"],
            ),
            "",
        ]

    out += ["## Managers (Fig 3)", ""]
    out += _figure(content, "fig3_scores")
    if content["managers"] is None:
        out += ["*games.csv absent.*", ""]
    else:
        out += [
            "Means over games; CI = half-width of the 95% confidence interval of the mean "
            "(1.96 sd / sqrt(games)). `score − learned`: the paired per-game difference on the shared "
            "seeds, mean [95% bootstrap CI] (positive: the learned manager is better). `tree` is the "
            "distilled rule manager when games.csv has it.",
            "",
        ]
        out += [managers_table(content["managers"]), ""]

    out += budget_mod.render(content.get("budget"))
    out += resource_value.render(content.get("resource_value"))
    out += resource_value.render_across(content.get("resource_value_draws"))

    out += ["## Static heuristics: option shares", ""]
    static = content["static"]
    if static.get("by_manager"):
        out += [
            "Share of all steps of `steps.csv`, per manager:",
            "",
            md_table(static["by_manager"], ["manager", *SHARES]),
            "",
        ]
    for grid, fig_score, fig_share in (
        ("weight_ratio", "fig5_score_vs_w", "fig6_shares_vs_w"),
        ("costs", "fig7_score_vs_costs", "fig8_shares_vs_costs"),
    ):
        out += [f"### Grid `{grid}`", ""]
        out += _figure(content, fig_score) + _figure(content, fig_share)
        table = static.get(grid)
        if not table:
            out += [f"*no `{grid}` settings in summary.csv / option_by_step.csv.*", ""]
            continue
        scores = content.get("sweep_scores", {}).get(grid)
        if scores:
            ci = lambda r, m: f"{fmt(r.get(m + '_score'))} [{fmt(r.get(m + '_ci_low'))}, {fmt(r.get(m + '_ci_high'))}]"  # noqa: E731
            rows = [
                {
                    **r,
                    "learned": ci(r, "learned"),
                    "random": ci(r, "random"),
                    "diff": f"{fmt(r.get('diff_random'))} [{fmt(r.get('diff_random_ci_low'))}, "
                    f"{fmt(r.get('diff_random_ci_high'))}]",
                }
                for r in scores
            ]
            kinds = lambda key: " / ".join(sorted({str(r.get(key)) for r in scores if r.get(key)}))  # noqa: E731, B023
            learned_ci, random_ci = kinds("ci"), kinds("random_ci_kind")
            ci_text = (
                f"CI: {learned_ci}."
                if random_ci in ("", learned_ci)
                else f"CI: {learned_ci} (learned, learned − random); {random_ci} (random: every "
                "trial plays it on the same evaluation seeds, so its seeds agree exactly)."
            )
            out += [
                "Scores per setting, mean [95% CI]; `learned − random` is paired on the evaluation seeds. " + ci_text,
                "",
                md_table(
                    rows,
                    ["label", "seeds", "learned", "random", "diff"],
                    ["setting", "seeds", "learned score", "random score", "learned − random"],
                ),
                "",
            ]
        out += [
            f"Learned manager, mean over seeds (source: {table[0]['source']}); `resource_*` = "
            "share among the steps that used any resource.",
            "",
            md_table(table, ["w", "vision_cost", "comm_cost", "seeds", *SHARES, *RESOURCE]),
            "",
        ]

    phases = content["phases"]
    out += ["## Dynamic heuristics: phases of the mission", "", f"Criterion: {phases['criterion']}.", ""]
    out += _figure(content, "fig4_option_by_step")
    main = phases["main"]
    if main is None:
        out += ["*Main run: no learned-manager steps in steps.csv.*", ""]
    else:
        out += [
            f"**Main run (steps.csv):** {main['rule']}",
            "",
            f"beta = {fmt(main['penalty'])}; C(K) for K = 1..{len(main['cost_by_phases'])}: "
            + ", ".join(fmt(c) for c in main["cost_by_phases"]),
            "",
        ]
        rows = [
            {
                "start": p["start"],
                "end": p["end"],
                **{f"share_{o}": p["shares"][o] for o in OPTIONS},
                "dominant": ", ".join(p["dominant"]),
            }
            for p in main["phases"]
        ]
        out += [
            md_table(rows, ["start", "end", *SHARES, "dominant"], ["first step", "last step", *SHARES, "dominant"]),
            "",
        ]
    if phases["settings"]:
        out += [
            "**Per sweep setting (option_by_step.csv, seeds pooled):**",
            "",
            md_table(
                [{**s, "n": len(s["phases"])} for s in phases["settings"]],
                ["grid", "label", "seeds", "n", "rule"],
                ["grid", "setting", "seeds", "phases", "rule"],
            ),
            "",
        ]
    else:
        out += ["*Per setting: option_by_step.csv absent.*", ""]

    tree = content["tree"]
    out += ["## Rule tree distilled from the learned manager", ""]
    if "skipped" in tree:
        out += [f"*Skipped: {tree['skipped']}.*", ""]
    else:
        out += [
            f"{tree['decisions']} decisions; fidelity = agreement with the learned manager on "
            f"{tree['holdout_games']} held-out games (split by game; {tree['train_games']} games fit). "
            f"Depth rule: {tree['depth_rule']}. Chosen depth: **{tree['depth']}**. Majority-option "
            f"baseline: {fmt(tree['majority_fidelity'])}. Pickled as `{tree['tree_manager']}` "
            "(a `TreeManager`; evaluate it as manager `tree`).",
            "",
        ]
        if tree.get("forest_fidelity") is not None:
            out += [
                f"Ceiling: a random forest on the raw observation and t (not interpretable; same split) "
                f"reaches {fmt(tree['forest_fidelity'])} held-out fidelity. The gap between it and "
                "the tree is what the interpretable features and the depth limit cost; the gap "
                "above it is choice the state does not explain.",
                "",
            ]
        rows = [
            {"depth": int(d), "holdout": f, "train": tree["train_fidelity_by_depth"][d]}
            for d, f in tree["fidelity_by_depth"].items()
        ]
        out += [md_table(rows, ["depth", "holdout", "train"], ["depth", "held-out fidelity", "train fidelity"]), ""]
        out += ["```", tree["rules"].rstrip(), "```", ""]
        if content["managers"] and any(r["manager"] == "tree" for r in content["managers"]):
            out += ["The rule tree's score is in the managers table above (row `tree`).", ""]
        else:
            out += ["games.csv has no `tree` manager yet: evaluate the pickled tree to compare its score.", ""]

    out += render_units(content.get("units"), fmt, content["figures"].get("fig4_option_by_step_units"))
    out += tables_section(content)
    out += [
        "## Thresholds",
        "",
        "```",
        *(f"{k} = {v}" for k, v in content["thresholds"]["claims"].items()),
        *(f"{k} = {v}" for k, v in content["thresholds"]["phases"].items()),
        f"tree depth rule: {content['thresholds']['tree']['depth_rule']}",
        "```",
        "",
    ]
    return "\n".join(out)


# ---------------------------------------------------------------- files


def write_report(
    results_dir: str | os.PathLike,
    *,
    draw_figures: bool = True,
    decisions_path: str | os.PathLike | None = None,
    seed: int = 0,
) -> tuple[Path, Path]:
    """Build the report from whatever ``results_dir`` holds and write report.md and
    heuristics.json (and tree_manager.pkl when decisions are there), with the paper-ready tables
    (``analysis.tables``) beside them; returns the two paths."""
    results = Path(results_dir)
    tables = figs.load_results(results)
    decisions_path = results / DECISIONS_FILE if decisions_path is None else Path(decisions_path)
    decisions = load_decisions(decisions_path) if decisions_path.is_file() else None
    if not tables and decisions is None:
        names = ", ".join(f for f, _ in figs.TABLES.values())
        raise ValueError(f"`{results}` holds none of {names}, {DECISIONS_FILE}")
    if (results / TRIALS_FILE).is_file():
        tables["trials"] = load_trials(results / TRIALS_FILE)
    if decisions is not None and tree_mod.load_section(results, decisions_path) is None:
        tree_mod.save(results, tree_mod.distil(decisions, seed), decisions_path)  # the tree, fitted once
    if draw_figures:
        figure_paths = figs.draw_figures(results, tables)
    else:
        names = (*figs.FIGURES, *figs.TEAM_FIGURES, *figs.DRAW_FIGURES)
        figure_paths = [p for name in names if (p := results / "figures" / f"{name}.png").is_file()]
    content = build_report(results, tables, decisions, figure_paths, seed, decisions_path)
    tables_mod.write_tables(results, tables_mod.paper_tables(content))
    report = write_text(results / REPORT_FILE, render_markdown(content))
    data = write_json(results / JSON_FILE, content)
    return report, data


def main(args: argparse.Namespace) -> tuple[Path, Path]:
    """``rayso heuristics``: build the report from whatever ``args.results`` (default
    ``results/<profile>``) holds; draws the figures it links to."""
    results = Path(args.results) if args.results else Path("results") / args.profile
    report, data = write_report(results)
    print(report)
    print(data)
    return report, data
