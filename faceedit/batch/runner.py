"""Run a batch: the jobs not already complete go to local worker processes (default) or to a
Dask cluster; every finished photo is reported to ``progress``; Ctrl+C (or ``should_stop``)
stops cleanly (running photos finish, nothing new starts, the table lists what is done)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from faceedit.batch.operations import BatchOptions, output_paths
from faceedit.batch.records import complete_record, remove_partial_files, write_failures, write_results
from faceedit.batch.source import Job
from faceedit.batch.worker import init_worker, process_job
from faceedit.errors import BatchError


@dataclass
class Progress:
    """``done`` photos of ``total`` (``skipped`` of them complete from an earlier run, ``failed``),
    ``elapsed`` s; ``rate`` photos/s over the photos processed in this run; ``eta`` s (None until one is done)."""

    done: int
    total: int
    skipped: int
    failed: int
    elapsed: float
    rate: float
    eta: float | None
    last: str = ""


@dataclass
class BatchSummary:
    total: int
    processed: int
    skipped: int
    failed: int
    interrupted: bool
    elapsed: float
    results: list[Path]
    failures: Path
    rows: list[dict] = field(default_factory=list)

    @property
    def rate(self) -> float:
        return self.processed / self.elapsed if self.elapsed > 0 else 0.0


def default_workers() -> int:
    """Local worker processes by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def run_batch(jobs: list[Job], out: str | os.PathLike, options: BatchOptions, *, workers: int | None = None,
              dask: str | None = None, progress: Callable[[Progress], None] | None = None,
              should_stop: Callable[[], bool] | None = None) -> BatchSummary:
    """Run ``options.operations`` on every job, outputs under ``out`` (mirroring ``Job.rel``).

    ``workers``: local processes (default: the usable cores; 1 = in this process) or, with
    ``dask``, the LocalCluster's workers (default 2); ``dask``: None (local), "local" (start a
    LocalCluster) or a scheduler address ("tcp://host:8786"; the workers must see the same
    paths).  Returns a :class:`BatchSummary`; ``interrupted`` after Ctrl+C or ``should_stop``."""
    out = Path(out).expanduser()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BatchError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None
    out = out.resolve()
    remove_partial_files(out)
    key = options.key()
    records: dict[int, dict] = {}
    todo: list[Job] = []
    for job in jobs:
        record = complete_record(out, job.rel, key, output_paths(out, job.rel, options))
        if record is not None:
            records[job.index] = record
        else:
            todo.append(job)
    skipped = len(records)
    t0 = time.perf_counter()
    failed = 0
    interrupted = False
    processed = 0

    def report(last: str) -> None:
        if progress is None:
            return
        elapsed = time.perf_counter() - t0
        rate = processed / elapsed if elapsed > 0 else 0.0
        left = len(jobs) - len(records)
        progress(Progress(len(records), len(jobs), skipped, failed, elapsed, rate,
                          left / rate if rate > 0 else None, last))

    report("")
    results = (_local if dask is None else _dask)(todo, options, str(out), workers, dask)
    try:
        for job, record in results:
            records[job.index] = record
            processed += 1
            failed += record["row"]["status"] != "ok"
            report(job.rel)
            if should_stop is not None and should_stop():
                interrupted = True
                break
    except KeyboardInterrupt:
        interrupted = True
    finally:
        results.close()  # cancels what has not started, waits for what runs (their records are kept)
    for job in todo:  # photos a pool worker finished after the stop was asked for: recorded on disk
        if job.index not in records:
            record = complete_record(out, job.rel, key, output_paths(out, job.rel, options))
            if record is not None:
                records[job.index] = record
                processed += 1
    rows = [records[j.index]["row"] for j in jobs if j.index in records]
    written = write_results(out, rows)
    failures = write_failures(out, rows)
    return BatchSummary(len(jobs), processed, skipped, sum(r["status"] != "ok" for r in rows), interrupted,
                        time.perf_counter() - t0, written, failures, rows)


def _local(jobs: list[Job], options: BatchOptions, out: str, workers: int | None, dask) -> Iterator[tuple[Job, dict]]:
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise BatchError(f"--workers {workers}: use 1 or more")
    opts = options.to_dict()
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield job, process_job(job.to_dict(), opts, out)
        return
    results = process_pool(jobs, lambda pool, job: pool.submit(process_job, job.to_dict(), opts, out), workers,
                           init_worker, (options.model,))
    try:
        for job, fut in results:
            yield job, _result(fut, job, out)
    finally:
        results.close()  # a stop: cancel what has not started, wait for what runs


def process_pool(items: list, submit: Callable, workers: int, initializer: Callable, initargs: tuple) -> Iterator[tuple]:
    """Run ``items`` on a local ``forkserver`` process pool of ``workers`` processes (``initializer(*initargs)``
    in each; the batch's ``init_worker`` loads the model and leaves SIGINT to the parent) -> yields
    ``(item, finished future)`` as they finish.  ``submit(pool, item) -> future``.  At most two items
    are queued per worker, so closing the generator (a stop) cancels the rest at once and waits
    for the running ones."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    pool = ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=multiprocessing.get_context("forkserver"),
                               initializer=initializer, initargs=initargs)
    try:
        pending: dict = {}
        queue = iter(items)
        for item in queue:
            pending[submit(pool, item)] = item
            if len(pending) >= 2 * workers:
                break
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                item = pending.pop(fut)
                yield item, fut
                nxt = next(queue, None)
                if nxt is not None:
                    pending[submit(pool, nxt)] = nxt
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _result(fut, job: Job, out: str) -> dict:
    try:
        return fut.result()
    except Exception as exc:  # the worker process died (killed, out of memory)
        return {"row": {"path": job.rel, "status": "error", "reason": f"the worker stopped: {type(exc).__name__}: {exc}"},
                "outputs": {}, "key": None}


def _dask(jobs: list[Job], options: BatchOptions, out: str, workers: int | None, address: str) -> Iterator[tuple[Job, dict]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BatchError("--dask needs the packages dask and distributed: pip install dask distributed") from None
    cluster = None
    if address == "local":
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"--dask {address}: cannot reach the Dask scheduler: {exc}") from None
    futures = {}
    try:
        opts = options.to_dict()
        for job in jobs:
            fut = client.submit(process_job, job.to_dict(), opts, out, pure=False, key=f"faceedit-{job.index}-{job.rel}")
            futures[fut] = job
        for fut in as_completed(list(futures)):
            job = futures[fut]
            yield job, _result(fut, job, out)
    finally:
        left = [f for f in futures if not f.done()]
        if left:
            client.cancel(left)
        client.close()
        if cluster is not None:
            cluster.close()
