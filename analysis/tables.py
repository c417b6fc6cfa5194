"""Paper-ready tables: the report's numbers as CSV and LaTeX (booktabs), beside report.md.

Each table is built from the report's content (``analysis.report.build_report``), so it shows the
numbers report.md shows: the claims as judged (one row per judged condition or premise: its mean,
CI, IQM over draws, comparison, limit and how many draws pass it alone), Fig 3 (manager x mean
score [CI]), Figs 5 and 7 (the learned and random manager's score at each setting of the w grid
and of the costs grid) and Figs 6 and 8 (the learned manager's option shares at each setting).
One draw: the single draw's numbers, with the CIs over games the report gives (Fig 3: the
normal-approximation CI of its error bars). Several draws: the across-draw numbers of
``analysis.across`` (mean over draws and its band).

Written by ``write_tables`` into ``<results>/tables/<name>.csv`` and ``<name>.tex`` (atomically,
``rayso.common.io``): the CSV at full precision (6 significant digits), the LaTeX a ``tabular``
with ``\\toprule``, ``\\midrule`` and ``\\bottomrule`` (the ``booktabs`` package), numbers at 4
significant digits, text escaped for LaTeX.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import pandas as pd

from rayso.common.io import write_csv, write_text
from rayso.common.schema import COSTS_GRID, OPTIONS, RESOURCE_OPTIONS, WEIGHT_GRID

FOLDER = "tables"
NAMES = ("claims", "fig3", "fig5", "fig6", "fig7", "fig8")
CAPTIONS = {
    "claims": "The paper's claims as judged: each judged condition (and premise) with its CI.",
    "fig3": "Fig 3: mean score per manager (a loss, lower is better) with its 95% CI.",
    "fig5": "Fig 5: learned and random manager's score at each weight ratio w.",
    "fig6": "Fig 6: learned manager's option shares at each weight ratio w.",
    "fig7": "Fig 7: learned and random manager's score at each cost pair.",
    "fig8": "Fig 8: learned manager's option shares at each cost pair (resource_*: among resource steps).",
}
# LaTeX's special characters (and the comparisons, which text mode would set as other glyphs),
# each with what stands for it; replaced in one pass, so no replacement is escaped again.
_LATEX = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<=": r"$\leq$",
    ">=": r"$\geq$",
    "<": r"$<$",
    ">": r"$>$",
}
_LATEX_RE = re.compile("|".join(re.escape(k) for k in sorted(_LATEX, key=len, reverse=True)))


# ---------------------------------------------------------------- the tables


def claims_frame(claims: list[dict]) -> pd.DataFrame:
    """One row per judged condition or premise of each claim (shown conditions are left out: they
    decide nothing); a claim its tables could not judge at all is one row with its reason."""
    rows = []
    for c in claims:
        conditions = (c.get("details") or {}).get("conditions") or {}
        decided = [j for j in conditions.values() if j.get("role") != "shown"]
        if not decided:
            rows.append({"claim": c["id"], "verdict": c["status"], "condition": c.get("numbers", "")})
            continue
        for j in decided:
            own = j.get("draw_verdicts") or ([j["verdict"]] if j.get("mean") is not None else [])
            rows.append(
                {
                    "claim": c["id"],
                    "verdict": c["status"],
                    "condition": j["label"],
                    "role": j["role"],
                    "mean": j.get("mean"),
                    "ci_low": j.get("ci_low"),
                    "ci_high": j.get("ci_high"),
                    "iqm": j.get("iqm"),
                    "comparison": j["op"],
                    "limit": j["limit"],
                    "condition_verdict": j["verdict"],
                    "draws_passing": f"{sum(v == 'pass' for v in own)}/{len(own)}" if own else "",
                    "ci": j.get("ci", j.get("reason", "")),
                }
            )
    columns = ["claim", "verdict", "condition", "role", "mean", "ci_low", "ci_high", "iqm", "comparison", "limit",
               "condition_verdict", "draws_passing", "ci"]  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


def fig3_frame(content: dict) -> pd.DataFrame | None:
    """Manager x mean score [CI]."""
    across = content.get("across_draws")
    if across:
        rows = across.get("managers")  # none when a draw has no games.csv
        columns = ["manager", "draws", "games", "regret", "weighted_cost", "score", "score_ci_low", "score_ci_high"]
        return pd.DataFrame(rows)[[*columns, "ci"]] if rows else None
    managers = content.get("managers")
    if not managers:
        return None
    frame = pd.DataFrame(managers)
    return pd.DataFrame(
        {
            "manager": frame["manager"],
            "games": frame["games"],
            "regret": frame["regret"],
            "weighted_cost": frame["weighted_cost"],
            "score": frame["score"],
            "score_ci_low": frame["score"] - frame["score_ci95"],
            "score_ci_high": frame["score"] + frame["score_ci95"],
            "ci": "95% normal CI over games (1.96 sd / sqrt(games))",
        }
    )


def _settings(content: dict, grid: str) -> list[dict] | None:
    across = content.get("across_draws")
    return (across.get("settings") or {}).get(grid) if across else None


def scores_frame(content: dict, grid: str) -> pd.DataFrame | None:
    """Figs 5 / 7: per setting the learned and random score with their CIs (and, one draw, the
    paired learned - random difference)."""
    rows = _settings(content, grid)
    if rows is not None:
        frame = pd.DataFrame(rows)
        if frame.empty:
            return None
        wide = []
        for label, g in frame.groupby("label", sort=False):
            row: dict[str, Any] = {"setting": label, **{k: g[k].iloc[0] for k in ("w", "vision_cost", "comm_cost")}}
            row["draws"] = int(g["draws"].max())
            for _, r in g.iterrows():
                m = r["manager"]
                row.update(
                    {f"{m}_score": r["score"], f"{m}_ci_low": r["score_ci_low"], f"{m}_ci_high": r["score_ci_high"]}
                )
            row["ci"] = " / ".join(sorted(set(g["err_kind"])))
            wide.append(row)
        return pd.DataFrame(wide)
    scores = (content.get("sweep_scores") or {}).get(grid)
    if not scores:
        return None
    columns = ["label", "w", "vision_cost", "comm_cost", "seeds", "learned_score", "learned_ci_low",
               "learned_ci_high", "random_score", "random_ci_low", "random_ci_high", "diff_random",
               "diff_random_ci_low", "diff_random_ci_high", "ci"]  # fmt: skip
    frame = pd.DataFrame(scores).reindex(columns=columns)
    return frame.rename(columns={"label": "setting"})


def shares_frame(content: dict, grid: str) -> pd.DataFrame | None:
    """Figs 6 / 8: per setting the learned manager's option shares (Fig 8 also among the resource
    steps, as it draws them)."""
    shares = [f"share_{o}" for o in OPTIONS]
    rows = _settings(content, grid)
    if rows is not None:
        frame = pd.DataFrame(rows)
        if frame.empty:
            return None
        frame = frame[frame["manager"] == "learned"]
        out = frame[["label", "w", "vision_cost", "comm_cost", "draws", *shares]].rename(columns={"label": "setting"})
    else:
        table = (content.get("static") or {}).get(grid)
        if not table:
            return None
        frame = pd.DataFrame(table)
        frame["setting"] = [
            f"w={r['w']:g}" if grid == WEIGHT_GRID else f"c_v={r['vision_cost']:g}, c_c={r['comm_cost']:g}"
            for r in table
        ]
        out = frame[["setting", "w", "vision_cost", "comm_cost", "seeds", *shares]]
    out = out.reset_index(drop=True)
    if grid == COSTS_GRID:
        used = out[[f"share_{o}" for o in RESOURCE_OPTIONS]].sum(axis=1)
        for o in RESOURCE_OPTIONS:
            out[f"resource_{o}"] = out[f"share_{o}"].where(used > 0) / used.where(used > 0)
    return out


def paper_tables(content: dict) -> dict[str, pd.DataFrame]:
    """Every table the report's content allows, keyed by ``NAMES``."""
    built = {
        "claims": claims_frame(content.get("claims") or []),
        "fig3": fig3_frame(content),
        "fig5": scores_frame(content, WEIGHT_GRID),
        "fig6": shares_frame(content, WEIGHT_GRID),
        "fig7": scores_frame(content, COSTS_GRID),
        "fig8": shares_frame(content, COSTS_GRID),
    }
    return {name: frame for name, frame in built.items() if frame is not None and len(frame)}


