"""`RayRunner`: an ordered `map` over Ray tasks."""

from __future__ import annotations

import contextlib
import os
import socket
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Self

from .._errors import NeuroAnimatorError

# A task whose worker process dies (killed, out of memory, a crash) runs again, this often.
MAX_RETRIES = 3
INSTALL = "pip install 'neuroanimator[distributed]'"
# What the workers inherit from the command line: its plugins and import path.
_INHERITED = ("NEUROANIMATOR_PLUGINS", "PYTHONPATH")


def _ray():
    try:
        import ray
    except ImportError:
        raise NeuroAnimatorError(f"--workers and --address run on Ray, which is not installed: {INSTALL}") from None
    return ray


def check_available() -> None:
    """Nothing where Ray is installed, else a one-line error saying how to install it."""
    _ray()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """A one-line error, at once, where nothing listens at `HOST:PORT` (or `ray://HOST:PORT`):
    Ray itself would wait for a minute before it says so."""
    where = address.removeprefix("ray://")
    host, _, port = where.rpartition(":")
    if address == "auto" or not host or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise NeuroAnimatorError(f"cannot join the Ray cluster at {address}: nothing answers there "
                                 f"({e.strerror or e}); start one with `ray get-auth-token --generate && ray start --head`") from None


def _first_line(error: BaseException) -> str:
    return (str(error).strip().splitlines() or [type(error).__name__])[0]


def _call(fn: Callable, item: Any) -> Any:
    """A Ray task: `fn(item)` (Ray takes functions, and `fn` may be any picklable callable)."""
    return fn(item)


class RayRunner:
    """Ray tasks, `workers` at a time. Without `address` it starts a local Ray cluster of
    `workers` CPUs (stopped by `close`); with one (`auto`, `HOST:PORT` or `ray://HOST:PORT`)
    it joins that cluster, `workers` defaulting to its CPUs. The workers get this process's
    `NEUROANIMATOR_PLUGINS` and `PYTHONPATH`, and the variables in `env`. A task whose worker dies runs
    again, up to `MAX_RETRIES` times; a task that raises ends the map with a one-line error
    naming its item."""

    def __init__(self, workers: int | None = None, address: str | None = None, *, env: dict[str, str] | None = None):
        if workers is not None and workers < 1:
            raise NeuroAnimatorError(f"workers must be at least 1, got {workers}")
        if workers is None and address is None:
            raise NeuroAnimatorError("give the number of workers, the address of a Ray cluster, or both")
        ray = _ray()
        env = {**{k: os.environ[k] for k in _INHERITED if k in os.environ}, **(env or {})}
        options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if env:
            options["runtime_env"] = {"env_vars": env}
        try:
            with warnings.catch_warnings():
                # Ray starts its processes by fork and exec, which is safe beside JAX's threads.
                warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
                if address is None:
                    ray.init(address="local", num_cpus=workers, **options)  # a new cluster, never one running here
                else:
                    _check_reachable(address)
                    ray.init(address=address, **options)
        except (ConnectionError, ValueError, RuntimeError) as e:
            where = f"the Ray cluster at {address}" if address else "a local Ray cluster"
            raise NeuroAnimatorError(f"cannot start or join {where}: {_first_line(e)}") from None
        self.address = address
        self.workers = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))

    def map(self, fn: Callable, items: Iterable) -> Iterator:
        """`fn(item)` for every item, as Ray tasks, yielded in the items' order. At most
        `2 * workers` tasks are in flight or waiting to be taken, so memory stays bounded;
        tasks still running when the caller stops taking results are cancelled."""
        ray = _ray()
        from ray.exceptions import RayError, RayTaskError

        task = ray.remote(_call).options(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)
        shared = ray.put(fn)  # sent to the object store once, not with every task
        queued = iter(items)
        pending: list[tuple[Any, Any]] = []

        def submit() -> None:
            for item in queued:
                pending.append((task.remote(shared, item), item))
                return

        try:
            for _ in range(2 * self.workers):
                submit()
            while pending:
                ref, item = pending.pop(0)
                try:
                    result = ray.get(ref)
                except RayTaskError as error:
                    cause = error.cause if isinstance(error.cause, BaseException) else error
                    if isinstance(cause, NeuroAnimatorError):
                        raise NeuroAnimatorError(str(cause)) from None
                    raise NeuroAnimatorError(f"{item} failed: {type(cause).__name__}: {_first_line(cause)}") from None
                except RayError as e:
                    raise NeuroAnimatorError(f"{item} was lost (its worker died {MAX_RETRIES + 1} times): "
                                             f"{type(e).__name__}: {_first_line(e)}") from None
                submit()
                yield result
        finally:
            for ref, _ in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)

    def close(self) -> None:
        """Leave the cluster (and stop it, where this runner started it)."""
        with contextlib.suppress(Exception):
            _ray().shutdown()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
