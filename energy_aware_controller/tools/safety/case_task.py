"""The Dask task of a campaign: one case on a worker, on a runner the worker process keeps."""
from __future__ import annotations

import hashlib
import json
import os
import platform
import tempfile
import threading
import time
from collections import OrderedDict
from dataclasses import replace
from pathlib import Path

from .case_job import CaseJob
from .case_runner import CaseRunner, run_seed
from .package_fingerprint import package_fingerprint
from .run_settings import RunSettings

RUNNERS_KEPT_PER_PROCESS = 4   # distinct settings whose runners a worker keeps (variants of a campaign)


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
