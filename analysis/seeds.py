"""One recipe at several Tier I training seeds -> one table (``rayso sweep --seeds N``).

Each seed is a whole study (its own workers, grids, evaluation and report) over the same Tier II
config, grids and held-out games. Per seed the table shows what the resources are worth to that
seed's workers on the Tier I held-out games (``tier1_eval.json``: mean [95% CI]) and the verdict
of each of the seven claims in that seed's own report (``heuristics.json``); per claim, how many
seeds pass it. Nothing is judged again here: a verdict is the report's, and "not decidable" is
not a pass.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from rayso.common.io import read_json, write_csv, write_text
from rayso.common.schema import OPTIONS
from rayso.tier1.resource_value import repriced

CLAIMS = tuple(range(1, 8))
TABLE_FILE = "seeds.csv"
REPORT_FILE = "README.md"


def seed_row(seed: int, results: str | os.PathLike, workers: str | os.PathLike) -> dict:
    """One seed's row: its workers' regret and resource values, and its claims' verdicts."""
    results, workers = Path(results), Path(workers)
    tier1 = read_json(workers / "tier1_eval.json")
    learned = tier1["resource_value"]["rows"]["learned"]
    claims = {c["id"]: c for c in read_json(results / "heuristics.json")["claims"]}
    row: dict = {"seed": seed, "study": results.name}
    # How the workers were trained: a seed fixes a run at one torch thread count (design.md §8.1)
    row["tier1_train_s"] = tier1.get("train_s", tier1.get("wall_s"))
    row["torch_threads"] = tier1.get("torch_threads")
    row.update({f"regret_{o}": learned["regret"][o] for o in OPTIONS})
    for o in OPTIONS[1:]:
        low, high = learned.get("value_ci", {}).get(o, (float("nan"), float("nan")))
        row.update({f"value_{o}": learned["value"][o], f"value_{o}_ci_low": low, f"value_{o}_ci_high": high})
    for i in CLAIMS:
        row[f"claim_{i}"] = claims[i]["status"] if i in claims else "missing"
        row[f"claim_{i}_numbers"] = claims[i]["numbers"] if i in claims else ""
    row["claims_passed"] = sum(row[f"claim_{i}"] == "pass" for i in CLAIMS)
    return row


def seeds_frame(studies: list[tuple[int, Path, Path]]) -> pd.DataFrame:
    """``studies``: (Tier I seed, results folder, Tier I checkpoint) per seed, in seed order."""
    return pd.DataFrame([seed_row(*s) for s in studies])


def majority(n: int) -> int:
    """Seeds a claim must pass at to count as robust: more than half (2 of 3)."""
    return n // 2 + 1


def _n(x, fmt: str) -> str:
    return "not recorded" if x is None or pd.isna(x) else fmt.format(x)


def _value(r: pd.Series, o: str) -> str:
    return f"{r[f'value_{o}']:+.1f} [{r[f'value_{o}_ci_low']:+.1f}, {r[f'value_{o}_ci_high']:+.1f}]"


def render(profile: str, frame: pd.DataFrame, price: dict[str, float]) -> str:
    n, need = len(frame), majority(len(frame))
    full = int((frame["claims_passed"] == len(CLAIMS)).sum())
    passing = {i: int((frame[f"claim_{i}"] == "pass").sum()) for i in CLAIMS}
    robust = full >= need and all(k >= need for k in passing.values())
    out = [
        f"# `{profile}` over {n} Tier I training seeds",
        "",
        f"One whole study per Tier I training seed ({', '.join(str(s) for s in frame['seed'])}): its own workers, then "
        "the same Tier II config, grids and held-out games. Verdicts are each seed's own report "
        "(pass / fail / not decidable; not decidable is not a pass).",
        "",
        f"**Seeds at 7/7: {full} of {n}. Claims passing at {need} or more of {n} seeds: "
        f"{sum(k >= need for k in passing.values())} of {len(CLAIMS)}.** "
        + (
            f"Robust by the rule used here (7/7 at {need} of {n} seeds and every claim at {need} of {n})."
            if robust
            else f"Not robust by the rule used here (7/7 at {need} of {n} seeds and every claim at {need} of {n})."
        ),
        "",
        "## What the resources are worth to each seed's workers",
        "",
        "Mean episode regret on the Tier I held-out games under each static option; value = regret(none) − "
        "regret(option), mean [95% bootstrap CI over games]; price = what the manager pays over a game.",
        "",
        "| seed | regret none | regret vision | regret comm | regret both | value vision | value comm | value both |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for _, r in frame.iterrows():
        values = [_value(r, o) for o in OPTIONS[1:]]
        out.append(
            f"| {r['seed']} | "
            + " | ".join(f"{r[f'regret_{o}']:.1f}" for o in OPTIONS)
            + " | "
            + " | ".join(values)
            + " |"
        )
    out.append("| price |  |  |  |  | " + " | ".join(f"{price[o]:.1f}" for o in OPTIONS[1:]) + " |")
    threads = [
        f"seed {r['seed']}: {_n(r['tier1_train_s'], '{:.0f} s')}"
        + (
            " (threads not recorded)"
            if pd.isna(r["torch_threads"])
            else f" at {r['torch_threads']:.0f} torch thread(s)"
        )
        for _, r in frame.iterrows()
    ]
    out += ["", "Tier I training time and threads: " + "; ".join(threads) + "."]
    out += [
        "",
        "## Claims per seed",
        "",
        "| seed | " + " | ".join(f"claim {i}" for i in CLAIMS) + " | passed |",
        "|---|" + "---|" * (len(CLAIMS) + 1),
    ]
    for _, r in frame.iterrows():
        out.append(
            f"| {r['seed']} | "
            + " | ".join(r[f"claim_{i}"] for i in CLAIMS)
            + f" | {r['claims_passed']}/{len(CLAIMS)} |"
        )
    out.append("| seeds passing | " + " | ".join(f"{passing[i]}/{n}" for i in CLAIMS) + f" | {full}/{n} at 7/7 |")
    out += ["", "## The deciding numbers", ""]
    for i in CLAIMS:
        out.append(f"**Claim {i}**")
        out.append("")
        for _, r in frame.iterrows():
            out.append(f"- seed {r['seed']}: {r[f'claim_{i}']}. {r[f'claim_{i}_numbers']}")
        out.append("")
    return "\n".join(out)


def write_seeds(out: str | os.PathLike, profile: str, studies: list[tuple[int, Path, Path]]) -> tuple[Path, Path]:
    """seeds.csv and README.md under ``out`` (atomically); returns their paths."""
    out = Path(out)
    frame = seeds_frame(studies)
    # What the study's manager pays: the workers' table at the study's costs (manifest.json's env).
    _, results, workers = studies[0]
    manifest = Path(results) / "manifest.json"
    env = read_json(manifest).get("env") if manifest.is_file() else None
    price = repriced(read_json(Path(workers) / "tier1_eval.json")["resource_value"], env)["price"]
    table = write_csv(out / TABLE_FILE, frame)
    report = write_text(out / REPORT_FILE, render(profile, frame, price) + "\n")
    return Path(table), Path(report)
