"""Where independent tasks run: this machine's processes (loky), a Ray cluster, or SLURM.

Expert data is a list of shards that each depend on ``(seed, shard index)`` only
(:mod:`torchrl_warmstart.learning.expert`), and a reproduction is a list of training runs
(:mod:`torchrl_warmstart.reproduce`): both are maps of a picklable function over
independent arguments, and the bytes they write do not depend on where they run. A
:class:`TaskExecutor` runs such a map and yields results as tasks finish:

- ``"local"`` (:class:`LocalExecutor`): ``n_workers`` loky processes on this machine
  (joblib's backend). Each worker dies with the process that started it
  (:func:`die_with_parent`), so a ``kill -9`` of the parent leaves no orphan behind.
- ``"ray"`` (:class:`RayExecutor`): one Ray task per item (``num_cpus=1``), on the
  cluster at ``address`` or, when none is given, on a local cluster of ``n_workers`` CPUs
  started (and shut down) here. ``pip install -e .[ray]``.
- ``"submitit"`` (:class:`SubmititExecutor`): one job per item through
  ``submitit.AutoExecutor``: SLURM (an array job, at most ``n_workers`` running at once)
  when ``sbatch`` is available, else local processes; ``cluster="debug"`` runs the jobs
  in this process. Its jobs (SLURM or local) outlive this process by design (a rerun
  keeps what they wrote). ``pip install -e .[slurm]``.

Every executor is a context manager; leaving it releases its workers.

Example:
    >>> with make_executor("local", n_workers=2) as ex:  # doctest: +SKIP
    ...     sorted(ex.map_unordered(pow, [(2, 3), (3, 2)]))
    [8, 9]
"""
from __future__ import annotations

import ctypes
import importlib
import importlib.util
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from torchrl_warmstart.infra.logging import get_logger

__all__ = ["EXECUTORS", "TaskExecutor", "LocalExecutor", "RayExecutor", "SubmititExecutor",
           "make_executor", "check_executor", "die_with_parent"]

log = get_logger(__name__)

#: executor name -> (module it needs, pip extra that installs it)
EXECUTORS: dict[str, tuple[str | None, str | None]] = {
    "local": (None, None),
    "ray": ("ray", "ray"),
    "submitit": ("submitit", "slurm"),
}
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def check_executor(name: str) -> None:
    """Fails fast on an unknown executor or one whose engine is not installed.

    Raises:
        ValueError: ``name`` is not one of :data:`EXECUTORS`.
        ImportError: the engine is missing; the message names the pip extra.

    Examples:
        >>> check_executor("local")
        >>> check_executor("dask")  # doctest: +IGNORE_EXCEPTION_DETAIL
        Traceback (most recent call last):
        ValueError: unknown executor 'dask'; choose one of ['local', 'ray', 'submitit']
    """
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; choose one of {sorted(EXECUTORS)}")
    module, extra = EXECUTORS[name]
    if module is not None and importlib.util.find_spec(module) is None:
        raise ImportError(f"executor {name!r} needs the {module!r} package, which is not "
                          f"installed; install it with `pip install -e .[{extra}]` (or "
                          f"`pip install {module}`), or use executor=local")


def _require(name: str) -> Any:
    check_executor(name)
    return importlib.import_module(EXECUTORS[name][0])  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- lifetime
def _watch_parent(parent_pid: int, period_s: float) -> None:
    while True:
        time.sleep(period_s)
        if os.getppid() != parent_pid:
            os._exit(1)


def die_with_parent(parent_pid: int, period_s: float = 0.5) -> None:
    """Makes the calling (worker) process exit when process ``parent_pid`` dies.

    The worker also ignores Ctrl-C (``SIGINT``): the parent gets it and stops the workers.

    On Linux the kernel sends ``SIGKILL`` the moment the parent dies
    (``prctl(PR_SET_PDEATHSIG)``), even while the worker is busy in compiled code; on
    every platform a daemon thread also polls ``os.getppid()`` every ``period_s``
    (the fallback where ``prctl`` is missing). Meant as a process-pool initializer, run
    in a worker that the parent's long-lived thread started.

    Args:
        parent_pid: the pid the worker's parent had when it started it.
        period_s: polling period of the watchdog thread.
    """
    # Ctrl-C reaches the whole process group: the parent handles it (one line, and it
    # stops the workers); a worker printing its own KeyboardInterrupt traceback would not
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
                log.debug("prctl(PR_SET_PDEATHSIG) failed (errno %d)", ctypes.get_errno())
        except (OSError, AttributeError) as err:  # pragma: no cover - exotic libc
            log.debug("prctl unavailable (%s); relying on the watchdog thread", err)
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid, period_s), daemon=True,
                     name="die-with-parent").start()


