"""Batches of gray-box fits: task grids, executors, resumable persistence, outputs.

>>> from bikeopt.batch import ExecutorSpec, expand, run_batch
>>> from bikeopt.estimation import load_problem_file
>>> tasks = expand(load_problem_file("problems/vdrop_lateral.py"))        # doctest: +SKIP
>>> summary = run_batch(tasks, "results/runs/vdrop_lateral", ExecutorSpec(workers=2),
...                     resume=True)                                      # doctest: +SKIP
"""

from bikeopt.batch.executors import ExecutorSpec
from bikeopt.batch.runner import BatchSummary, run_batch
from bikeopt.batch.store import TaskStore, result_digest
from bikeopt.batch.tasks import Task, expand

__all__ = ["BatchSummary", "ExecutorSpec", "Task", "TaskStore", "expand", "result_digest",
           "run_batch"]
