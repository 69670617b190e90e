"""Where evaluations run: in process, a process pool, or a dask.distributed cluster.

Every backend is a picklable callable ``(N, 3) gains -> (N,) fitness``. :class:`PoolEvaluator`
splits a population into chunks, submits one call per chunk to a ``concurrent.futures``-style
executor and joins the results in order, so the optimizer sees the same numbers whichever
executor ran them (the backends are deterministic per candidate).

- ``inline`` (default): :class:`InlineExecutor`, calls in this process, one chunk (the batch
  backend then steps the whole population as one batch).
- ``process``: ``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes.
- ``dask``: ``distributed.Client(scheduler).get_executor()`` (``--scheduler tcp://host:8786``).
"""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexlink_tuning.core import TuningError

__all__ = ["InlineExecutor", "PoolEvaluator", "make_executor"]


class InlineExecutor(cf.Executor):
    """A ``concurrent.futures.Executor`` that runs each call at ``submit`` in this thread."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        """Run ``fn(*args, **kwargs)`` now and return its completed future."""
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # delivered through the future, as a real executor does
            fut.set_exception(exc)
        return fut


def make_executor(
    kind: str = "inline", *, workers: int | None = None, scheduler: str | None = None
) -> tuple[cf.Executor, int, Callable[[], None]]:
    """Build an executor.

    Parameters
    ----------
    kind : {"inline", "process", "dask"}
        Executor type.
    workers : int, optional
        Worker processes (``process``; default 2) or chunks per population (``dask``; default
        the cluster's worker count).
    scheduler : str, optional
        dask scheduler address (``tcp://host:port``); required for ``dask``.

    Returns
    -------
    executor : concurrent.futures.Executor
        The executor.
    chunks : int
        How many chunks to split a population into.
    close : callable
        Shuts the executor (and a dask client) down.
    """
    if kind == "inline":
        ex = InlineExecutor()
        return ex, 1, ex.shutdown
    if kind == "process":
        n = 2 if workers is None else int(workers)
        if n < 1:
            raise TuningError(f"workers must be >= 1, got {n}")
        pool = cf.ProcessPoolExecutor(max_workers=n)
        return pool, n, pool.shutdown
    if kind == "dask":
        if not scheduler:
            raise TuningError("the dask executor needs a scheduler address (tcp://host:port)")
        from distributed import Client  # noqa: PLC0415 (optional, heavy)

        client = Client(scheduler)
        n = workers or max(1, len(client.scheduler_info().get("workers", {})))

        def close() -> None:
            client.close()

        return client.get_executor(), int(n), close
    raise TuningError(f"executor must be inline, process or dask, got {kind!r}")


class PoolEvaluator:
    """Evaluate populations through an executor in ``chunks`` ordered pieces.

    Parameters
    ----------
    backend : callable
        Picklable ``(n, 3) -> (n,)`` scorer (e.g. :class:`~flexlink_tuning.batch.BatchBackend`).
    executor : concurrent.futures.Executor
        Where the chunks run.
    chunks : int, optional
        Pieces per population (1: one call with the whole population).
    """

    def __init__(
        self,
        backend: Callable[[NDArray[np.float64]], NDArray[np.float64]],
        executor: cf.Executor,
        chunks: int = 1,
    ) -> None:
        if chunks < 1:
            raise TuningError(f"chunks must be >= 1, got {chunks}")
        self.backend = backend
        self.executor = executor
        self.chunks = int(chunks)
        self.calls = 0

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Score ``x`` (N, 3) and return (N,) fitness in the order of ``x``."""
        x = np.asarray(x, dtype=np.float64)
        pieces = [p for p in np.array_split(x, min(self.chunks, max(1, x.shape[0]))) if p.size]
        futures = [self.executor.submit(self.backend, p) for p in pieces]
        self.calls += len(futures)
        out = [np.asarray(f.result(), dtype=np.float64).reshape(-1) for f in futures]
        return np.concatenate(out) if out else np.zeros(0)
