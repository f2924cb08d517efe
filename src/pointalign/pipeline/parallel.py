"""Running independent jobs of a plain function: here, in local processes, or on a Dask cluster.

Each runner yields (index, result) as jobs finish; callers put results back in input order, so the
outcome does not depend on which runner, or how many workers, ran them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import Any


def local_runner(jobs: int) -> Callable[[Callable[[Any], Any], list[Any]], Iterator[tuple[int, Any]]]:
    def run(function: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
        if jobs <= 1 or len(items) <= 1:
            for i, item in enumerate(items):
                yield i, function(item)
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn, not fork: a forked BLAS or OpenMP runtime can deadlock in the child
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(items)), mp_context=context) as pool:
            futures = {pool.submit(function, item): i for i, item in enumerate(items)}
            for future in as_completed(futures):
                yield futures[future], future.result()

    return run


def dask_runner(address: str) -> Callable[[Callable[[Any], Any], list[Any]], Iterator[tuple[int, Any]]]:
    def run(function: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
        from ..errors import InputError, MissingDependencyError

        try:
            from distributed import Client, as_completed
        except ImportError:
            raise MissingDependencyError("--scheduler needs Dask: pip install 'pointalign[distributed]'") from None
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc})") from None
        try:
            futures = [
                client.submit(function, item, pure=False, key=f"pointalign-job-{i}-{os.getpid()}")
                for i, item in enumerate(items)
            ]
            index = {future.key: i for i, future in enumerate(futures)}
            for future in as_completed(futures):
                yield index[future.key], future.result()
        finally:
            client.close()

    return run
