"""Many trials at once: the names the trials command and the operator loop import.

The executor layer (:mod:`.executor`) runs them: in this process, on the local process pool
or on a Dask cluster. This module keeps the old import path working.
"""

from __future__ import annotations

from .executor import Cluster, OnResult, SeriesOutcome, parse_cluster, run_series

__all__ = ["Cluster", "OnResult", "SeriesOutcome", "parse_cluster", "run_series"]
