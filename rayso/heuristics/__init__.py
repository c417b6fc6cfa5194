"""Interpretation of the learned manager (paper §3.4, design.md §5), read from the results CSVs.

    settings.py  sweep rows -> one row per setting (mean over seeds, 95% CI), in plotting order
    static.py    option shares per sweep setting (static heuristics)
    phases.py    the mission split into phases with their dominant options (dynamic heuristics)
    tree.py      interpretable state features, a shallow rule tree and its fidelity, TreeManager

The claims and the report that read them live in ``analysis/`` (claims.py, report.py).
"""
