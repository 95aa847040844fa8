"""Safety Monte Carlo campaign throughput on dask.distributed: cases per second with 1 and
2 local worker processes, and the scheduling overhead per case against the bare case.

1. **Floor**: the bare case time, each seed's case timed alone in this process on a
   runner built beforehand (:func:`..monte_carlo.run_seed`): what a case costs with no
   scheduler, no serialisation, no stream.
2. **Cluster**: the same seeds as a campaign (:func:`.campaign.run_campaign`, streaming
   to a scratch file) on a :class:`distributed.LocalCluster` of W single-threaded worker
   processes on the loopback, each worker's runner built before the clock starts (a
   campaign builds it with its first case; that one-off cost, ``runner_build_s``, is
   reported apart).

Overhead, from the floor of the same run:

* campaign: (wall × W − Σ bare) / Σ bare — everything the cluster adds, the time after
  the last case included;
* per case: (slot − bare) / bare, where a case's slot on its worker runs from the end of
  the worker's previous case (for its first, from the submission) to the end of this
  one: the scheduling gap before it plus its own run; medians and p99 over the cases;
* split into the gap alone (ms per case) and the run on the worker against the bare
  case (``compute / bare``): on a machine whose cores are also used by other work, the
  second grows with that load, not with the scheduler.

Target: campaign overhead ≤ 5 % of the bare case time. Writes
``bench_results/monte_carlo_campaign.json``.

    python -m energy_aware_controller.safety.bench_campaign [--cases 30] [--seconds 6] [--workers 1 2]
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
from .campaign import MAIN_VARIANT, STREAM_FILE, make_job, run_campaign, warm_up_worker
from .monte_carlo import DEFAULT_SEED, CaseRunner, RunSettings, run_seed

TARGET_OVERHEAD = 0.05


def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {"median": float(np.median(values)), "p99": float(np.percentile(values, 99)),
            "max": float(values.max()), "mean": float(values.mean()), "samples": int(values.size)}


def bare_case_times_s(seeds, settings: RunSettings) -> tuple[dict[int, float], dict[int, dict]]:
    """Each seed's case timed alone in this process (the runner built before), and its metrics."""
    runner = CaseRunner(settings)
    times, cases = {}, {}
    for seed in seeds:
        start = time.perf_counter()
        metrics = run_seed(runner, seed)
        times[seed] = time.perf_counter() - start
        cases[seed] = json.loads(json.dumps(metrics))
    return times, cases


