"""Where the runs execute: a Dask cluster (a LocalCluster by default, or a scheduler's address), or serially.

Dask (``dask.distributed``): every run is one task, ``run_one(spec, index)``,
submitted with ``pure=False`` (identical arguments must not share a result)
and gathered with ``as_completed`` as it finishes, so results stream into the
results file in completion order. A worker that dies takes its running task
with it; the scheduler gives that task to another worker (up to its
``distributed.scheduler.allowed-failures``, 3 by default), and a task that
killed too many workers comes back as ``KilledWorker``: that run is recorded
with status ``lost`` and the reason, never dropped. Whatever engine ran a
run, its record is the same (a run depends on its spec and index alone).
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Callable, Iterable

from tools.campaign.runs import RunRecord, run_one
from tools.campaign.spec import CampaignSpec

LOCAL = "local"


def run_serial(spec: CampaignSpec, indices: Iterable[int], on_result: Callable[[RunRecord], None]) -> None:
    """Every run in this process, one after the other."""
    for k in indices:
        on_result(run_one(spec, k))


def lost(spec: CampaignSpec, index: int, ex: BaseException) -> RunRecord:
    return RunRecord(index, spec.seed, "lost", False, 0.0, 0.0, error=f"{type(ex).__name__}: {ex}")


def run_dask(spec: CampaignSpec, indices: Iterable[int], on_result: Callable[[RunRecord], None], *,
             address: str = LOCAL, workers: int | None = None, client=None) -> None:
    """Every run as a Dask task (module docstring); client: an open dask.distributed.Client to use instead."""
    from dask.distributed import Client, LocalCluster, as_completed

    own: list = []
    try:
        if client is None:
            if address == LOCAL:
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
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
                    record = lost(spec, index_of[f.key], ex)
                on_result(record)
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        for thing in reversed(own):
            thing.close()
