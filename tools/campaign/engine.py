"""Where the runs execute: a pool of worker processes here (the default), a Dask cluster, or serially.

Whatever engine ran a run, its record is the same: a run depends on its spec
and index alone (tools.campaign.draws), never on the process or the order.

Process pool (:func:`run_pool`): one worker process per core (``spawn``, so a
worker starts clean whatever threads the caller has), each handed one run at
a time over its own pipe, so the engine always knows which run a worker is
flying. Records come back as they finish. A worker that dies (killed, out of
memory, a crash in native code) takes its run with it: that run is given once
more to a fresh worker, and if that one dies too it is recorded with status
``lost`` and the reason, never dropped. Workers ignore SIGINT: Ctrl-C reaches
this process, which stops them and keeps what finished.

Dask (:func:`run_dask`; ``dask.distributed``): every run is one task,
``run_one(spec, index)``, submitted with ``pure=False`` (identical arguments
must not share a result) and gathered with ``as_completed`` as it finishes. A
worker that dies takes its running task with it and the scheduler gives that
task to another worker; a task that killed too many workers comes back as
``KilledWorker`` and is recorded ``lost``. A LocalCluster started here allows
one such retry (``distributed.scheduler.allowed-failures`` = 1), as the pool
does; a cluster of your own keeps its own setting (3 by default).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import traceback
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait

from tools.campaign.runs import RunRecord, run_one
from tools.campaign.spec import CampaignSpec

LOCAL = "local"
ATTEMPTS = 2  # a run whose worker died is flown once more by a fresh worker, then recorded lost
STOP_S = 5.0  # how long a stopped worker gets to exit before it is killed

Task = Callable[[CampaignSpec, int], RunRecord]


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def run_serial(spec: CampaignSpec, indices: Iterable[int], on_result: Callable[[RunRecord], None]) -> None:
    """Every run in this process, one after the other."""
    for k in indices:
        on_result(run_one(spec, k))


def lost(spec: CampaignSpec, index: int, reason: str) -> RunRecord:
    return RunRecord(index, spec.seed, "lost", False, 0.0, 0.0, error=reason)


# -- the process pool -----------------------------------------------------------------------------------------


def _serve(conn, spec: CampaignSpec, task: Task) -> None:
    """A pool worker: fly each index it is sent, send back its record; None ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        index = conn.recv()
        if index is None:
            return
        try:
            record = task(spec, index)
        except Exception:  # run_one records its own errors; this is a task that did not
            record = RunRecord(index, spec.seed, "error", False, 0.0, 0.0, error=traceback.format_exc(limit=8))
        conn.send(record)


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """A child started meanwhile inherits SIGINT ignored from its first instruction (Python keeps it so)."""
    if threading.current_thread() is not threading.main_thread():  # only the main thread may set handlers
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@dataclass
class _Worker:
    process: multiprocessing.process.BaseProcess
    conn: Connection
    index: int | None = None


def _death(process) -> str:
    process.join(STOP_S)
    code = process.exitcode
    if code is not None and code < 0:
        try:
            return f"signal {-code} ({signal.Signals(-code).name})"
        except ValueError:
            return f"signal {-code}"
    return f"exit status {code}"


def run_pool(spec: CampaignSpec, indices: Iterable[int], on_result: Callable[[RunRecord], None], *,
             workers: int | None = None, task: Task = run_one) -> None:
    """Every run on a pool of worker processes (module docstring); task: what a worker calls (tests)."""
    todo = deque(indices)
    attempts: dict[int, int] = {}
    deaths: dict[int, list[str]] = {}
    ctx = multiprocessing.get_context("spawn")
    pool: list[_Worker] = []

    def start() -> None:
        parent, child = ctx.Pipe()
        process = ctx.Process(target=_serve, args=(child, spec, task), name="uuv-campaign-worker", daemon=True)
        with _sigint_ignored():
            process.start()
        child.close()
        w = _Worker(process, parent)
        pool.append(w)
        give(w)

    def give(w: _Worker) -> None:
        w.index = todo.popleft() if todo else None
        if w.index is not None:
            attempts[w.index] = attempts.get(w.index, 0) + 1
        try:
            w.conn.send(w.index)
        except OSError:  # it died after its last record, before this run: it flew nothing, another will
            pool.remove(w)
            if w.index is not None:
                attempts[w.index] -= 1
                todo.appendleft(w.index)
                start()
            return
        if w.index is None:
            pool.remove(w)
            w.process.join(STOP_S)

    def died(w: _Worker) -> None:
        pool.remove(w)
        k = w.index
        assert k is not None
        deaths.setdefault(k, []).append(_death(w.process))
        if attempts[k] < ATTEMPTS:
            todo.appendleft(k)
        else:
            on_result(lost(spec, k, f"the worker process flying it died {len(deaths[k])} times "
                                    f"({', '.join(deaths[k])})"))
        if todo:
            start()

    try:
        for _ in range(min(workers or cores(), len(todo))):
            start()
        while pool:
            by_handle: dict[object, _Worker] = {}
            for w in pool:
                by_handle[w.conn] = w
                by_handle[w.process.sentinel] = w
            ready = wait([w.conn for w in pool] + [w.process.sentinel for w in pool])
            seen: set[int] = set()
            for handle in ready:
                w = by_handle[handle]
                if id(w) in seen or w not in pool:
                    continue
                seen.add(id(w))
                try:
                    record = w.conn.recv() if w.conn.poll() else None
                except (EOFError, OSError):
                    record = None
                if record is None:
                    died(w)
                else:
                    on_result(record)
                    give(w)
    finally:
        for w in pool:  # interrupted (or on_result raised): stop what is running, nothing half-written is kept
            w.process.terminate()
        for w in pool:
            w.process.join(STOP_S)
            if w.process.is_alive():
                w.process.kill()
                w.process.join()


# -- Dask -----------------------------------------------------------------------------------------------------


def run_dask(spec: CampaignSpec, indices: Iterable[int], on_result: Callable[[RunRecord], None], *,
             address: str = LOCAL, workers: int | None = None, client=None) -> None:
    """Every run as a Dask task (module docstring); client: an open dask.distributed.Client to use instead."""
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    own: list = []
    try:
        if client is None:
            if address == LOCAL:
                with dask.config.set({"distributed.scheduler.allowed-failures": ATTEMPTS - 1}):
                    cluster = LocalCluster(n_workers=workers or cores(), threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR)
                own.append(cluster)
                client = Client(cluster)
            else:
                client = Client(address)
            own.append(client)
        token = uuid.uuid4().hex[:8]
        index_of = {}
        futures = []
        for k in indices:
            f = client.submit(run_one, spec, k, pure=False, key=f"uuv-campaign-{token}-run-{k}")
            index_of[f.key] = k
            futures.append(f)
        try:
            for f in as_completed(futures):
                try:
                    record = f.result()
                except Exception as ex:  # KilledWorker, a lost connection: the run is reported, not dropped
                    record = lost(spec, index_of[f.key], f"{type(ex).__name__}: {ex}")
                on_result(record)
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        for thing in reversed(own):
            thing.close()
