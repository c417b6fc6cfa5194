"""The tables of docs/scaling.md: one row per published study, each row from the study's own files.

``python -m analysis.scaling docs/results/quick docs/results/quick_n6 ...`` prints three markdown
tables, one row per study in the order given, each study read as its report reads it:

- **workers**: the learned workers' regret under each static option on the held-out Tier I games
  and what each resource is worth (value = regret(none) - regret(option)), the price the study's
  manager pays for it over a game, and the regret under `both` over the scripted coordinating
  worker's (the scaling target is at most 1.5). A study of several draws gives the mean over its
  draws (``analysis.tier1_section.across_draws``), with the draws at which each resource is worth
  its price; one draw gives that draw's table.
- **managers**: each manager's mean score at the default setting (the Figs 3-4 evaluation), the
  mean over draws (``analysis.across.managers_table``), and claim 1's deciding number, learned -
  the best static scheme or random, with its CI (over draws and games for several draws, over
  games for one).
- **claims**: each claim's verdict as the study's report judged it (its ``heuristics.json``:
  across draws for several), and for several draws how many draws pass it judged alone.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from analysis import across
from analysis import claims as claims_mod
from analysis import draws as draws_mod
from analysis import figures as figs
from analysis.report import JSON_FILE, load_trials
from analysis.tier1_section import across_draws, tier1_section
from rayso.common.schema import MANIFEST_FILE, OPTIONS, STATIC_MANAGERS, TRIALS_FILE
from rayso.tier1.scripted import SCRIPTED, workers_name

RESOURCES = OPTIONS[1:]  # vision, comm, both
MANAGERS = ("learned", *STATIC_MANAGERS, "random")
CLAIM1 = "claim1.learned_minus_best"


def _workers(config: dict) -> str:
    """How a study's workers are built, in the words of its Tier I config."""
    tier1, ddpg = config.get("tier1", {}), config.get("ddpg", {})
    if tier1.get("mode") in SCRIPTED:
        return workers_name(tier1["mode"])
    if ddpg.get("encoder") == "set":
        pool, features = ddpg.get("entity_pool") or "mean", ddpg.get("entity_features") or "position"
        return f"shared, sets ({pool}{', relational' if features == 'relational' else ''})"
    kind = "shared" if tier1.get("shared") else "independent"
    return kind + (", central critic" if ddpg.get("centralised_critic") else "")


def study(folder: str | Path) -> dict[str, Any]:
    """One study's row of each table (a dict of plain numbers; the module docstring's rules)."""
    folder = Path(folder)
    manifest = json.loads((folder / MANIFEST_FILE).read_text())
    config = json.loads((folder / "tier1_eval.json").read_text()).get("config", {})
    tables = figs.load_results(folder)
    if (folder / TRIALS_FILE).is_file():
        tables["trials"] = load_trials(folder / TRIALS_FILE)
    per_draw = draws_mod.split(tables)
    row: dict[str, Any] = {
        "study": folder.name,
        "n": int(manifest["env"]["num_agents"]),
        "draws": len(per_draw),
        "workers": _workers(config),
    }
    section = tier1_section(folder)
    if section:
        row["price"] = {o: float(section["price"][o]) for o in RESOURCES}
        several = across_draws(folder, section)
        if several:
            by = {r["option"]: r for r in several["rows"]}
            row["regret"] = {o: by[o]["regret"]["mean"] for o in OPTIONS}
            row["value"] = {o: by[o]["value"]["mean"] for o in RESOURCES}
            row["worth"] = {o: by[o]["draws_worth_price"] for o in RESOURCES}
            row["over_coordinated"] = by["both"].get("over_coordinated", {}).get("mean")
        else:
            learned = section["rows"]["learned"]["regret"]
            coordinated = section["rows"].get("coordinated", {}).get("regret", {})
            row["regret"] = {o: float(learned[o]) for o in OPTIONS}
            row["value"] = {o: row["regret"]["none"] - row["regret"][o] for o in RESOURCES}
            row["worth"] = {o: int(row["value"][o] >= row["price"][o]) for o in RESOURCES}
            row["over_coordinated"] = learned["both"] / coordinated["both"] if "both" in coordinated else None
    scores = across.managers_table(per_draw).set_index("manager")["score"]
    row["scores"] = {m: float(scores[m]) for m in MANAGERS if m in scores.index}
    # The claims as the study's report judged them (its heuristics.json; the docs tests check
    # the report against the study's CSVs), each draw alone too for several.
    heuristics = json.loads((folder / JSON_FILE).read_text())
    judged = heuristics["claims"]
    row["claims"] = {c["id"]: c["status"] for c in judged}
    best = judged[0]["details"].get("conditions", {}).get(CLAIM1, {})
    row["claim1"] = {k: best[k] for k in ("mean", "ci_low", "ci_high")} if "mean" in best else None
    if len(per_draw) > 1:
        alone = heuristics["claims_per_draw"]
        passing = [sum(a[i] == claims_mod.PASS for a in alone) for i in range(len(judged))]
        row["draws_passing"] = {c["id"]: n for c, n in zip(judged, passing)}
    return row


def _num(x: float | None, fmt: str = "{:.1f}") -> str:
    return fmt.format(x) if x is not None else ""


def render(rows: Sequence[dict[str, Any]]) -> str:
    """The three tables (markdown), in the order of ``rows``."""
    out = [
        "| study | N | draws | workers | regret none / vision / comm / both | value vision / comm / both "
        "| price vision / comm / both | worth its price (draws) | both / coordinated |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "regret" not in r:
            continue
        cells = [
            r["study"],
            str(r["n"]),
            str(r["draws"]),
            r["workers"],
            " / ".join(_num(r["regret"][o]) for o in OPTIONS),
            " / ".join(_num(r["value"][o], "{:+.1f}") for o in RESOURCES),
            " / ".join(_num(r["price"][o], "{:.0f}") for o in RESOURCES),
            " / ".join(f"{r['worth'][o]}/{r['draws']}" for o in RESOURCES),
            _num(r["over_coordinated"], "{:.2f}"),
        ]
        out.append("| " + " | ".join(cells) + " |")
    out += ["", "| study | N | draws | " + " | ".join(MANAGERS) + " | learned − best [CI] |"]
    out.append("|---" * (4 + len(MANAGERS)) + "|")
    for r in rows:
        c1 = r["claim1"]
        gap = f"{c1['mean']:+.2f} [{c1['ci_low']:+.2f}, {c1['ci_high']:+.2f}]" if c1 else ""
        cells = [r["study"], str(r["n"]), str(r["draws"]), *(_num(r["scores"].get(m), "{:.2f}") for m in MANAGERS)]
        out.append("| " + " | ".join([*cells, gap]) + " |")
    ids = sorted({i for r in rows for i in r["claims"]})
    out += ["", "| claim | " + " | ".join(r["study"] for r in rows) + " |", "|---" * (1 + len(rows)) + "|"]
    for i in ids:
        cells = []
        for r in rows:
            passing = r.get("draws_passing")
            cells.append(r["claims"].get(i, "") + (f" ({passing[i]}/{r['draws']})" if passing else ""))
        out.append(f"| {i} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.scaling", description=__doc__.splitlines()[0])
    parser.add_argument("studies", nargs="+", help="published study folders (docs/results/<study>/), in row order")
    args = parser.parse_args(argv)
    for folder in args.studies:
        if not (Path(folder) / MANIFEST_FILE).is_file():
            print(f"error: `{folder}` is not a published study (no {MANIFEST_FILE})", file=sys.stderr)
            return 2
    sys.stdout.write(render([study(f) for f in args.studies]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
