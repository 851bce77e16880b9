"""Where an experiment's trials run: in this process or a pool of local processes
(``"process"``), on a Ray cluster (``"ray"``) or on a Dask cluster (``"dask"``), behind one
seam. Each engine runs `initializer(*initargs)` once in every worker before its first task
(the per-worker state: a skill, a detector with its torch model), then maps a function over
items and gives the results back in the items' order, whatever finished first.

Local clusters (no address) bind 127.0.0.1 where the engine lets them: Dask's scheduler and
workers do, with no dashboard; Ray starts no dashboard, but its own processes (GCS, raylet,
workers) listen on every interface in Ray 2.61 (docs/sweeps.md).
"""

from __future__ import annotations

import importlib.util
import logging
import multiprocessing
import socket
import uuid
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from hrca.errors import HrcaError, InvalidInputError

#: The engines, by name.
ENGINES = ("process", "ray", "dask")
#: How long joining a cluster may take before it counts as unreachable [s].
CONNECT_TIMEOUT = 20.0


class TrialExecutor(ABC):
    """Runs a function over items on an engine's workers; a context manager (closing stops
    what it started, never a cluster it joined).

    Attributes
    ----------
    engine : str
        One of `ENGINES`.
    workers : int
        How many workers it asked for (a joined cluster has what it has).
    executor : concurrent.futures.Executor or None
        The engine's own executor where it has one (process pool, Dask's client executor).
    """

    engine: str
    workers: int
    executor: Executor | None = None

    @abstractmethod
    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """`fn(item)` for each of `items` on the workers, yielded in the items' order as the
        results come (`fn` and the items picklable; `fn` a module-level function or a
        `functools.partial` of one). An exception in one is raised here when its turn comes."""

    @abstractmethod
    def close(self) -> None:
        """Stop what this executor started."""

    def __enter__(self) -> TrialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_executor(
    engine: str = "process",
    workers: int = 1,
    address: str | None = None,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
) -> TrialExecutor:
    """An executor of `engine` with `workers` workers, each set up by `initializer(*initargs)`.

    Parameters
    ----------
    engine : str
        ``"process"``: this process (workers ≤ 1) or a pool of spawned processes;
        ``"ray"``: `ray.util.multiprocessing.Pool` on a local Ray (num_cpus=workers, no
        dashboard) or the cluster at `address` (``ray://host:10001`` or ``host:6379``);
        ``"dask"``: `distributed.Client.get_executor` on a local cluster of `workers`
        processes of one thread each, or the scheduler at `address` (``tcp://host:8786``).
    workers : int
        Worker processes (≥ 1); on a joined Ray cluster, the pool's actors.
    address : str, optional
        A cluster to join (ray or dask only); None: start a local one.
    initializer : callable, optional
        Run once in each worker before its first task (module-level, picklable).
    initargs : tuple
        Its arguments (picklable).

    Raises
    ------
    InvalidInputError
        For an unknown engine, fewer than one worker, or an address with ``"process"``.
    HrcaError
        If the engine's package is not installed (``pip install 'hrca[ray]'``) or the
        cluster at `address` cannot be reached.
    """
    check_engine(engine, address)
    if workers < 1:
        raise InvalidInputError(f"workers must be ≥ 1, got {workers}")
    if engine == "process":
        if workers == 1:
            return _InProcess(initializer, initargs)
        return _ProcessPool(workers, initializer, initargs)
    if engine == "ray":
        return _Ray(workers, address, initializer, initargs)
    return _Dask(workers, address, initializer, initargs)


def check_engine(engine: str, address: str | None = None) -> None:
    """Refuse what `make_executor` would refuse before it starts anything: an unknown engine,
    an address for the process engine, an engine whose package is not installed.

    Raises
    ------
    InvalidInputError, HrcaError
        As `make_executor`.
    """
    if engine not in ENGINES:
        raise InvalidInputError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    if engine == "process":
        if address is not None:
            raise InvalidInputError(
                f"an address is for the ray and dask engines, not process (got {address!r})"
            )
        return
    module = {"ray": "ray", "dask": "distributed"}[engine]
    if importlib.util.find_spec(module) is None:
        raise _missing(engine, ImportError(f"no module named {module!r}"))


def _missing(engine: str, error: ImportError) -> HrcaError:
    return HrcaError(
        f"the {engine} engine needs the {engine} package, which is not installed "
        f"({error}): pip install 'hrca[{engine}]'"
    )


