"""Experiments and reports: figures and HTML pages of evolution runs, and the cross-task comparison of designs.

Entry points: `write_report(runs, out_dir)` (hexsitl report), `CompareConfig` / `compare` /
`resume_compare` / `write_compare_report` (hexsitl compare); the data behind every figure in
`hexsitl.reports.data` and `hexsitl.reports.compare_data`, statistics in
`hexsitl.reports.stats`. See docs/reports.md.
"""

from __future__ import annotations

from hexsitl.lazy import lazy_getattr

_LAZY = {
    "write_report": "hexsitl.reports.report",
    "ReportFiles": "hexsitl.reports.report",
    "CompareConfig": "hexsitl.reports.compare",
    "Design": "hexsitl.reports.compare",
    "compare": "hexsitl.reports.compare",
    "resume_compare": "hexsitl.reports.compare",
    "resolve_design": "hexsitl.reports.compare",
    "load_comparison": "hexsitl.reports.compare_data",
    "comparison_table": "hexsitl.reports.compare_data",
    "write_compare_report": "hexsitl.reports.compare_report",
    "mann_whitney": "hexsitl.reports.stats",
    "t_band": "hexsitl.reports.stats",
    "holm": "hexsitl.reports.stats",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr("hexsitl.reports", _LAZY, globals())
