"""``faceedit batch``: the engine's operations over a folder or a CSV manifest of photos, in local
worker processes or on a Dask cluster, resumable (no Qt here; the CLI only parses and calls).

``read_source`` -> jobs; ``run_batch(jobs, out, BatchOptions(...))`` -> ``BatchSummary``; the
operations are the registry ``operations.OPERATIONS``."""

from faceedit.batch.operations import OPERATIONS, BatchOptions, parse_operations
from faceedit.batch.records import COLUMNS, RUN_COLUMNS, read_results
from faceedit.batch.runner import BatchSummary, Progress, run_batch
from faceedit.batch.source import Job, read_source

__all__ = ["OPERATIONS", "BatchOptions", "parse_operations", "COLUMNS", "RUN_COLUMNS", "read_results",
           "BatchSummary", "Progress", "run_batch", "Job", "read_source"]
