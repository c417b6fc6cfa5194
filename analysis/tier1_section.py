"""The report's Tier I section: what each resource is worth to the workers (design.md §7).

Reads ``tier1_eval.json`` of the workers the results were played with and renders its
resource-value table, priced at the study's costs (``manifest.json``'s ``env``); absent or older
files give None. The file lies beside a published study's results, or in the workers folder
``manifest.json``'s ``workers_checkpoint`` names (absolute, or relative to the working directory
or to the repository root, as ``rayso.common.io.recorded_folder`` resolves it).

A study of several draws adds the same table across its draws (``tier1_draws.csv``: each draw's
learned workers), each number the mean over draws with its band (``analysis.across.band``), and
each option's regret over the coordinating worker's: a scripted worker on the same held-out
games, so one number for every draw (draw 0's table holds it).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.across import band
from analysis.draws import DRAW
from rayso.common.io import csv_file, display_path, recorded_folder
from rayso.common.schema import MANIFEST_FILE, OPTIONS, TIER1_DRAWS_FILE
from rayso.tier1.resource_value import TIER1_EVAL, evaluation_file, format_table, repriced
from rayso.tier1.scripted import workers_name
from rayso.tier1.workers import MANIFEST


def _evaluation_path(results: Path, workers: str | os.PathLike | None) -> Path | None:
    """The tier1_eval.json the results were played with: the one beside a published study's
    results, else the one of ``workers`` (a Tier I checkpoint, or a published study's workers/)."""
    if (results / TIER1_EVAL).is_file():
        return results / TIER1_EVAL
    if not workers:
        return None
    folder = recorded_folder(workers, results, TIER1_EVAL) or recorded_folder(workers, results, MANIFEST)
    return evaluation_file(folder) if folder is not None else None


def tier1_workers_name(evaluation: dict) -> str:
    """The name of the workers' row of a ``tier1_eval.json`` (its Tier I config's mode)."""
    config = evaluation.get("config")
    tier1 = config.get("tier1") if isinstance(config, dict) else None
    return workers_name(tier1.get("mode", "") if isinstance(tier1, dict) else "")


def tier1_section(results: str | os.PathLike) -> dict[str, Any] | None:
    """``{"source", "workers", "games", "seed", "price", "rows"}`` or None (no manifest / no table);
    ``workers`` names the workers' row (``tier1_workers_name``)."""
    results = Path(results)
    try:
        manifest = json.loads((results / MANIFEST_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        manifest = {}
    if not isinstance(manifest, dict):
        manifest = {}
    path = _evaluation_path(results, manifest.get("workers_checkpoint"))
    if path is None:
        return None
    try:
        evaluation = json.loads(path.read_text())
        table = evaluation.get("resource_value")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    if not table or "rows" not in table:
        return None
    workers = tier1_workers_name(evaluation)
    return {"source": display_path(path), "workers": workers, **repriced(table, manifest.get("env"))}


def across_draws(results: str | os.PathLike, section: dict[str, Any] | None) -> dict[str, Any] | None:
    """The Tier I table across a study's draws (``tier1_draws.csv`` beside its results), priced as
    ``section`` (the study's table, draw 0's), or None for one draw. Per option: the learned
    workers' regret and value (mean over draws and band), value / price, the draws at which the
    option is worth its price, and regret over the coordinating worker's with its band."""
    path = csv_file(results, TIER1_DRAWS_FILE)
    if path is None or not section:
        return None
    frame = pd.read_csv(path)
    draws = sorted(frame[DRAW].unique())
    if len(draws) < 2:
        return None
    coordinated = section["rows"].get("coordinated", {}).get("regret", {})
    rows = []
    for option in OPTIONS:
        at = frame[frame["option"] == option].set_index(DRAW).loc[draws]
        regret, value = at["regret"].to_numpy(float), at["value"].to_numpy(float)
        row = {"option": option, "regret": band(regret).to_dict(), "regret_per_draw": regret.tolist()}
        if option in coordinated:
            row["over_coordinated"] = band(regret / coordinated[option]).to_dict()
        if option != "none":
            price = float(section["price"][option])
            worth = band(value)
            row.update(value=worth.to_dict(), value_per_draw=value.tolist(), price=price)
            row.update(value_over_price=worth.mean / price, draws_worth_price=int((value >= price).sum()))
        rows.append(row)
    kind = rows[0]["regret"]["ci"]
    return {
        "draws": len(draws),
        "draw_ids": [int(d) for d in draws],
        "source": display_path(path),
        "kind": kind,
        "rows": rows,
    }


def render(section: dict[str, Any] | None) -> list[str]:
    """Markdown lines of the section (a note when the table is absent)."""
    out = ["## Tier I: what the resources are worth to the workers", ""]
    if not section:
        return out + ["*No resource-value table: the workers' tier1_eval.json is absent or predates it.*", ""]

    out += [
        f"Mean episode regret of each set of workers under each static option on {section['games']} "
        f"held-out games (seeds {section['seed']}..; source `{section['source']}`). value = "
        "regret(none) − regret(option); price = max_steps × cost at this study's costs, what its "
        "manager pays over a game. "
        "`reference`: full-information assignment (a ceiling); `coordinated`: the masked "
        "coordinating worker (design.md §7)."
        + (f" `95% CI` rows: {section['ci']} of the row above (values paired per game)." if section.get("ci") else ""),
        "",
    ]
    return out + [format_table(section, markdown=True, workers=section.get("workers", "learned")), ""]


def render_across(across: dict[str, Any] | None) -> list[str]:
    """Markdown lines of the across-draw table (none for one draw)."""
    if not across:
        return []
    span = lambda b, f="{:.1f}": f"{f.format(b['mean'])} [{f.format(b['ci_low'])}, {f.format(b['ci_high'])}]"  # noqa: E731
    out = [
        f"### Across the {across['draws']} training draws",
        "",
        f"The learned workers of every draw (source `{across['source']}`), on the same held-out games: mean "
        f"over draws [{across['kind']}]. `worth its price`: the draws at which value >= price. "
        "`regret / coordinated`: the learned workers' regret over the masked coordinating worker's under the "
        "same option (a scripted worker, the same at every draw).",
        "",
        "| option | regret | value | price | value / price | worth its price | regret / coordinated |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in across["rows"]:
        cells = [r["option"], span(r["regret"])]
        if "value" in r:
            worth = f"{r['draws_worth_price']}/{across['draws']}"
            cells += [span(r["value"], "{:+.1f}"), f"{r['price']:.1f}", f"{r['value_over_price']:.2f}", worth]
        else:
            cells += ["", "", "", ""]
        cells.append(span(r["over_coordinated"], "{:.2f}") if "over_coordinated" in r else "")
        out.append("| " + " | ".join(cells) + " |")
    return out + [""]


__all__ = ["tier1_section", "across_draws", "render", "render_across"]