# ---------------------------------------------------------------------------- executors
class TaskExecutor:
    """Runs ``fn(*args)`` for every ``args`` of a list and yields the results as they come.

    Subclasses implement :meth:`map_unordered`; :meth:`close` releases the workers (also
    on leaving a ``with`` block). ``fn`` and its arguments must be picklable (a
    module-level function), since they travel to other processes or machines.
    """

    name = "base"

    def __init__(self, n_workers: int = 1) -> None:
        if int(n_workers) < 1:
            raise ValueError(f"n_workers must be >= 1, got {n_workers}")
        self.n_workers = int(n_workers)

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[Sequence[Any]]
                      ) -> Iterator[Any]:
        """Yields ``fn(*args)`` for each ``args`` of ``items``, in completion order."""
        raise NotImplementedError

    def close(self) -> None:
        """Releases the workers (idempotent)."""

    def __enter__(self) -> "TaskExecutor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_workers={self.n_workers})"


class LocalExecutor(TaskExecutor):
    """``n_workers`` loky processes on this machine; they die with this process.

    Examples:
        >>> with LocalExecutor(2) as ex:  # doctest: +SKIP
        ...     sorted(ex.map_unordered(divmod, [(7, 2), (9, 4)]))
        [(2, 1), (3, 1)]
    """

    name = "local"

    def __init__(self, n_workers: int = 1) -> None:
        super().__init__(n_workers)
        self._pool = None

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[Sequence[Any]]
                      ) -> Iterator[Any]:
        from concurrent.futures import FIRST_COMPLETED, wait

        from joblib.externals.loky import ProcessPoolExecutor

        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.n_workers,
                                             initializer=die_with_parent,
                                             initargs=(os.getpid(),))
        pending = {self._pool.submit(fn, *args) for args in items}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()

    def close(self, kill: bool = False) -> None:
        """Releases the workers; ``kill``: at once, abandoning their tasks (Ctrl-C, an error)."""
        if self._pool is not None:
            self._pool.shutdown(wait=not kill, kill_workers=kill)
            self._pool = None

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(kill=exc_type is not None)


class RayExecutor(TaskExecutor):
    """One Ray task (``num_cpus=1``) per item.

    Args:
        n_workers: CPUs of the local cluster started when ``address`` is None (on an
            existing cluster, Ray schedules the tasks on all its CPUs).
        address: a running cluster (``"auto"``, ``"ray://head:10001"``, ``"10.0.0.1:6379"``);
            None starts a local cluster here, shut down again by :meth:`close`. When Ray is
            already initialized in this process, that session is used and left running.
        init_kwargs: more ``ray.init`` arguments (e.g. ``runtime_env``).

    Examples:
        >>> with RayExecutor(2) as ex:  # doctest: +SKIP
        ...     sorted(ex.map_unordered(pow, [(2, 3), (3, 2)]))
        [8, 9]
    """

    name = "ray"

    def __init__(self, n_workers: int = 1, address: str | None = None,
                 init_kwargs: Mapping[str, Any] | None = None) -> None:
        super().__init__(n_workers)
        self._ray = _require("ray")
        self._owns = False
        if not self._ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "configure_logging": False,
                                      "log_to_driver": False}
            if address:
                kwargs["address"] = address
            else:
                kwargs["num_cpus"] = self.n_workers
            kwargs.update(init_kwargs or {})
            t0 = time.perf_counter()
            self._ray.init(**kwargs)
            self._owns = True
            log.info("ray: %s in %.1f s (%s CPUs)",
                     f"connected to {address}" if address else "started a local cluster",
                     time.perf_counter() - t0, self._ray.cluster_resources().get("CPU"))

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[Sequence[Any]]
                      ) -> Iterator[Any]:
        ray = self._ray
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        pending = [task.remote(*args) for args in items]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            for ref in pending:  # an error or an abandoned generator: stop the rest
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owns:
            self._ray.shutdown()
            self._owns = False


