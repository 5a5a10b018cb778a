"""Independent study runs on a local process pool or on a Dask cluster.

A study is a list of tasks ``(function, args)``, each determined by its own
arguments (seeds included), so where it runs does not change its result.
:func:`executor` opens either a :class:`concurrent.futures.ProcessPoolExecutor`
on this machine or an executor on a Dask distributed scheduler
(Rocklin, 2015, Proc. 14th Python in Science Conf., doi:10.25080/Majora-7b98e3ed-013);
:func:`map` submits the tasks to it and returns their results in submission
order.

On a cluster, a task whose worker dies is run again on another worker (the
scheduler's rescheduling of lost tasks, and ``retries`` for a task that
raised); a task that checkpoints into the shared output folder continues from
its checkpoint there. The output folder must therefore be on a file system
that every worker sees under the same absolute path.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager

from morphopack.packing.errors import InputError

#: Extra attempts of a task that raised on a worker (a lost worker is handled by the scheduler).
RETRIES = 3
#: Seconds to wait for the scheduler to answer.
CONNECT_TIMEOUT = 30


def _initializer_plugin(function):
    """A Dask worker plugin that runs ``function()`` on every worker, also on one started after a failure."""
    from distributed import WorkerPlugin

    class Initializer(WorkerPlugin):
        def setup(self, worker):
            function()

    return Initializer()


def connect(scheduler):
    """A :class:`distributed.Client` of the Dask scheduler at ``scheduler`` (``tcp://HOST:8786``).

    Raises InputError when the scheduler does not answer within ``CONNECT_TIMEOUT`` seconds.
    """
    from distributed import Client

    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, ValueError) as error:
        raise InputError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({error})") from None


@contextmanager
def executor(scheduler=None, jobs=2, initializer=None):
    """An executor for :func:`map`.

    Parameters
    ----------
    scheduler : str or None
        Address of a Dask distributed scheduler (``tcp://HOST:8786``); None:
        ``jobs`` processes on this machine.
    jobs : int
        Worker processes of the local pool (ignored with a scheduler: the
        cluster has its own workers).
    initializer : callable, optional
        Run once in every worker process before its first task.

    Yields
    ------
    concurrent.futures.Executor
    """
    if scheduler is None:
        with ProcessPoolExecutor(max_workers=jobs, initializer=initializer) as pool:
            yield pool
        return
    client = connect(scheduler)
    try:
        if initializer is not None:
            client.register_plugin(_initializer_plugin(initializer), name="morphopack-initializer")
        with client.get_executor(retries=RETRIES, pure=False) as pool:
            yield pool
    finally:
        client.close()


def map(pool, tasks, desc="tasks", progress=False) -> list:
    """Run ``(function, args)`` tasks on ``pool``; their results in the order of ``tasks``.

    A tqdm bar named ``desc`` counts the finished tasks when ``progress``.
    The first task that fails raises its exception here.
    """
    from tqdm import tqdm

    futures = [pool.submit(function, *args) for function, args in tasks]
    with tqdm(total=len(futures), desc=desc, unit="run", disable=not progress or not futures) as bar:
        for future in as_completed(futures):
            future.result()
            bar.update(1)
    return [future.result() for future in futures]
