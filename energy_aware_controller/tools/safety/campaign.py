"""Safety Monte Carlo campaigns on ``dask.distributed``: any number of workers, the same numbers.

A campaign is a list of seeds run under one or more named :class:`RunSettings`
(``as_configured`` and, with ``--compare-rate-limit``, the variants of
:data:`.shaping_variants.VARIANTS`). Each (variant, seed) is one Dask task,
:func:`run_case`, which draws the case from its seed (:func:`.case_sampling.make_case`)
and simulates it on a :class:`CaseRunner` the worker process built once for those
settings and reuses for every later case (:class:`_RunnerPool`; a runner resets its
simulation and control loop at the start of each case, so a case's metrics do not
depend on which cases the runner ran before, nor on the process or machine).

Where the tasks run:

* ``scheduler=None`` and no ``DASK_SCHEDULER_ADDRESS`` (Dask's ``scheduler-address``
  setting): a :class:`distributed.LocalCluster` on 127.0.0.1 with one single-threaded
  worker process per core (or ``workers``), its dashboard on a free loopback port
  (``dashboard_address=None`` does not switch Dask's HTTP server off: it takes 8787);
* ``scheduler="tcp://HOST:8786"``: an existing cluster started with Dask's own tools
  (``dask scheduler``, ``dask worker``); the workers need only this package installed,
  at the same version (checked: every result carries its worker's
  :func:`package_fingerprint`, and a result from a worker whose fingerprint differs
  from the client's stops the campaign);
* ``in_process=True``: no Dask, the cases one after the other in this process.

Results stream to a JSON-lines file as cases finish (:class:`CaseStream`): a header
line (format, fingerprint, every variant's settings), then one line per finished case
(``variant``, ``seed``, ``case`` = the metrics, and where and how long it ran), each
flushed and fsynced. ``resume=True`` reads that file, refuses it when its header
differs from this campaign (naming the differing setting) and runs only the missing
(variant, seed) pairs. A worker that dies mid-run loses its cases to the scheduler,
which runs them again elsewhere; a case is written once, by (variant, seed).

Metrics go through JSON (``repr`` of every float) before they are streamed or
returned, so the in-process, local-cluster and remote results compare exactly.
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import platform
import sys
import tempfile
import threading
import time
import uuid
from collections import OrderedDict
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterable, TextIO

from .case_runner import CaseRunner, run_seed
from .run_settings import RunSettings

STREAM_FORMAT = "eac-safety-monte-carlo-cases/1"
STREAM_FILE = "monte_carlo.cases.jsonl"
MAIN_VARIANT = "as_configured"
DEFAULT_CONNECT_TIMEOUT_S = 30.0
DEFAULT_PROGRESS_EVERY_S = 10.0
IN_FLIGHT_PER_THREAD = 4      # cases submitted ahead per worker thread
MIN_IN_FLIGHT = 16
RUNNERS_KEPT_PER_PROCESS = 4   # distinct settings whose runners a worker keeps (variants of a campaign)
_PACKAGE_ROOT = Path(__file__).resolve().parents[1]
# libraries whose arithmetic is in a case's numbers
_NUMERIC_LIBRARIES = ("numpy", "numba", "llvmlite", "mujoco", "pin")


class CampaignError(Exception):
    """A campaign that cannot start or go on: bad input, an unreachable scheduler, a
    report to resume that does not belong to this campaign, a foreign worker."""


class CaseFailed(Exception):
    """A case raised on its worker (a bug, not a safety finding: those are metrics)."""


# ---------------------------------------------------------------------------------- identity
@lru_cache(maxsize=1)
def package_fingerprint() -> str:
    """sha256 over this package's Python sources and packaged data (URDF, config) and the
    versions of Python and of the numeric libraries: two processes with the same
    fingerprint compute the same metrics for a case."""
    from importlib.metadata import PackageNotFoundError, version

    digest = hashlib.sha256(f"python {platform.python_version()}\n".encode())
    for name in _NUMERIC_LIBRARIES:
        try:
            digest.update(f"{name} {version(name)}\n".encode())
        except PackageNotFoundError:
            digest.update(f"{name} absent\n".encode())
    from ...description import config_path, iiwa7_urdf_path

    files = sorted(_PACKAGE_ROOT.rglob("*.py")) + [Path(iiwa7_urdf_path()), Path(config_path("iiwa7.yaml"))]
    for path in files:
        relative = path.relative_to(_PACKAGE_ROOT).as_posix() if path.is_relative_to(_PACKAGE_ROOT) else path.name
        digest.update(relative.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


@dataclass(frozen=True)
class CaseJob:
    """What a worker needs to run the cases of one variant: the settings, and the text of
    the controller YAML when it is not the packaged one (a remote worker may not have the
    client's file), written to a file on the worker named after its hash."""

    variant: str
    settings: RunSettings
    config_text: str | None

    @property
    def key(self) -> str:
        return json.dumps({"settings": asdict(self.settings), "config": self.config_text}, sort_keys=True,
                          default=repr)


def make_job(variant: str, settings: RunSettings) -> CaseJob:
    """The :class:`CaseJob` of ``settings``, with the controller YAML's text read here.

    Raises:
        CampaignError: the YAML cannot be read.
    """
    text = None
    if settings.config_file:
        try:
            text = Path(settings.config_file).read_text()
        except OSError as exc:
            raise CampaignError(f"cannot read the controller config {settings.config_file!r}: {exc}") from exc
    return CaseJob(variant, settings, text)


def describe_settings(job: CaseJob) -> dict:
    """JSON-ready settings of a variant as the stream header records them: the YAML as
    given (empty: the packaged one) and the sha256 of its text."""
    text = job.config_text if job.config_text is not None else job.settings.resolved_config().read_text()
    return {**json.loads(json.dumps(asdict(job.settings), default=repr)),
            "config_sha256": hashlib.sha256(text.encode()).hexdigest()}


def _local_settings(job: CaseJob) -> RunSettings:
    if job.config_text is None:
        return job.settings
    digest = hashlib.sha256(job.config_text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"eac-campaign-config-{digest}.yaml"
    if not path.exists():
        partial = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        partial.write_text(job.config_text)
        os.replace(partial, path)
    return replace(job.settings, config_file=str(path))


# ---------------------------------------------------------------------------------- the task
class _RunnerPool:
    """Idle :class:`CaseRunner` objects of this process by settings: a task takes one
    (building it only when none is idle: the first case of a thread) and gives it back.
    A runner is used by one thread at a time; at most :data:`RUNNERS_KEPT_PER_PROCESS`
    settings are kept, the least recently used dropped."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._idle: OrderedDict[str, list[CaseRunner]] = OrderedDict()
        self.built = 0

    def take(self, job: CaseJob) -> CaseRunner:
        with self._lock:
            idle = self._idle.get(job.key)
            if idle:
                self._idle.move_to_end(job.key)
                return idle.pop()
        runner = CaseRunner(_local_settings(job))
        with self._lock:
            self.built += 1
        return runner

    def give_back(self, job: CaseJob, runner: CaseRunner) -> None:
        with self._lock:
            self._idle.setdefault(job.key, []).append(runner)
            self._idle.move_to_end(job.key)
            while len(self._idle) > RUNNERS_KEPT_PER_PROCESS:
                self._idle.popitem(last=False)


_POOL = _RunnerPool()


def _json_normal(value):
    """``value`` as JSON gives it back: tuples become lists, floats keep their bits."""
    return json.loads(json.dumps(value))


def _where() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"in-process {platform.node()}:{os.getpid()}"


def run_case(job: CaseJob, seed: int) -> dict:
    """Run the case of ``seed`` under ``job`` here (the Dask task): its stream record."""
    started_unix = time.time()
    start = time.perf_counter()
    runner = _POOL.take(job)
    built_s = time.perf_counter() - start
    metrics = run_seed(runner, seed)
    _POOL.give_back(job, runner)   # not after an exception: a runner that raised is dropped
    return {"variant": job.variant, "seed": int(seed), "case": _json_normal(metrics), "worker": _where(),
            "fingerprint": package_fingerprint(), "started_unix": started_unix,
            "runner_build_s": built_s, "compute_s": time.perf_counter() - start - built_s}


def warm_up_worker(job: CaseJob) -> int:
    """Build one runner for ``job`` in this process (kept idle for the first case); the
    number of runners this process has built."""
    _POOL.give_back(job, _POOL.take(job))
    return _POOL.built


# ---------------------------------------------------------------------------------- the stream
class CaseStream:
    """The JSON-lines report of a campaign's cases (see the module docstring)."""

    def __init__(self, path: Path, header: dict, resume: bool):
        self.path = Path(path)
        self.header = header
        self.records: dict[tuple[str, int], dict] = {}
        if resume:
            self._load()
            self._file = open(self.path, "a")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "w")
            self._write(header)

    def _load(self) -> None:
        if not self.path.exists():
            raise CampaignError(f"--resume: there is no report {self.path} to resume")
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        complete = lines[:-1]   # a last line without its newline was cut off mid-write
        if lines[-1]:
            logging.getLogger(__name__).warning(
                "%s: its last line (%d bytes) is incomplete (the run stopped while writing it); "
                "that case runs again", self.path, len(lines[-1]))
            with open(self.path, "r+b") as handle:
                handle.truncate(len(data) - len(lines[-1]))
        if not complete:
            raise CampaignError(f"--resume: {self.path} is empty, it has no header")
        try:
            header = json.loads(complete[0])
        except ValueError as exc:
            raise CampaignError(f"--resume: the first line of {self.path} is not a JSON header: {exc}") from exc
        difference = header_difference(header, self.header)
        if difference:
            raise CampaignError(f"--resume: {self.path} belongs to another campaign: {difference}")
        for number, line in enumerate(complete[1:], start=2):
            try:
                record = json.loads(line)
                key = (record["variant"], int(record["seed"]))
                record["case"]
            except (ValueError, KeyError, TypeError) as exc:
                raise CampaignError(f"--resume: line {number} of {self.path} is not a case record: {exc}") from exc
            self.records.setdefault(key, record)

    def _write(self, record: dict) -> None:
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def add(self, record: dict) -> bool:
        """Append a finished case; False (and nothing written) when it is there already."""
        key = (record["variant"], int(record["seed"]))
        if key in self.records:
            return False
        self.records[key] = record
        self._write(record)
        return True

    def close(self) -> None:
        self._file.close()


def _flatten(value, prefix: str = "") -> dict:
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            out.update(_flatten(item, f"{prefix}.{key}" if prefix else str(key)))
        return out
    return {prefix: value}


def header_difference(found: dict, wanted: dict) -> str:
    """'' when a stream's header ``found`` matches this campaign's ``wanted``; else the
    first differing setting, named, with both values."""
    if found.get("format") != wanted["format"]:
        return f"format {found.get('format')!r}, this campaign writes {wanted['format']!r}"
    if set(found.get("variants", {})) != set(wanted["variants"]):
        return (f"variants {sorted(found.get('variants', {}))}, this campaign runs {sorted(wanted['variants'])} "
                f"(--compare-rate-limit differs)")
    for name, settings in wanted["variants"].items():
        have, want = _flatten(found["variants"][name]), _flatten(settings)
        for key in sorted(set(have) | set(want)):
            if have.get(key, "<absent>") != want.get(key, "<absent>"):
                return (f"variant {name}: setting {key} = {have.get(key, '<absent>')!r} there, "
                        f"{want.get(key, '<absent>')!r} now")
    if found.get("fingerprint") != wanted["fingerprint"]:
        return (f"package fingerprint {found.get('fingerprint')!r} there, {wanted['fingerprint']!r} now "
                f"(the package or a numeric library changed since)")
    return ""


# ---------------------------------------------------------------------------------- progress
class Progress:
    """A line on ``out`` every ``every_s`` seconds and at the end: cases done/total,
    cases per second of this run, time left, the worst penetration and the smallest
    clearance so far (over every variant; the variant is named when it is not the
    configured one)."""

    def __init__(self, total: int, every_s: float = DEFAULT_PROGRESS_EVERY_S, out: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.total, self.every_s, self.out, self.clock = total, every_s, out or sys.stderr, clock
        self.done = 0
        self.resumed = 0
        self.ran = 0
        self.started = clock()
        self._last_line = self.started
        self.worst_penetration = None   # (m, wall, seed, variant)
        self.min_clearance = None

    def _track(self, record: dict) -> None:
        case = record["case"]
        for wall, depth in case["penetration_m"].items():
            if self.worst_penetration is None or depth > self.worst_penetration[0]:
                self.worst_penetration = (depth, wall, record["seed"], record["variant"])
        for wall, clearance in case["clearance_m"].items():
            if clearance is not None and (self.min_clearance is None or clearance < self.min_clearance[0]):
                self.min_clearance = (clearance, wall, record["seed"], record["variant"])

    def add_resumed(self, record: dict) -> None:
        self.done += 1
        self.resumed += 1
        self._track(record)

    def add(self, record: dict) -> None:
        self.done += 1
        self.ran += 1
        self._track(record)
        now = self.clock()
        if now - self._last_line >= self.every_s or self.done == self.total:
            self._last_line = now
            print(self.line(), file=self.out, flush=True)

    @staticmethod
    def _describe(entry) -> str:
        if entry is None:
            return "none yet"
        value, wall, seed, variant = entry
        where = f"seed {seed}" + ("" if variant == MAIN_VARIANT else f", {variant}")
        return f"{1000 * value:.2f} mm ({wall}, {where})"

    def line(self) -> str:
        elapsed = self.clock() - self.started
        rate = self.ran / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s left" if rate > 0 else "time left unknown"
        resumed = f" ({self.resumed} from the report)" if self.resumed else ""
        return (f"[campaign] {self.done}/{self.total} cases{resumed}, {rate:.2f} cases/s, {eta}; "
                f"worst penetration {self._describe(self.worst_penetration)}, "
                f"min clearance {self._describe(self.min_clearance)}")


# ---------------------------------------------------------------------------------- the cluster
def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _check_address(address: str) -> None:
    """Raises CampaignError unless ``address`` reads as a Dask scheduler address
    (``tcp://HOST:PORT``, ``tls://HOST:PORT``; ``HOST:PORT`` means tcp)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            host, _ = parse_host_port(location)
            if not host:
                raise ValueError("no host")
    except (ValueError, TypeError) as exc:
        raise CampaignError(f"{address!r} is not a Dask scheduler address (tcp://HOST:PORT): {exc}") from None


class Cluster:
    """A ``distributed.Client`` on an existing scheduler (``address``) or on a
    :class:`distributed.LocalCluster` of ``workers`` single-threaded processes on the
    loopback; a context manager that closes what it opened.

    Raises (on entering):
        CampaignError: the scheduler cannot be reached, or has no worker, within
            ``connect_timeout_s``; ``workers`` < 1.
    """

    def __init__(self, address: str | None = None, workers: int | None = None,
                 connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S):
        import dask

        self.address = address or dask.config.get("scheduler-address", None)
        if address is None and self.address and workers is not None:
            raise CampaignError(f"--workers sizes a local cluster, but DASK_SCHEDULER_ADDRESS (Dask's "
                                f"scheduler-address) names the cluster at {self.address}: give one of them")
        self.workers = workers
        self.connect_timeout_s = connect_timeout_s
        self.client = None
        self._cluster = None
        if self.address is None and workers is not None and not (isinstance(workers, int) and workers >= 1):
            raise CampaignError(f"--workers must be a whole number >= 1, got {workers!r}")
        if not (math.isfinite(connect_timeout_s) and connect_timeout_s > 0.0):
            raise CampaignError(f"--connect-timeout must be > 0 s, got {connect_timeout_s!r}")

    @property
    def description(self) -> str:
        if self.address:
            return f"the Dask cluster at {self.address}"
        return f"a local Dask cluster of {self.workers or _cores()} worker processes"

    def __enter__(self) -> "Cluster":
        from distributed import Client, LocalCluster

        if self.address:
            _check_address(self.address)
            try:
                self.client = Client(self.address, timeout=self.connect_timeout_s, set_as_default=False)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise CampaignError(f"cannot reach the Dask scheduler at {self.address!r} within "
                                    f"{self.connect_timeout_s:g} s: {exc}") from None
            try:
                self.client.wait_for_workers(1, timeout=self.connect_timeout_s)
            except (TimeoutError, OSError) as exc:
                self.client.close()
                raise CampaignError(f"the Dask scheduler at {self.address} has no worker after "
                                    f"{self.connect_timeout_s:g} s (start one: dask worker {self.address}): "
                                    f"{exc}") from None
        else:
            self._cluster = LocalCluster(n_workers=self.workers or _cores(), threads_per_worker=1, processes=True,
                                         host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                         silence_logs=logging.ERROR)
            self.client = Client(self._cluster, set_as_default=False)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()


# ---------------------------------------------------------------------------------- a campaign
@dataclass
class CampaignResult:
    cases: dict[str, list[dict]]   # variant -> the metrics of every seed, in the order of the seeds
    ran: int                       # cases run by this call
    resumed: int                   # cases taken from the report
    where: str
    records: dict[tuple[str, int], dict]


def campaign_header(jobs: Iterable[CaseJob]) -> dict:
    jobs = list(jobs)
    return {"format": STREAM_FORMAT, "fingerprint": package_fingerprint(),
            "variants": {job.variant: describe_settings(job) for job in jobs}}


def run_campaign(seeds, variants: dict[str, RunSettings], stream_path: Path, *, cluster: Cluster | None = None,
                 client=None, in_process: bool = False, resume: bool = False,
                 progress_every_s: float = DEFAULT_PROGRESS_EVERY_S, progress_out: TextIO | None = None,
                 warm_up: bool = False) -> CampaignResult:
    """Run every (variant, seed) not already in the stream (with ``resume``) on a Dask
    cluster — ``client``'s, ``cluster``'s (entered here when not yet), else a new
    :class:`Cluster` — or with ``in_process`` here, streaming each case to ``stream_path``.
    ``warm_up``: every worker builds its runners before the first case (the benchmark).

    Raises:
        CampaignError: bad input (see :class:`Cluster`, :class:`CaseStream`), or a
            worker with another package fingerprint.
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