def files(names) -> list[str]:
    """The paths, relative to the results folder, that ``write_tables`` writes for ``names``."""
    return [f"{FOLDER}/{name}.{ext}" for name in names for ext in ("csv", "tex")]


# ---------------------------------------------------------------- LaTeX


def latex_escape(text: Any) -> str:
    return _LATEX_RE.sub(lambda m: _LATEX[m.group(0)], str(text))


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "--"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return latex_escape(f"{value:.4g}")
    return latex_escape(value)


def to_latex(frame: pd.DataFrame, caption: str | None = None) -> str:
    """``frame`` as a booktabs ``tabular`` (numbers right-aligned, text left), preceded by its
    caption as a comment: a paper sets its own ``table`` float around it."""
    numeric = [pd.api.types.is_numeric_dtype(frame[c]) and not pd.api.types.is_bool_dtype(frame[c]) for c in frame]
    spec = "".join("r" if n else "l" for n in numeric)
    lines = [f"% {latex_escape(caption)}"] if caption else []
    lines += [rf"\begin{{tabular}}{{{spec}}}", r"\toprule"]
    lines.append(" & ".join(latex_escape(c) for c in frame.columns) + r" \\")
    lines.append(r"\midrule")
    for row in frame.itertuples(index=False):
        cells = [_cell(v.item() if hasattr(v, "item") else v) for v in row]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", ""]
    return "\n".join(lines)


def write_tables(results: str | os.PathLike, tables: dict[str, pd.DataFrame]) -> list[Path]:
    """Write each table as ``tables/<name>.csv`` and ``tables/<name>.tex``; the paths written."""
    folder = Path(results) / FOLDER
    written = []
    for name, frame in tables.items():
        written.append(write_csv(folder / f"{name}.csv", frame))
        written.append(write_text(folder / f"{name}.tex", to_latex(frame, CAPTIONS.get(name))))
    return written
