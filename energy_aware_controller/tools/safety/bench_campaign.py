"""Safety Monte Carlo campaign throughput on dask.distributed: cases per second with 1 and
2 local worker processes, and the overhead per case against the bare case.

For each cluster size W, a :class:`distributed.LocalCluster` of W single-threaded worker
processes on the loopback is started and each worker builds its runner (a campaign
builds it with its first case: a one-off cost, reported as ``warm_up_s``). Then, in
``--rounds`` rounds on consecutive blocks of seeds, interleaved so that both see the same
load of a shared machine:

1. **floor**: the block's cases timed one by one in this process on a runner built
   beforehand (:func:`.case_runner.run_seed`): no scheduler, no serialisation, no stream;
2. **cluster**: the same block as a campaign (:func:`.campaign.run_campaign`, streaming to
   a scratch file) on the W workers.

Overhead, from the floor of the same round:

* campaign: (wall × W − Σ bare) / Σ bare, over every round — everything the cluster adds;
* per case: (slot − bare) / bare, a case's slot on its worker running from the end of the
  worker's previous case (for its first, from the submission) to the end of this one;
  medians and p99 over the cases. Split into the **scheduling** part, (slot − run on the
  worker) / bare — the gap before the case, the task's own bookkeeping — and the
  **worker** part, (run on the worker − bare) / bare: the same code in another process,
  which grows with what else runs on the cores (with W workers on W cores, any other
  load shares the cores with the workers).

Target: scheduling overhead ≤ 5 % of the bare case time. Writes
``bench_results/monte_carlo_campaign.json``.

    python -m energy_aware_controller.tools.safety.bench_campaign [--cases 30] [--rounds 3] [--seconds 6] \
        [--workers 1 2]
"""
from __future__ import annotations

import argparse
import io
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..bench.stats import cpu_time_ticks, machine_info, steal_pct, write_json
from .campaign import run_campaign
from .case_job import MAIN_VARIANT, make_job
from .case_stream import STREAM_FILE
from .case_task import warm_up_worker
from .case_runner import CaseRunner, run_seed
from .monte_carlo import DEFAULT_SEED
from .run_settings import RunSettings

TARGET_OVERHEAD = 0.05


def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {"median": float(np.median(values)), "p99": float(np.percentile(values, 99)),
            "max": float(values.max()), "mean": float(values.mean()), "samples": int(values.size)}


def bare_cases(runner: CaseRunner, seeds) -> tuple[dict[int, float], dict[int, dict]]:
    """Each seed's case timed alone in this process on ``runner``, and its metrics."""
    times, cases = {}, {}
    for seed in seeds:
        start = time.perf_counter()
        metrics = run_seed(runner, seed)
        times[seed] = time.perf_counter() - start
        cases[seed] = json.loads(json.dumps(metrics))
    return times, cases


def slots_s(records, submitted_unix: float) -> dict[int, float]:
    """Each case's slot on its worker: from the end of the worker's previous case (the
    first: from ``submitted_unix``) to the end of this one."""
    out, previous_end = {}, {}
    for r in sorted(records, key=lambda r: r["started_unix"]):
        end = r["started_unix"] + r["runner_build_s"] + r["compute_s"]
        out[r["seed"]] = end - previous_end.get(r["worker"], submitted_unix)
        previous_end[r["worker"]] = end
    return out


