"""Comparing controllers: running many scenarios, tables, plots and reports."""

from oac_drake.analysis.compare import RunSpec, compare, run_one

__all__ = ["RunSpec", "compare", "run_one"]
