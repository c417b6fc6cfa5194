"""The report's Tier I section: what each resource is worth to the workers (design.md §7).

Reads ``tier1_eval.json`` of the workers the results were played with and renders its
resource-value table, priced at the study's costs (``manifest.json``'s ``env``); absent or older
files give None. The file lies beside a published study's results, or in the workers folder
``manifest.json``'s ``workers_checkpoint`` names (absolute, or relative to the working directory
or to the repository root, as ``rayso.common.io.recorded_folder`` resolves it).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from rayso.common.io import display_path, recorded_folder
from rayso.common.schema import MANIFEST_FILE
from rayso.tier1.resource_value import TIER1_EVAL, evaluation_file, format_table, repriced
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


def tier1_section(results: str | os.PathLike) -> dict[str, Any] | None:
    """``{"source", "games", "seed", "price", "rows"}`` or None (no manifest / no table)."""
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
