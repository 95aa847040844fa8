"""Safety Monte Carlo campaigns on ``dask.distributed``: any number of workers, the same numbers.

A campaign is a list of seeds run under one or more named :class:`RunSettings`
(``as_configured`` and, with ``--compare-rate-limit``, the variants of
:data:`.shaping_variants.VARIANTS`). Each (variant, seed) is one Dask task,
:func:`.case_task.run_case`, which draws the case from its seed
(:func:`.case_sampling.make_case`) and simulates it on a :class:`.case_runner.CaseRunner`
the worker process built once for those settings and reuses for every later case
(:class:`.case_task._RunnerPool`; a runner resets its simulation and control loop at the
start of each case, so a case's metrics do not depend on which cases the runner ran
before, nor on the process or machine).

Where the tasks run:

* ``scheduler=None`` and no ``DASK_SCHEDULER_ADDRESS`` (Dask's ``scheduler-address``
  setting): a :class:`distributed.LocalCluster` on 127.0.0.1 with one single-threaded
  worker process per core (or ``workers``), its dashboard on a free loopback port
  (``dashboard_address=None`` does not switch Dask's HTTP server off: it takes 8787);
* ``scheduler="tcp://HOST:8786"``: an existing cluster started with Dask's own tools
  (``dask scheduler``, ``dask worker``); the workers need only this package installed,
  at the same version (checked: every result carries its worker's
  :func:`.package_fingerprint.package_fingerprint`, and a result from a worker whose
  fingerprint differs from the client's stops the campaign);
* ``in_process=True``: no Dask, the cases one after the other in this process.

Results stream to a JSON-lines file as cases finish (:class:`.case_stream.CaseStream`):
a header line (format, fingerprint, every variant's settings), then one line per
finished case (``variant``, ``seed``, ``case`` = the metrics, and where and how long it
ran), each flushed and fsynced. ``resume=True`` reads that file, refuses it when its header
differs from this campaign (naming the differing setting) and runs only the missing
(variant, seed) pairs. A worker that dies mid-run loses its cases to the scheduler,
which runs them again elsewhere; a case is written once, by (variant, seed).

Metrics go through JSON (``repr`` of every float) before they are streamed or
returned, so the in-process, local-cluster and remote results compare exactly.
"""
from __future__ import annotations

import math
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from .campaign_errors import CampaignError, CaseFailed
from .campaign_progress import DEFAULT_PROGRESS_EVERY_S, Progress
from .case_job import CaseJob, make_job
from .case_stream import CaseStream, campaign_header
from .case_task import run_case, warm_up_worker
from .dask_cluster import Cluster
from .package_fingerprint import package_fingerprint
from .run_settings import RunSettings

IN_FLIGHT_PER_THREAD = 4      # cases submitted ahead per worker thread
MIN_IN_FLIGHT = 16


@dataclass
class CampaignResult:
    cases: dict[str, list[dict]]   # variant -> the metrics of every seed, in the order of the seeds
    ran: int                       # cases run by this call
    resumed: int                   # cases taken from the report
    where: str
    records: dict[tuple[str, int], dict]


