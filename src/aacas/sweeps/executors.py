"""Where tiles are computed: in this process, in local processes, or on a Dask cluster.

Every executor takes the tiles to compute and yields ``(tile, values)`` as tiles
finish, in any order; the caller (the store) writes each at once. At most a few
tiles per worker are in flight, so memory stays bounded whatever the sweep size.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Protocol

import numpy as np

from aacas.core.errors import AacasError, ConfigError
from aacas.core.processes import die_with_parent, process_context
from aacas.sweeps.sweep import SweepConfig
from aacas.sweeps.tiles import Tiling, compute_tile

TileResult = tuple[int, dict[str, np.ndarray]]


class Executor(Protocol):
    """Computes tiles of a sweep."""

    def run(self, config: SweepConfig, tiling: Tiling, tiles: list[int]) -> Iterator[TileResult]:
        """Yield ``(tile, values)`` for every tile in ``tiles`` as each finishes."""
        ...


class InProcess:
    """Tiles one after another in this process (the default).

    Each tile is split over ``workers`` CPUs: threads for the compiled engine,
    forked processes for numpy.
    """

    def __init__(self, engine: str = "auto", workers: int = 1) -> None:
        self.engine = engine
        self.workers = workers

    def run(self, config: SweepConfig, tiling: Tiling, tiles: list[int]) -> Iterator[TileResult]:
        """Compute each tile in turn."""
        for tile in tiles:
            yield tile, compute_tile(config, tiling, tile, self.engine, self.workers)


def prepare(engine: str, config: SweepConfig | None = None) -> None:
    """Load the compiled engine's kernels in this process, unless numpy is asked for.

    The paper's game, and the game of ``config``'s base scenario where the compiled
    engine runs it. Run before forking workers (they inherit the kernels) and on
    Dask workers, so that no tile pays for it.
    """
    from aacas.engines import numba_available

    if engine != "numpy" and numba_available():
        from aacas.engines.compiled import supports, warm_up
        from aacas.scenario.build import build_setup

        warm_up()
        if config is not None:
            setup = build_setup(config.scenario)
            if supports(setup) is None:
                warm_up(setup)


def _init_worker(parent: int) -> None:
    # A worker ends with its parent, however the parent ends (kill -9 included).
    die_with_parent(parent)
    # Ctrl-C and SIGTERM are the parent's to handle: it stops submitting and keeps
    # what is written; the workers end with it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class LocalProcesses:
    """Tiles spread over ``workers`` forked local processes."""

    def __init__(self, workers: int, engine: str = "auto") -> None:
        self.workers = workers
        self.engine = engine

    def run(self, config: SweepConfig, tiling: Tiling, tiles: list[int]) -> Iterator[TileResult]:
        """Keep ``2 * workers`` tiles in flight; yield them as they finish."""
        prepare(self.engine, config)
        pool = ProcessPoolExecutor(
            self.workers,
            mp_context=process_context(),
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )
        todo = list(reversed(tiles))
        running: dict[Future[dict[str, np.ndarray]], int] = {}
        try:
            while todo or running:
                while todo and len(running) < 2 * self.workers:
                    tile = todo.pop()
                    running[pool.submit(compute_tile, config, tiling, tile, self.engine)] = tile
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    yield running.pop(future), future.result()
        finally:
            pool.shutdown(wait=not running, cancel_futures=True)


def _local_cluster(workers: int) -> Any:
    """A Dask LocalCluster of single-threaded worker processes that ignore Ctrl-C.

    The workers are started with SIGINT ignored (a disposition they keep), so that
    Ctrl-C in the terminal reaches only this process, which stops the sweep and
    closes the cluster; otherwise each worker prints its own traceback.
    """
    from distributed import LocalCluster

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        )
    finally:
        signal.signal(signal.SIGINT, previous)


class DaskExecutor:
    """Tiles as tasks on a Dask distributed cluster (``pip install 'aacas[dask]'``)."""

    @staticmethod
    def check_installed() -> None:
        """Raise :class:`AacasError` with the install command if Dask is missing."""
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise AacasError(
                "Dask is not installed: pip install 'aacas[dask]' (dask and distributed)"
            ) from None

    #: Seconds to wait for a scheduler to answer before giving up.
    CONNECT_TIMEOUT = 3.0

    def __init__(
        self, address: str | None = None, local_workers: int | None = None, engine: str = "auto"
    ) -> None:
        self.check_installed()
        self.engine = engine
        from distributed import Client

        self._cluster: Any = None
        if address is not None:
            try:
                self.client = Client(address, timeout=self.CONNECT_TIMEOUT, set_as_default=False)
            except (OSError, ValueError, TypeError, TimeoutError) as exc:
                reason = str(exc).strip().splitlines()[0] if str(exc).strip() else "no answer"
                raise ConfigError(
                    f"--dask {address}: cannot connect to a Dask scheduler ({reason})"
                ) from None
        else:
            self._cluster = _local_cluster(local_workers or 1)
            self.client = Client(self._cluster, set_as_default=False)
            # The workers end with this process, however it ends.
            self.client.run(die_with_parent, os.getpid())
        self.client.run(prepare, engine)

    @property
    def workers(self) -> int:
        """Threads across the cluster's workers."""
        return max(1, sum(self.client.nthreads().values()))

    def run(self, config: SweepConfig, tiling: Tiling, tiles: list[int]) -> Iterator[TileResult]:
        """Keep ``2 * workers`` tasks in flight; yield results as they finish."""
        from distributed import as_completed

        self.client.run(prepare, self.engine, config)
        todo = list(reversed(tiles))
        running: dict[str, tuple[Any, int]] = {}
        queue = as_completed(loop=self.client.loop)

        def submit() -> None:
            tile = todo.pop()
            future = self.client.submit(compute_tile, config, tiling, tile, self.engine, pure=False)
            running[str(future.key)] = (future, tile)
            queue.add(future)

        try:
            while todo and len(running) < 2 * self.workers:
                submit()
            for future in queue:
                _, tile = running.pop(str(future.key))
                yield tile, future.result()
                if todo:
                    submit()
        finally:
            if running:
                self.client.cancel([f for f, _ in running.values()])

    def close(self) -> None:
        """Close the client (and the local cluster it started)."""
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
