"""Running independent jobs of a plain function: here, in local processes, or on a Dask cluster.

A runner is called with (function, items), possibly several times, and yields (index, result) as jobs
finish; callers put results back in input order, so the outcome does not depend on which runner, or how
many workers, ran them. ``close()`` releases the workers (the pool or the client lives across calls).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import Any


class LocalRunner:
    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self._pool: Any = None

    def __call__(self, function: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
        if self.jobs <= 1 or len(items) <= 1:
            for i, item in enumerate(items):
                yield i, function(item)
            return
        from concurrent.futures import ProcessPoolExecutor, as_completed

        if self._pool is None:
            import multiprocessing

            # spawn, not fork: a forked BLAS or OpenMP runtime can deadlock in the child
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=multiprocessing.get_context("spawn"))
        futures = {self._pool.submit(function, item): i for i, item in enumerate(items)}
        for future in as_completed(futures):
            yield futures[future], future.result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None


class DaskRunner:
    def __init__(self, address: str) -> None:
        self.address = address
        self._client: Any = None
        self._calls = 0

    def __call__(self, function: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
        from ..errors import InputError, MissingDependencyError

        try:
            from distributed import Client, as_completed
        except ImportError:
            raise MissingDependencyError("--scheduler needs Dask: pip install 'pointalign[distributed]'") from None
        if self._client is None:
            try:
                self._client = Client(self.address, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--scheduler {self.address}: cannot reach the Dask scheduler ({exc})") from None
        self._calls += 1
        futures = [
            self._client.submit(function, item, pure=False, key=f"pointalign-job-{self._calls}-{i}-{os.getpid()}")
            for i, item in enumerate(items)
        ]
        index = {future.key: i for i, future in enumerate(futures)}
        for future in as_completed(futures):
            yield index[future.key], future.result()

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