def run_campaign(seeds, variants: dict[str, RunSettings], stream_path: Path, *, cluster: Cluster | None = None,
                 client=None, in_process: bool = False, resume: bool = False,
                 progress_every_s: float = DEFAULT_PROGRESS_EVERY_S, progress_out: TextIO | None = None,
                 warm_up: bool = False) -> CampaignResult:
    """Run every (variant, seed) not already in the stream (with ``resume``) on a Dask
    cluster — ``client``'s, ``cluster``'s (entered here when not yet), else a new
    :class:`.dask_cluster.Cluster` — or with ``in_process`` here, streaming each case to
    ``stream_path``.
    ``warm_up``: every worker builds its runners before the first case (the benchmark).

    Raises:
        CampaignError: bad input (see :class:`.dask_cluster.Cluster`,
            :class:`.case_stream.CaseStream`), or a worker with another package fingerprint.
        CaseFailed: a case raised on its worker.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise CampaignError("a campaign needs at least one seed")
    if len(set(seeds)) != len(seeds):
        raise CampaignError(f"seeds repeat: {sorted({s for s in seeds if seeds.count(s) > 1})}")
    if any(s < 0 for s in seeds):
        raise CampaignError(f"seeds must be >= 0, got {min(seeds)}")
    if in_process and (cluster is not None or client is not None):
        raise CampaignError("a campaign runs either in this process or on a cluster, not both")
    if cluster is not None and client is not None:
        raise CampaignError("give a campaign a cluster or a client, not both")
    if not (math.isfinite(progress_every_s) and progress_every_s >= 0.0):
        raise CampaignError(f"the progress period must be >= 0 s, got {progress_every_s!r}")
    jobs = {name: make_job(name, settings) for name, settings in variants.items()}
    stream = CaseStream(stream_path, campaign_header(jobs.values()), resume)
    try:
        wanted = [(name, seed) for name in jobs for seed in seeds]
        progress = Progress(len(wanted), progress_every_s, progress_out)
        for key in wanted:
            if key in stream.records:
                progress.add_resumed(stream.records[key])
        todo = [key for key in wanted if key not in stream.records]
        if progress.resumed:
            print(f"[campaign] {progress.resumed} of {len(wanted)} cases are in {stream.path} already; "
                  f"running the other {len(todo)}", file=progress.out, flush=True)

        def accept(record: dict) -> None:
            if record["fingerprint"] != package_fingerprint():
                raise CampaignError(
                    f"worker {record['worker']} runs another version of the package or of a numeric library "
                    f"(fingerprint {record['fingerprint']}, this client {package_fingerprint()}): install the "
                    f"same version on every worker")
            if stream.add(record):
                progress.add(record)

        if in_process:
            where = "this process"
            for name, seed in todo:
                try:
                    record = run_case(jobs[name], seed)
                except Exception as exc:
                    raise CaseFailed(f"case {seed} ({name}) raised: {type(exc).__name__}: {exc}") from exc
                accept(record)
        elif client is not None:
            where = f"the Dask cluster at {client.scheduler.address}"
            print(f"[campaign] {len(todo)} cases on {where}", file=progress.out, flush=True)
            _run_on(client, jobs, todo, accept, warm_up)
        else:
            cluster = cluster or Cluster()
            owned = cluster.client is None
            if owned:
                cluster.__enter__()
            try:
                where = cluster.description
                print(f"[campaign] {len(todo)} cases on {where}", file=progress.out, flush=True)
                _run_on(cluster.client, jobs, todo, accept, warm_up)
            finally:
                if owned:
                    cluster.__exit__(None, None, None)
        if not todo:
            print(progress.line(), file=progress.out, flush=True)
        cases = {name: [stream.records[(name, seed)]["case"] for seed in seeds] for name in jobs}
        return CampaignResult(cases, progress.ran, progress.resumed, where, dict(stream.records))
    finally:
        stream.close()


def _in_flight_limit(client) -> int:
    return max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * sum(client.nthreads().values()))


def _run_on(client, jobs: dict[str, CaseJob], todo, accept, warm_up: bool) -> None:
    """Submit the cases in the order of ``todo``, keeping a few per worker thread in
    flight (the scheduler holds a bounded number of tasks however long the campaign;
    the bound follows workers joining or leaving), and hand each result to ``accept``
    as it comes."""
    from distributed import as_completed
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    if warm_up:
        for job in jobs.values():
            client.run(warm_up_worker, job)
    token = uuid.uuid4().hex[:8]
    pending = iter(todo)
    futures = {}
    queue = as_completed(loop=client.loop)
    limit = _in_flight_limit(client)

    def submit_more() -> None:
        while len(futures) < limit:
            item = next(pending, None)
            if item is None:
                return
            name, seed = item
            future = client.submit(run_case, jobs[name], seed, key=f"eac-case-{name}-{seed}-{token}", pure=False)
            futures[future] = item
            queue.add(future)

    submit_more()
    try:
        for finished, future in enumerate(queue, start=1):
            name, seed = futures.pop(future)
            try:
                record = future.result()
            except KilledWorker as exc:
                raise CaseFailed(f"case {seed} ({name}): every worker that ran it died ({exc})") from None
            except FutureCancelledError as exc:
                raise CaseFailed(f"case {seed} ({name}) was cancelled: {exc}") from None
            except Exception as exc:  # the worker's exception, re-raised here
                raise CaseFailed(f"case {seed} ({name}) raised on its worker: {type(exc).__name__}: {exc}") from exc
            future.release()
            accept(record)
            if finished % MIN_IN_FLIGHT == 0:
                limit = _in_flight_limit(client)
            submit_more()
    finally:
        client.cancel(list(futures))