def _check_reachable(address: str) -> None:
    """Refuse a Ray address (``ray://host:port`` or ``host:port``) that takes no TCP
    connection within CONNECT_TIMEOUT (``auto`` and addresses without a port pass)."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT).close()
    except OSError as error:
        raise HrcaError(f"could not reach the Ray cluster at {address!r}: {error}") from error


class _InProcess(TrialExecutor):
    """This process: the initializer once, then one item after another."""

    engine, workers = "process", 1

    def __init__(self, initializer: Callable[..., None] | None, initargs: tuple) -> None:
        if initializer is not None:
            initializer(*initargs)

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        return (fn(item) for item in items)

    def close(self) -> None:
        pass


class _ProcessPool(TrialExecutor):
    """A pool of spawned processes (fork would copy the parent's threads and torch state)."""

    engine = "process"

    def __init__(
        self, workers: int, initializer: Callable[..., None] | None, initargs: tuple
    ) -> None:
        self.workers = workers
        self.executor = ProcessPoolExecutor(
            workers,
            multiprocessing.get_context("spawn"),
            initializer=initializer,
            initargs=initargs,
        )

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        assert self.executor is not None
        return self.executor.map(fn, items)

    def close(self) -> None:
        assert self.executor is not None
        self.executor.shutdown(wait=True, cancel_futures=True)


class _Ray(TrialExecutor):
    """A `ray.util.multiprocessing.Pool` of actors, each set up by the initializer."""

    engine = "ray"

    def __init__(
        self,
        workers: int,
        address: str | None,
        initializer: Callable[..., None] | None,
        initargs: tuple,
    ) -> None:
        try:
            import ray
            from ray.util.multiprocessing import Pool
        except ImportError as error:
            raise _missing("ray", error) from error
        self.workers = workers
        self._ray = ray
        self._owns_ray = not ray.is_initialized()
        if address is not None:
            _check_reachable(address)  # ray.init waits minutes on an address nobody serves
        if self._owns_ray:
            try:
                if address is None:
                    ray.init(
                        num_cpus=workers,
                        include_dashboard=False,
                        log_to_driver=False,
                        configure_logging=False,
                    )
                else:
                    ray.init(address=address, log_to_driver=False, configure_logging=False)
            except (ConnectionError, RuntimeError, TimeoutError, ValueError) as error:
                where = "a local Ray" if address is None else f"the Ray cluster at {address!r}"
                raise HrcaError(f"could not start or reach {where}: {error}") from error
        try:
            self._pool = Pool(processes=workers, initializer=initializer, initargs=initargs)
        except ValueError as error:  # more processes than the cluster has CPUs
            self._shutdown()
            raise InvalidInputError(
                f"the Ray cluster cannot run {workers} workers: {error}"
            ) from error

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        return self._pool.imap(fn, list(items), chunksize=1)

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()
        self._shutdown()

    def _shutdown(self) -> None:
        if self._owns_ray:
            self._ray.shutdown()


@dataclass(frozen=True)
class _Setup:
    """The initializer and its arguments, shipped to every Dask worker once."""

    token: str
    initializer: Callable[..., None] | None
    initargs: tuple = field(default=())


#: Per worker process: the token of the setup its state is from now.
_current_setup: list[str] = []


def _dask_call(setup: _Setup, fn: Callable[[Any], Any], item: Any) -> Any:
    """On a Dask worker: the setup where the process's state is not from it yet (its first
    task; or another client's sweep set the state up since: it is set up again), then
    `fn(item)`."""
    if _current_setup != [setup.token]:
        if setup.initializer is not None:
            setup.initializer(*setup.initargs)
        _current_setup[:] = [setup.token]
    return fn(item)


class _Dask(TrialExecutor):
    """Dask's client executor; the per-worker state set up on first use in each worker
    process (a worker that joins later sets itself up too). Workers of one thread each: two
    threads of a process would share its state."""

    engine = "dask"

    def __init__(
        self,
        workers: int,
        address: str | None,
        initializer: Callable[..., None] | None,
        initargs: tuple,
    ) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as error:
            raise _missing("dask", error) from error
        self.workers = workers
        self._cluster = None
        try:
            if address is None:
                self._cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0",  # its HTTP server (metrics, health)
                    scheduler_kwargs={"dashboard": False},
                    silence_logs=logging.ERROR,
                )
                self._client = Client(self._cluster)
            else:
                self._client = Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as error:
            if self._cluster is not None:
                self._cluster.close()
            where = "a local Dask cluster" if address is None else f"the scheduler at {address!r}"
            raise HrcaError(f"could not start or reach {where}: {error}") from error
        setup = _Setup(uuid.uuid4().hex, initializer, initargs)
        self._setup = self._client.scatter(setup, broadcast=True, hash=False)
        self.executor = self._client.get_executor(pure=False)

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        assert self.executor is not None
        futures = [self.executor.submit(_dask_call, self._setup, fn, item) for item in items]
        try:
            for future in futures:
                yield future.result()
        finally:
            for future in futures:
                future.cancel()

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
