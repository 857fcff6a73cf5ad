"""Analysis of ``runs/`` trees: loading (:mod:`.load`), the thesis's tables (:mod:`.tables`)
and figures (:mod:`.figures`); ``python -m mapexplore.analysis`` runs the notebook."""

from mapexplore.analysis.load import NoRunsError, Runs, load_runs

__all__ = ["NoRunsError", "Runs", "load_runs"]
