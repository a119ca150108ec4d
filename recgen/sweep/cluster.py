"""Where the draws run: serially in this process, or on dask.distributed.

``workers=0`` runs every draw here, one after the other (the reference the
parallel runs are checked against). Otherwise the draws go to dask: an
existing scheduler (``--scheduler tcp://host:8786`` or
``DASK_SCHEDULER_ADDRESS``; its workers need recgen importable), else a
``LocalCluster`` of ``workers`` single-threaded worker processes started
here. One task per draw; a task's result depends only on the drive and the
draw (:mod:`recgen.sweep.draws`), never on which worker ran it or when. A
worker that dies mid-draw has its tasks rescheduled by dask on the others
(``distributed.scheduler.allowed-failures``); a task that raises is retried
``RETRIES`` times before the sweep stops with its error.

Results are handed to ``on_result`` as they arrive (the caller journals
them), so an interrupted sweep keeps every finished draw.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import TypedDict

from distributed import Client, LocalCluster, as_completed

from recgen.core.errors import InputError
from recgen.sweep.draws import Draw
from recgen.sweep.engine import Row, SweepJob, draw_rows

__all__ = ["run_draws", "scheduler_address", "RETRIES", "RunInfo"]

#: Reruns of a draw whose task raised (a killed worker's draws are rerun by dask anyway).
RETRIES = 2


def scheduler_address(option: str | None) -> str | None:
    """``--scheduler``, else ``DASK_SCHEDULER_ADDRESS``, else None (a LocalCluster)."""
    address = option or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if address is not None and "://" not in address:
        raise InputError(
            f"--scheduler {address!r}: give the scheduler's address with its protocol, "
            "e.g. tcp://10.0.0.5:8786"
        )
    return address


class RunInfo(TypedDict):
    """How the draws ran (``ran`` in ``recgen sweep --json``)."""

    engine: str  # "serial" or "dask" ("none": nothing left to run)
    workers: int
    scheduler: str | None


def _task(job: SweepJob, draw: Draw) -> list[Row]:
    """A worker's draw (module level, so dask can import it by name)."""
    drive, settings, scenario, compensations, variant = job
    return draw_rows(drive, settings, scenario, compensations, variant, draw)


def run_draws(
    job: SweepJob,
    draws: Iterable[Draw],
    on_result: Callable[[list[Row]], None],
    *,
    workers: int = 0,
    scheduler: str | None = None,
) -> RunInfo:
    """Run ``draws`` of ``job`` = (drive, settings, scenario, compensations, variant).

    Returns how they ran: ``{"engine": "serial" | "dask", "workers": n, "scheduler": ...}``.
    """
    draws = list(draws)
    if workers == 0 and scheduler is None:
        for d in draws:
            on_result(_task(job, d))
        return {"engine": "serial", "workers": 1, "scheduler": None}
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=40,
        )
    try:
        try:
            client = Client(scheduler or cluster, timeout="20s")
        except OSError as exc:
            raise InputError(
                f"--scheduler {scheduler}: cannot reach the dask scheduler ({exc}): start it "
                "(dask scheduler; dask worker ADDRESS on each machine) or drop --scheduler"
            ) from None
        with client:
            n = len(client.scheduler_info(n_workers=-1)["workers"])
            shared = client.scatter(job, broadcast=True)
            futures = [client.submit(_task, shared, d, pure=False, retries=RETRIES) for d in draws]
            try:
                for fut in as_completed(futures):
                    on_result(fut.result())
            finally:
                client.cancel(futures)
    finally:
        if cluster is not None:
            cluster.close()
    return {"engine": "dask", "workers": n, "scheduler": scheduler}
