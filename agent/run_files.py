"""The names of the files in a training run's directory: the one list the trainer writes and every reader
(the CLI, model selection, the evaluation service's runs API) looks for. Imports nothing, so a reader
never loads torch to know them.

A run directory holds ``config.json`` (:data:`CONFIG`), ``episodes.csv`` (:data:`METRICS`, see
:mod:`agent.metrics`), ``values.csv`` (:data:`VALUES`, :mod:`agent.value_log`), ``checkpoint.pt`` +
``replay.npz`` (:data:`CHECKPOINT`, :data:`REPLAY`: everything needed to resume), ``model.pt``
(:data:`MODEL`, the latest policy as a model file) and, with ``snapshot_every``,
``snapshots/model_EPISODES.pt`` (:data:`SNAPSHOTS`).
"""

CONFIG = "config.json"
METRICS = "episodes.csv"
VALUES = "values.csv"  # mean max-Q beside the discounted return per episode (agent.value_log)
CHECKPOINT = "checkpoint.pt"
REPLAY = "replay.npz"
MODEL = "model.pt"
SNAPSHOTS = "snapshots"  # model_EPISODES.pt every config.snapshot_every episodes