class SubmititExecutor(TaskExecutor):
    """One submitit job per item: SLURM, local processes, or in-process (``debug``).

    Args:
        n_workers: jobs running at once (SLURM: the array's parallelism).
        folder: where submitit keeps the jobs' pickles and logs (``%j`` is the job id).
        cluster: ``"slurm"``, ``"local"`` or ``"debug"``; None picks SLURM when ``sbatch``
            is on the PATH, else ``local``.
        parameters: ``AutoExecutor.update_parameters`` keys, generic (``timeout_min``,
            ``cpus_per_task``, ``mem_gb``, ``gpus_per_node``) or prefixed
            (``slurm_partition``, ``slurm_additional_parameters``, ...); keys of another
            cluster are ignored.
        poll_s: seconds between job status checks (None: 0.2 s locally, 10 s on SLURM).

    Examples:
        >>> with SubmititExecutor(2, "/tmp/jobs/%j", cluster="debug") as ex:  # doctest: +SKIP
        ...     list(ex.map_unordered(pow, [(2, 3)]))
        [8]
    """

    name = "submitit"

    def __init__(self, n_workers: int, folder: str | os.PathLike, cluster: str | None = None,
                 parameters: Mapping[str, Any] | None = None, poll_s: float | None = None
                 ) -> None:
        super().__init__(n_workers)
        submitit = _require("submitit")
        self._ex = submitit.AutoExecutor(folder=str(folder), cluster=cluster)
        self.cluster = self._ex.cluster
        params = {k: v for k, v in dict(parameters or {}).items() if v is not None}
        if self.cluster == "slurm":
            params.setdefault("slurm_array_parallelism", self.n_workers)
        self._ex.update_parameters(**params)
        self.folder = Path(folder)
        self.poll_s = float(poll_s if poll_s is not None else
                            (10.0 if self.cluster == "slurm" else 0.2))

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[Sequence[Any]]
                      ) -> Iterator[Any]:
        items = [tuple(a) for a in items]
        if not items:
            return
        if self.cluster == "slurm":  # one array job; SLURM keeps n_workers running
            jobs = self._ex.map_array(fn, *zip(*items))
            log.info("submitit: array job %s (%d tasks) in %s", jobs[0].job_id.split("_")[0],
                     len(jobs), self.folder)
            yield from self._completed(jobs, [])
            return
        queue = list(items)  # local processes / debug: a window of n_workers jobs
        running = []
        while queue or running:
            while queue and len(running) < self.n_workers:
                running.append(self._ex.submit(fn, *queue.pop(0)))
            for result in self._completed(running, queue, first_only=True):
                yield result

    def _completed(self, jobs: list, queue: list, first_only: bool = False) -> Iterator[Any]:
        while jobs:
            done = [j for j in jobs if j.done()]
            if not done:
                time.sleep(self.poll_s)
                continue
            for job in done:
                jobs.remove(job)
                yield job.result()  # raises the job's error, with its log's path
            if first_only:
                return


def make_executor(name: str = "local", n_workers: int = 1, *, ray_address: str | None = None,
                  submitit: Mapping[str, Any] | None = None,
                  default_folder: str | os.PathLike | None = None) -> TaskExecutor:
    """Builds the executor ``name`` (see :data:`EXECUTORS`) from config-style settings.

    Args:
        name: ``"local"``, ``"ray"`` or ``"submitit"``.
        n_workers: parallel workers (local processes, local-cluster CPUs, running jobs).
        ray_address: ``ray.init`` address (None: a local cluster).
        submitit: ``{"cluster": ..., "folder": ..., <AutoExecutor parameters>}`` (the
            ``data.slurm`` config group); unprefixed SLURM keys (``partition``, ``qos``,
            ``account``, ``additional_parameters``, ...) get the ``slurm_`` prefix.
        default_folder: submitit's folder when ``submitit["folder"]`` is not set.

    Raises:
        ValueError: unknown ``name``; ImportError: its engine is not installed.

    Examples:
        >>> make_executor("local", 2)
        LocalExecutor(n_workers=2)
    """
    check_executor(name)
    if name == "local":
        return LocalExecutor(n_workers)
    if name == "ray":
        return RayExecutor(n_workers, address=ray_address or None)
    opts = dict(submitit or {})
    cluster = opts.pop("cluster", None) or None
    folder = opts.pop("folder", None) or default_folder
    if folder is None:
        raise ValueError("the submitit executor needs a folder for its job files (data.slurm."
                         "folder)")
    generic = {"timeout_min", "mem_gb", "cpus_per_task", "gpus_per_node", "tasks_per_node",
               "nodes", "name", "stderr_to_stdout"}
    params = {(k if k in generic or k.split("_")[0] in ("slurm", "local", "debug")
               else f"slurm_{k}"): v for k, v in opts.items()}
    return SubmititExecutor(n_workers, Path(folder) / "%j", cluster=cluster, parameters=params)
