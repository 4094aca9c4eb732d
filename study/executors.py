"""Where a study's jobs run: a local process pool (default: every core, one torch thread per job) or a Ray
cluster (``--ray ADDRESS``; Ray is an optional extra). Both hand back ``concurrent.futures.Future``\\ s, so
:mod:`study.schedule` has one code path."""

from __future__ import annotations

import os
from concurrent.futures import Future, ProcessPoolExecutor
from multiprocessing import get_context


def _one_torch_thread() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)


def local_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A pool of ``workers`` (default: the cores) fresh interpreters (``spawn``: no state forked from the
    parent), each with one torch thread."""
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_one_torch_thread)


class RayExecutor:
    """Jobs as Ray tasks of one CPU each. ``address``: a running cluster (``ray://HOST:10001`` or ``auto``);
    ``local_mode``: every task in this process (how the tests run it)."""

    def __init__(self, address: str | None = None, local_mode: bool = False, workers: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError("--ray needs Ray: pip install 'arena[ray]'") from None
        self._ray = ray
        ray.init(address=address, local_mode=local_mode, num_cpus=None if address else workers,
                 include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)

    def submit(self, fn, *args) -> Future:
        return self._ray.remote(num_cpus=1)(fn).remote(*args).future()

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        self._ray.shutdown()

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()