def cluster_run(seeds, settings: RunSettings, workers: int, bare_s: dict[int, float], bare_cases: dict) -> dict:
    """The seeds as a campaign on a local cluster of ``workers`` processes; the overheads."""
    from distributed import Client, LocalCluster

    variants = {MAIN_VARIANT: settings}
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster, set_as_default=False) as client, tempfile.TemporaryDirectory() as scratch:
        client.wait_for_workers(workers)
        build_start = time.perf_counter()
        client.run(warm_up_worker, make_job(MAIN_VARIANT, settings))
        warm_up_s = time.perf_counter() - build_start
        steal_start = cpu_time_ticks()
        submitted_unix = time.time()
        start = time.perf_counter()
        result = run_campaign(seeds, variants, Path(scratch) / STREAM_FILE, client=client,
                              progress_out=io.StringIO())
        wall_s = time.perf_counter() - start
        steal = steal_pct(steal_start, cpu_time_ticks())
    records = sorted(result.records.values(), key=lambda r: r["started_unix"])
    slots, gaps, inflation, per_worker = {}, {}, {}, {}
    previous_end: dict[str, float] = {}
    for r in records:
        end = r["started_unix"] + r["runner_build_s"] + r["compute_s"]
        begin = previous_end.get(r["worker"], submitted_unix)
        slots[r["seed"]] = end - begin
        gaps[r["seed"]] = max(0.0, r["started_unix"] - begin)
        inflation[r["seed"]] = r["compute_s"] / bare_s[r["seed"]]
        previous_end[r["worker"]] = end
        per_worker[r["worker"]] = per_worker.get(r["worker"], 0) + 1
    total_bare = sum(bare_s[s] for s in seeds)
    per_case = [(slots[s] - bare_s[s]) / bare_s[s] for s in seeds]
    return {
        "workers": workers, "cases": len(seeds), "wall_s": wall_s, "cases_per_s": len(seeds) / wall_s,
        "wall_per_case_s": wall_s / len(seeds),
        "campaign_overhead": (wall_s * workers - total_bare) / total_bare,
        "per_case_overhead": _stats(per_case),
        "scheduling_gap_ms": _stats(np.array([gaps[s] for s in seeds]) * 1000.0),
        "compute_over_bare": _stats([inflation[s] for s in seeds]),
        "runner_build_s_in_campaign": max(r["runner_build_s"] for r in records),   # ~0: built before
        "warm_up_s": warm_up_s, "cases_per_worker": per_worker, "steal_pct": steal,
        "metrics_identical_to_the_floor_run": (json.dumps(result.cases[MAIN_VARIANT], sort_keys=True)
                                               == json.dumps([bare_cases[s] for s in seeds], sort_keys=True)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=30, help="cases per configuration")
    parser.add_argument("--seconds", type=float, default=6.0, help="simulated time per case (s)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="cluster sizes to measure")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--output", default="bench_results/monte_carlo_campaign.json")
    args = parser.parse_args(argv)
    if args.cases < 2 or any(w < 1 for w in args.workers):
        parser.error("--cases must be >= 2 and every --workers >= 1")
    settings = RunSettings(seconds=args.seconds)
    seeds = list(range(args.seed, args.seed + args.cases))
    load_before = machine_info()
    steal_start = cpu_time_ticks()
    bare, bare_cases = bare_case_times_s(seeds, settings)
    floor = {"bare_case_s": _stats(list(bare.values())), "cases_per_s_one_core": len(seeds) / sum(bare.values()),
             "steal_pct": steal_pct(steal_start, cpu_time_ticks())}
    print(f"bare case ({args.seconds:g} s simulated, in-process): median {floor['bare_case_s']['median']:.3f} s, "
          f"p99 {floor['bare_case_s']['p99']:.3f} s -> {floor['cases_per_s_one_core']:.3f} cases/s on one core "
          f"(steal {floor['steal_pct']:.1f} %)")
    runs = []
    for workers in args.workers:
        run = cluster_run(seeds, settings, workers, bare, bare_cases)
        runs.append(run)
        print(f"{workers} worker(s): {run['cases_per_s']:.3f} cases/s ({run['wall_per_case_s']:.3f} s wall per case); "
              f"campaign overhead {100 * run['campaign_overhead']:+.1f} % of the bare case time; per case median "
              f"{100 * run['per_case_overhead']['median']:+.1f} %, p99 {100 * run['per_case_overhead']['p99']:+.1f} %; "
              f"scheduling gap median {run['scheduling_gap_ms']['median']:.1f} ms, p99 "
              f"{run['scheduling_gap_ms']['p99']:.1f} ms; run on the worker / bare: median "
              f"{run['compute_over_bare']['median']:.3f}, p99 {run['compute_over_bare']['p99']:.3f}; "
              f"steal {run['steal_pct']:.1f} %; metrics identical to the in-process run: "
              f"{run['metrics_identical_to_the_floor_run']}")
    gap_share = [r["scheduling_gap_ms"]["median"] / 1000.0 / floor["bare_case_s"]["median"] for r in runs]
    payload = {"benchmark": "monte_carlo_campaign", "settings": {"cases": args.cases, "seconds": args.seconds,
                                                                  "seed": args.seed},
               "floor": floor, "runs": runs, "target_campaign_overhead": TARGET_OVERHEAD,
               "scheduling_gap_over_bare_median": gap_share,
               "met": [bool(r["campaign_overhead"] <= TARGET_OVERHEAD) for r in runs],
               "machine_before": load_before, "machine_after": machine_info()}
    path = write_json(args.output, payload)
    print(f"target: campaign overhead <= {100 * TARGET_OVERHEAD:.0f} %: "
          + ", ".join(f"{r['workers']} worker(s) {'met' if ok else 'not met'}" for r, ok in zip(runs, payload["met"]))
          + f"; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
