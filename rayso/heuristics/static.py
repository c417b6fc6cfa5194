"""Static heuristics: how often the learned manager picks each option, per sweep setting.

One tidy table per grid (a row per setting, a column per variable): the four option shares
(mean over the setting's seeds) and, because Fig 8 and claim 6 read them that way, the three
resource options renormalised among the steps that used any resource (``resource_*``).
``summary.csv`` is the source when present (its ``share_*`` columns); otherwise the counts of
``option_by_step.csv`` are pooled over the steps of each seed and the seeds' shares averaged.
"""

from __future__ import annotations

import pandas as pd

from rayso.common.schema import COSTS_GRID, OPTIONS, RESOURCE_OPTIONS, SETTING_KEYS, SHARE_COLUMNS, WEIGHT_GRID
from rayso.heuristics.settings import aggregate_settings, manager_order, order_settings, resource_shares

GRIDS = (WEIGHT_GRID, COSTS_GRID)
STATIC_COLUMNS = (
    "grid",
    *SETTING_KEYS,
    "seeds",
    *SHARE_COLUMNS,
    *(f"resource_{o}" for o in RESOURCE_OPTIONS),
    "source",
)


def _with_resource_shares(table: pd.DataFrame) -> pd.DataFrame:
    renorm = resource_shares(table)
    for o in RESOURCE_OPTIONS:
        table[f"resource_{o}"] = renorm[o]
    return table


def shares_from_summary(summary: pd.DataFrame, grid: str, manager: str = "learned") -> pd.DataFrame:
    agg = aggregate_settings(summary, grid)
    table = agg[agg["manager"] == manager].reset_index(drop=True)
    table = _with_resource_shares(table.assign(source="summary.csv"))
    return table.loc[:, list(STATIC_COLUMNS)]


def shares_from_option_by_step(option_by_step: pd.DataFrame, grid: str, manager: str = "learned") -> pd.DataFrame:
    rows = option_by_step[(option_by_step["grid"] == grid) & (option_by_step["manager"] == manager)]
    out = []
    for key, g in rows.groupby(list(SETTING_KEYS), sort=False):
        # Mean over seeds of each seed's shares, as summary.csv's columns are averaged.
        per_seed = g.pivot_table(index="seed", columns="option", values="count", aggfunc="sum", fill_value=0).reindex(
            columns=list(OPTIONS), fill_value=0
        )
        per_seed = per_seed.div(per_seed.sum(axis=1), axis=0)
        row = dict(zip(SETTING_KEYS, key), grid=grid, seeds=len(per_seed))
        row.update({f"share_{o}": float(per_seed[o].mean()) for o in OPTIONS})
        out.append(row)
    table = order_settings(pd.DataFrame(out, columns=["grid", *SETTING_KEYS, "seeds", *SHARE_COLUMNS]), grid)
    table = _with_resource_shares(table.assign(source="option_by_step.csv"))
    return table.loc[:, list(STATIC_COLUMNS)].reset_index(drop=True)


def shares_by_setting(
    summary: pd.DataFrame | None = None, option_by_step: pd.DataFrame | None = None, manager: str = "learned"
) -> dict[str, pd.DataFrame]:
    """``{grid: table}`` for every grid with data; ``summary`` preferred over ``option_by_step``."""
    tables = {}
    for grid in GRIDS:
        table = None
        if summary is not None:
            table = shares_from_summary(summary, grid, manager)
        if (table is None or table.empty) and option_by_step is not None:
            table = shares_from_option_by_step(option_by_step, grid, manager)
        if table is not None and len(table):
            tables[grid] = table
    return tables


def shares_by_manager(steps: pd.DataFrame) -> pd.DataFrame:
    """Each manager's option shares over all steps of ``steps.csv``: a row per manager."""
    counts = pd.crosstab(steps["manager"], steps["option"]).reindex(columns=list(OPTIONS), fill_value=0)
    shares = counts.div(counts.sum(axis=1), axis=0)
    shares.columns = list(SHARE_COLUMNS)
    return shares.reindex(manager_order(shares.index)).rename_axis("manager").reset_index()
