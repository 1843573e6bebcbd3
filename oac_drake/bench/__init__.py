"""``oac-drake bench``: the cost of a control step, side by side, in one run.

:mod:`~oac_drake.bench.measure` takes the figures; :mod:`~oac_drake.bench.report`
turns one run's figures into rows (the JSON) and the Markdown table.
"""

from oac_drake.bench.measure import python_systems
from oac_drake.bench.report import BenchReport, run_bench

__all__ = ["BenchReport", "python_systems", "run_bench"]
