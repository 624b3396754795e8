"""Where the tasks run: an embedded ``LocalCluster`` on localhost or an existing Dask scheduler.

The embedded cluster is N worker processes of one thread each (one drive per worker at a time:
memory is bounded by the largest drive, not by the number of drives); scheduler, nannies and
workers listen on 127.0.0.1 only, without dashboards, and without Dask's statistical profiler
(:data:`NO_PROFILER`). On a cluster, start workers with ``--nthreads 1`` for the same bound, and
with the profiler off (batch warns about workers that have either).
Tasks are submitted all at once (each is a few hundred bytes) and gathered as they finish,
each future released as soon as its row is read.
"""
from __future__ import annotations

import contextlib
import logging
import os
import sys
from typing import Callable, Iterator

from friction_io.cli import UserError

# Exceptions a task raises are tried this many more times (user errors never reach Dask: they
# are failed rows). A worker dying mid-task is the scheduler's business: it reruns the task
# elsewhere up to distributed.scheduler.allowed-failures (3) times, then gives KilledWorker.
RETRIES = 2

# Dask's statistical profiler samples the worker thread's stack every 10 ms and keeps one call
# tree per second in the worker (``profile_history``, ``profile_keys_history``: the last
# ``distributed.admin.low-level-log-length`` = 1000 seconds). Those trees are the whole growth of
# a worker's memory from drive to drive (about 130 kB per second of work on the 2-core VM, README
# "Fleet re-processing on Dask"), and only the dashboard shows them, which batch does not start.
NO_PROFILER = {'distributed': {'worker': {'profile': {'enabled': False}}}}
PROFILER_OFF_HINT = 'DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False dask worker ...'


def worker_config() -> dict:
    """The Dask configuration of the embedded cluster's workers: this process's, profiler off.
    (A Nanny's ``config`` replaces top-level sections of the inherited one: it is given whole.)"""
    import dask.config
    return dask.config.merge(dask.config.config, NO_PROFILER)


def profiling_workers(client) -> list[str]:
    """Addresses of the cluster's workers that run Dask's statistical profiler."""
    def profiling(dask_worker) -> bool:
        return 'profile' in dask_worker.periodic_callbacks
    return sorted(address for address, on in client.run(profiling).items() if on)


def warn_about_workers(client, threads: dict) -> None:
    """A warning line on stderr for each setting of an existing cluster's workers
    (``threads``: address -> threads) that lets a worker's memory grow."""
    if max(threads.values()) > 1:
        print('batch: warning: workers with more than one thread run several drives at once '
              '(start them with `dask worker --nthreads 1` to bound memory)', file=sys.stderr)
    profiling = profiling_workers(client)
    if profiling:
        print(f'batch: warning: {len(profiling)} of {len(threads)} workers run Dask\'s profiler, whose '
              f'history grows the worker by ~0.1 MB per second of work up to 1000 s (start them with '
              f'`{PROFILER_OFF_HINT}`)', file=sys.stderr)


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None) -> Iterator:
    """A connected ``distributed.Client``: to ``scheduler`` if given, else to a new LocalCluster."""
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout='20s', set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f'cannot connect to the Dask scheduler at {scheduler}: {exc}') from None
        with client:
            threads = client.nthreads()
            if not threads:
                raise UserError(f'the Dask scheduler at {scheduler} has no workers')
            warn_about_workers(client, threads)
            yield client
        return
    n = workers or os.cpu_count() or 1
    # Dask's own log (e.g. a heartbeat traceback while workers shut down) is kept off stderr:
    # what a task did is its row. No dashboard; the scheduler's small HTTP server (health, metrics) on a free localhost port,
    # not on 8787, which another cluster on this machine may hold
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host='127.0.0.1',
                           scheduler_port=0, dashboard_address=None, silence_logs=logging.CRITICAL,
                           config=worker_config(),
                           scheduler_kwargs={'dashboard': False, 'dashboard_address': '127.0.0.1:0'})
    try:
        with Client(cluster, set_as_default=False) as client:
            yield client
    finally:
        cluster.close()


def run_tasks(client, tasks: list, function: Callable, on_error: Callable, on_row: Callable) -> None:
    """Run ``function(task)`` for every task on the cluster; ``on_row(task, row)`` as each
    finishes, ``on_error(task, exception)`` for a task Dask gave up on (retries exhausted,
    KilledWorker) so that it becomes a failed row."""
    from distributed import as_completed
    futures = {client.submit(function, task, key=f'friction-batch-{i}-{task.config}', pure=False,
                             retries=RETRIES): task
               for i, task in enumerate(tasks)}
    for future in as_completed(futures, loop=client.loop):
        task = futures[future]
        try:
            row = future.result()
        except Exception as exc:  # noqa: BLE001 - any failure of one task is that task's row
            row = on_error(task, exc)
        future.release()
        on_row(task, row)
