"""``arena study``: every (algorithm, world, seed) trained, every model evaluated, and the statistics a
reviewer of the paper's DQN-vs-DDQN claim asks for, written as a report.

Modules: :mod:`study.spec` (what a study runs, stored with it), :mod:`study.jobs` (one training or one
evaluation, resumable, run in a worker), :mod:`study.executors` (a local process pool or a Ray cluster
behind one interface), :mod:`study.schedule` (the jobs in dependency order with a progress bar),
:mod:`study.analysis` (per-model and across-seed statistics, via rliable) and :mod:`study.report` (tables,
figures, ``report.md``).
"""
