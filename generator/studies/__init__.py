"""Studies on Dask: a function mapped over a grid or a random sample of points, every
finished chunk saved, a re-run computing only what is missing (docs/studies.md).

``spacegen sweep`` maps flights (:mod:`.flights`); :func:`run_study` maps any function::

    from generator import studies
    design = studies.make_sample(16, seed=1, rate=(0.8, 1.2), dip=(0.0, 2.0))
    outcome = studies.run_study(solve, design, out="starts.csv", workers=2)
    outcome.table          # pyarrow.Table: point, rate, dip, then solve's results

(``examples/ocp_multistart.py`` is a multi-start of the twisting-somersault OCP.)
"""

from generator.studies.cluster import dashboard, open_client
from generator.studies.grid import Design, Vary, make_grid, make_sample, parse_vary
from generator.studies.runner import Outcome, run, run_study
from generator.studies.table import write_table

__all__ = ["Design", "Vary", "make_grid", "make_sample", "parse_vary", "Outcome", "dashboard", "open_client", "run",
           "run_study", "write_table"]
