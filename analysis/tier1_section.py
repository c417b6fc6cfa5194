"""The report's Tier I section: what each resource is worth to the workers (design.md §7).

Reads ``tier1_eval.json`` of the workers the results were played with (``manifest.json``'s
``workers_checkpoint``) and renders its resource-value table, priced at the study's costs
(``manifest.json``'s ``env``); absent or older files give None.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from rayso.common.io import display_path
from rayso.tier1.resource_value import evaluation_file, format_table, repriced


def tier1_section(results: str | os.PathLike, workers: str | os.PathLike | None = None) -> dict[str, Any] | None:
    """``{"source", "games", "seed", "price", "rows"}`` or None (no manifest / no table)."""
    results = Path(results)
    try:
        manifest = json.loads((results / "manifest.json").read_text())
    except (OSError, json.JSONDecodeError):
        manifest = {}
    if not isinstance(manifest, dict):
        manifest = {}
    if workers is None:
        workers = manifest.get("workers_checkpoint")
    if not workers:
        return None
    path = evaluation_file(workers)
    if path is None:
        return None
    try:
        table = json.loads(path.read_text()).get("resource_value")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    if not table or "rows" not in table:
        return None
    return {"source": display_path(path), **repriced(table, manifest.get("env"))}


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
    return out + [format_table(section, markdown=True), ""]


__all__ = ["tier1_section", "render"]