def measure(seeds, settings: RunSettings, workers: int, rounds: int, runner: CaseRunner) -> dict:
    """Interleaved floor and cluster rounds on W = ``workers`` local worker processes."""
    from distributed import Client, LocalCluster

    variants = {MAIN_VARIANT: settings}
    blocks = [list(block) for block in np.array_split(np.array(seeds), rounds) if block.size]
    bare, slot, compute, walls, identical, per_worker = {}, {}, {}, [], True, {}
    steal_start = cpu_time_ticks()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster, set_as_default=False) as client, tempfile.TemporaryDirectory() as scratch:
        client.wait_for_workers(workers)
        start = time.perf_counter()
        client.run(warm_up_worker, make_job(MAIN_VARIANT, settings))
        warm_up_s = time.perf_counter() - start
        for number, block in enumerate(blocks):
            block = [int(s) for s in block]
            times, cases = bare_cases(runner, block)
            bare.update(times)
            submitted_unix = time.time()
            start = time.perf_counter()
            result = run_campaign(block, variants, Path(scratch) / f"{number}-{STREAM_FILE}", client=client,
                                  progress_out=io.StringIO())
            walls.append(time.perf_counter() - start)
            records = list(result.records.values())
            slot.update(slots_s(records, submitted_unix))
            compute.update({r["seed"]: r["compute_s"] for r in records})
            for r in records:
                per_worker[r["worker"]] = per_worker.get(r["worker"], 0) + 1
            identical &= (json.dumps(result.cases[MAIN_VARIANT], sort_keys=True)
                          == json.dumps([cases[s] for s in block], sort_keys=True))
    wall_s, total_bare = sum(walls), sum(bare.values())
    overhead = [(slot[s] - bare[s]) / bare[s] for s in seeds]
    scheduling = [(slot[s] - compute[s]) / bare[s] for s in seeds]
    worker = [(compute[s] - bare[s]) / bare[s] for s in seeds]
    return {
        "workers": workers, "cases": len(seeds), "rounds": len(blocks),
        "bare_case_s": _stats(list(bare.values())),
        "wall_s": wall_s, "cases_per_s": len(seeds) / wall_s, "wall_per_case_s": wall_s / len(seeds),
        "bare_cases_per_s_one_core": len(seeds) / total_bare,
        "campaign_overhead": (wall_s * workers - total_bare) / total_bare,
        "per_case_overhead": _stats(overhead),
        "per_case_scheduling_overhead": _stats(scheduling),
        "per_case_worker_overhead": _stats(worker),
        "scheduling_ms_per_case": _stats([1000.0 * (slot[s] - compute[s]) for s in seeds]),
        "warm_up_s": warm_up_s, "cases_per_worker": per_worker, "steal_pct": steal_pct(steal_start, cpu_time_ticks()),
        "metrics_identical_to_in_process": bool(identical),
    }


def _pct(stats: dict) -> str:
    return f"median {100 * stats['median']:+.1f} %, p99 {100 * stats['p99']:+.1f} %"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=30, help="cases per cluster size")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved floor/cluster rounds per cluster size")
    parser.add_argument("--seconds", type=float, default=6.0, help="simulated time per case (s)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="cluster sizes to measure")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--output", default="bench_results/monte_carlo_campaign.json")
    args = parser.parse_args(argv)
    if args.cases < 2 or not 1 <= args.rounds <= args.cases or any(w < 1 for w in args.workers):
        parser.error("--cases must be >= 2, --rounds in [1, cases], every --workers >= 1")
    settings = RunSettings(seconds=args.seconds)
    seeds = list(range(args.seed, args.seed + args.cases))
    machine_before = machine_info()
    runner = CaseRunner(settings)
    runs = []
    for workers in args.workers:
        run = measure(seeds, settings, workers, args.rounds, runner)
        runs.append(run)
        print(f"{workers} worker(s), {run['cases']} cases of {args.seconds:g} s: {run['cases_per_s']:.3f} cases/s "
              f"({run['wall_per_case_s']:.3f} s wall per case); bare case in-process (same rounds): median "
              f"{run['bare_case_s']['median']:.3f} s, p99 {run['bare_case_s']['p99']:.3f} s "
              f"({run['bare_cases_per_s_one_core']:.3f} cases/s on one core)")
        print(f"  overhead against the bare case: campaign {100 * run['campaign_overhead']:+.1f} %; per case "
              f"{_pct(run['per_case_overhead'])} = scheduling {_pct(run['per_case_scheduling_overhead'])} "
              f"({run['scheduling_ms_per_case']['median']:.1f} ms median) + the worker's run "
              f"{_pct(run['per_case_worker_overhead'])}; steal {run['steal_pct']:.1f} %; warm-up "
              f"{run['warm_up_s']:.1f} s; metrics identical to in-process: {run['metrics_identical_to_in_process']}")
    met = [bool(r["per_case_scheduling_overhead"]["median"] <= TARGET_OVERHEAD) for r in runs]
    payload = {"benchmark": "monte_carlo_campaign",
               "settings": {"cases": args.cases, "rounds": args.rounds, "seconds": args.seconds, "seed": args.seed},
               "runs": runs, "target_scheduling_overhead": TARGET_OVERHEAD, "met": met,
               "machine_before": machine_before, "machine_after": machine_info()}
    path = write_json(args.output, payload)
    print(f"target: scheduling overhead <= {100 * TARGET_OVERHEAD:.0f} % of the bare case (median): "
          + ", ".join(f"{r['workers']} worker(s) {'met' if ok else 'not met'}" for r, ok in zip(runs, met))
          + f"; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
