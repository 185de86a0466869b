"""Dask workers that can run Taichi kernels, and the clients that reach them.

Everything here runs on :mod:`dask.distributed` (a ``LocalCluster`` on this machine, or any
scheduler given by address); nothing is home-made.

Taichi under Dask
-----------------
Taichi kernels must run in the thread that called ``ti.init``, and a process initialises once.
So every worker runs ONE task thread (``threads_per_worker=1`` / ``dask worker --nthreads 1``) and
every vibrotrack task starts with :func:`worker_init`, which initialises the backend lazily inside
that thread (arch from the task, else ``$VIBROTRACK_ARCH`` in the worker's environment, else
``cpu``). A kernel called from any other thread raises
:class:`vibrotrack.kernels.BackendError`, never Taichi's assertion. :func:`check_client`
refuses a cluster whose workers run several threads.
"""

from __future__ import annotations

import contextlib
import os

from vibrotrack.pipeline.errors import InputError

__all__ = ["worker_init", "local_cluster", "dask_client", "check_client", "CPU_THREADS_ENV"]

#: Environment variable a worker reads for the number of Taichi CPU threads.
CPU_THREADS_ENV = "VIBROTRACK_CPU_THREADS"


def worker_init(arch=None):
    """Initialise the Taichi backend in the calling (task) thread; call it first in every task.

    Parameters
    ----------
    arch : str, optional
        ``cpu``, ``cuda``, ``vulkan``... (default ``$VIBROTRACK_ARCH`` or ``cpu``). On CPU the
        number of Taichi threads comes from ``$VIBROTRACK_CPU_THREADS`` when set (:func:`local_cluster`
        sets it to the cores per worker, so that workers do not oversubscribe the machine).

    Returns
    -------
    str
        The arch in use.

    Raises
    ------
    BackendError
        This process already runs another arch, or initialised Taichi in another thread (a
        worker with several threads).
    """
    from vibrotrack import kernels

    if not kernels.is_initialized():
        name = (arch or os.environ.get("VIBROTRACK_ARCH", "").strip() or "cpu").lower()
        kwargs = {}
        threads = os.environ.get(CPU_THREADS_ENV, "").strip()
        if name == "cpu" and threads.isdigit() and int(threads) >= 1:
            kwargs["cpu_max_num_threads"] = int(threads)
        kernels.init(name, **kwargs)
    elif arch is not None:
        kernels.init(arch)  # same arch: no-op; another: BackendError
    return kernels.ensure_init()


def local_cluster(workers=None, arch=None, **kwargs):
    """A ``LocalCluster`` fit for vibrotrack: worker processes with one task thread each.

    Parameters
    ----------
    workers : int, optional
        Worker processes (default: this machine's cores).
    arch : str, optional
        Backend for the workers (travels as ``VIBROTRACK_ARCH`` in their environment; default the
        caller's ``$VIBROTRACK_ARCH`` or ``cpu``).
    **kwargs
        Passed to :class:`distributed.LocalCluster` (defaults: ``host="127.0.0.1"``,
        ``dashboard_address="127.0.0.1:0"`` (a free loopback port), ``processes=True``,
        ``threads_per_worker=1``). For workers other machines can reach, pass ``host="0.0.0.0"``
        or, better, start ``dask scheduler`` / ``dask worker --nthreads 1`` and use ``scheduler=``.

    Returns
    -------
    distributed.LocalCluster
    """
    from distributed import LocalCluster

    cores = os.cpu_count() or 1
    workers = cores if workers is None else int(workers)
    if workers < 1:
        raise InputError(f"--workers must be >= 1; got {workers}")
    if kwargs.get("threads_per_worker", 1) != 1:
        raise InputError("vibrotrack workers run one task thread each (Taichi runs in the thread that "
                         f"initialised it); got threads_per_worker={kwargs['threads_per_worker']}")
    env = dict(kwargs.pop("env", {}) or {})
    env.setdefault("VIBROTRACK_ARCH", arch or os.environ.get("VIBROTRACK_ARCH", "").strip() or "cpu")
    env.setdefault(CPU_THREADS_ENV, str(max(1, cores // workers)))
    # the scheduler's HTTP server (health, metrics; the dashboard when bokeh is installed) on a free
    # loopback port: never a fixed port another cluster on this machine may hold
    opts = dict(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address="127.0.0.1:0", env=env)
    opts.update(kwargs)
    return LocalCluster(**opts)


def check_client(client):
    """Refuse a cluster whose workers run more than one task thread.

    Raises
    ------
    BackendError
        Naming the workers and how to start them (``dask worker --nthreads 1``).
    """
    from vibrotrack.kernels import BackendError

    info = client.scheduler_info(n_workers=-1) if _accepts_n_workers(client) else client.scheduler_info()
    bad = {addr: w.get("nthreads") for addr, w in info.get("workers", {}).items() if w.get("nthreads", 1) != 1}
    if bad:
        raise BackendError(
            "vibrotrack tasks need workers with one task thread each (Taichi kernels run in the thread that "
            f"initialised them); these workers have more: {bad}. Start them with `dask worker ADDRESS --nthreads 1` "
            "(several processes per machine with --nworkers)")
    return client


def _accepts_n_workers(client):
    import inspect

    try:
        return "n_workers" in inspect.signature(client.scheduler_info).parameters
    except (TypeError, ValueError):
        return False


@contextlib.contextmanager
def dask_client(scheduler=None, workers=None, arch=None, wait_s=60.0, connect_s=10.0, **cluster_kwargs):
    """A connected, checked :class:`distributed.Client`, closed on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); its workers must run one thread
        each and see the recordings and the output folder at the same paths.
    workers : int, optional
        Without ``scheduler``: worker processes of a new :func:`local_cluster` (default: cores).
    arch : str, optional
        Backend for a new local cluster's workers.
    wait_s : float
        How long to wait for a first worker of a remote scheduler.
    connect_s : float
        How long to try to reach a remote scheduler before giving up.

    Raises
    ------
    InputError
        The scheduler cannot be reached within ``connect_s`` seconds, or has no worker after ``wait_s``.
    """
    from distributed import Client

    if scheduler:
        if workers is not None:
            raise InputError("give either --scheduler (an existing cluster) or --workers (a local one), not both")
        try:
            client = Client(scheduler, timeout=f"{float(connect_s)}s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler!r} within {connect_s:g} s: "
                             f"{' '.join(str(exc).split())}") from None
        try:
            try:
                client.wait_for_workers(1, timeout=wait_s)
            except (OSError, TimeoutError):
                raise InputError(f"the Dask scheduler at {scheduler!r} has no worker after {wait_s:g} s") from None
            check_client(client)
            yield client
        finally:
            client.close()
        return
    cluster = local_cluster(workers, arch, **cluster_kwargs)
    try:
        client = Client(cluster)
        try:
            check_client(client)
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
