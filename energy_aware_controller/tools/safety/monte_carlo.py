"""Safety Monte Carlo: random goals and random shoves against the virtual walls.

Each case is drawn from its own integer seed, so any case can be replayed alone
(``--replay SEED``) and gives the same numbers. A case:

* starts the MuJoCo arm at rest at :data:`IIWA7_START_POSE_RAD` (checked to be inside
  every wall) and closes the loop with the core :class:`ControlLoop` in-process
  (:class:`...sim.closed_loop.ClosedLoop`) at the simulator's 1 kHz — no ROS, so it is
  fast and deterministic; the command computed from the state of tick k acts from
  tick k + d (``command_delay_ticks``, default 1: a real-time loop answering after the
  next state, FRI's one-cycle turnaround), and the controller is told that d
  (``loop_delay_ticks``) when its schema has it; with ``encoder_resolution_rad`` > 0 it
  sees quantised, differenced joint states;
* sends one random goal at ``goal_time_s``: a pose around the workspace, either inside
  the allowed region or 5–25 cm beyond one of the walls C1–C3 (the walls must hold);
  orientation = the start flange orientation turned by up to 0.5 rad;
* shoves one random link (link_3 … link_7) at its origin: random direction, peak
  0–150 N, 0.2–3 s long, ramped in and out linearly.

Measured per case, from the plant's link origins (MuJoCo, not the controller's model):

* **penetration** per wall: how far any constrained point got behind the wall's plane
  while its projection lies on the rectangle (target: 0), and the closest approach
  (clearance);
* **stored energy** T + λU (the controller's tick) outside the shoves vs E_max; T alone
  can exceed E_max while or just after someone shoves the arm, so the shove windows
  are left out (and reported separately);
* **torque**: every command finite, and max |τ| per joint vs the torque limits;
* **oscillation index**: wall-normal velocity reversals of points inside an activation
  zone beyond the one an approach-and-retreat needs, per second spent in zones;
* **every joint's oscillation** (:mod:`..experiments.oscillation`, the experiments'
  measures): velocity reversals in its joint-limit field, its velocity and commanded
  torque above 5 Hz over the whole run and outside the shove (a shove that throws the
  arm against a field makes a thump; a limit cycle goes on after it), judged against
  :data:`.case_metrics.OSCILLATION_LIMITS` outside the shove;
* **resistibility** of the shove: the joint torques g(q) − J_p(q)ᵀ F that hold the arm
  still against the shove force F on its link origin, at the plant configurations
  while the shove is at its peak; resistible when every joint needs at most
  1 − :data:`.resistibility.RESISTIBILITY_MARGIN` of its torque limit at every one of them. A
  penetration in a resistible case is the controller's fault.

    scripts/safety_monte_carlo [--cases N] [--seconds S] [--compare-rate-limit]
                               [--delay D] [--encoder-resolution RAD]
                               [--scheduler tcp://HOST:8786 | --workers W | --in-process] [--resume]
    scripts/safety_monte_carlo --replay SEED

The cases run on ``dask.distributed`` (:mod:`.campaign`): a local cluster of one worker
process per core by default, an existing cluster with ``--scheduler`` (or
``DASK_SCHEDULER_ADDRESS``); the metrics are the same wherever a case ran. Reports
``results/safety/monte_carlo.json`` and ``monte_carlo.png``; the cases stream to
``monte_carlo.cases.jsonl`` as they finish (``--resume`` runs only the missing ones).

This module is the command line; the pieces, one concept each: :mod:`.case_sampling`
(a case from its seed), :mod:`.run_settings` (what every case of a run shares),
:mod:`.shaping_variants` (the whole-sum rate limit and the compared variants),
:mod:`.case_runner` (one case simulated), :mod:`.case_metrics` and
:mod:`.resistibility` (what a case measured), :mod:`.aggregate` (a run's worst numbers),
:mod:`.report` (the campaign's report and plot).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path

from ...errors import ConfigError, InputError
from .case_metrics import SHOVE_SETTLE_S
from .case_runner import CaseRunner, run_cases
from .report import plot_report, run_report
from .run_settings import SHAPINGS, RunSettings
from .shaping_variants import campaign_variants

DEFAULT_SEED = 20200
DEFAULT_OUTPUT = Path("results") / "safety"


def _print_summary(label: str, summary: dict) -> None:
    print(f"{label}: {summary['cases']} cases")
    for wall, worst in summary["max_penetration_m"].items():
        clear = summary["min_clearance_m"][wall]
        clear_text = f"{1000 * clear['value']:.2f} mm (seed {clear['seed']})" if clear else "never on it"
        print(f"  {wall}: max penetration {1000 * worst['value']:.2f} mm (seed {worst['seed']}), "
              f"closest approach {clear_text}")
    energy = summary["max_stored_energy_outside_shoves_j"]
    settled = summary["max_stored_energy_after_recovery_j"]
    gain = summary["max_kinetic_energy_gain_after_release_j"]
    print(f"  stored energy T + lambda U (E_max {summary['e_max_j']} J): shove-free ticks max {energy['value']:.3f} J "
          f"(seed {energy['seed']}; over E_max: {len(summary['cases_over_e_max_outside_shoves'])} cases); "
          f"after T fell back to E_max: max {settled['value']:.4f} J (seed {settled['seed']}; over: "
          f"{summary['cases_over_e_max_after_recovery'] or 'none'}); "
          f"longest recovery {summary['max_recovery_s']:.2f} s")
    if gain:
        print(f"  largest kinetic energy gain after a release: {gain['value']:.3f} J (seed {gain['seed']})")
    print(f"  torques finite: {summary['all_torques_finite']}; max |tau|/limit per joint "
          + " ".join(f"{v:.2f}" for v in summary["max_torque_over_limit_per_joint"]))
    osc = summary["oscillation_index_per_s"]
    hf = summary["high_frequency_torque_rms_nm"]
    print(f"  delay {summary['command_delay_ticks']} ticks "
          f"(controller told: {summary['controller_loop_delay_ticks']}), "
          f"encoder resolution {summary['encoder_resolution_rad']:g} rad")
    print(f"  oscillation index: max {osc['max']:.3f}/s (seed {osc['seed']}), mean {osc['mean']:.3f}/s; "
          f"commanded torque RMS above 5 Hz (worst joint of a case): median {hf['median']:.3f} N m, "
          f"max {hf['max']:.2f} N m (seed {hf['seed']}); by FFT of the record (earlier reports): median "
          f"{summary['high_frequency_torque_rms_fft_nm']['median']:.2f}, max "
          f"{summary['high_frequency_torque_rms_fft_nm']['max']:.2f} N m")
    quiet = summary["high_frequency_torque_rms_outside_shove_nm"]
    print(f"  ... outside the shove (before it and from {SHOVE_SETTLE_S} s after it): "
          f"median {quiet['median']:.3f} N m, max {quiet['max']:.2f} N m (seed {quiet['seed']})")
    torque_hf = summary["joint_command_high_frequency_rms_nm"]
    velocity_hf = summary["joint_velocity_high_frequency_rms_rad_per_s"]
    print("  per joint, median / max: torque above 5 Hz "
          + " ".join(f"{a:.3f}/{b:.2f}" for a, b in zip(torque_hf["median"], torque_hf["max"]))
          + " N m; velocity above 5 Hz "
          + " ".join(f"{a:.4f}/{b:.3f}" for a, b in zip(velocity_hf["median"], velocity_hf["max"]))
          + " rad/s; reversals in the joint-limit field max "
          + " ".join(map(str, summary["max_joint_reversals_in_field"])))
    print(f"  cases over an oscillation limit: {len(summary['oscillating_cases'])}"
          + (" (" + ", ".join(str(c["seed"]) for c in summary["oscillating_cases"][:20]) + ")"
             if summary["oscillating_cases"] else ""))
    worst = summary["worst_case"]
    print(f"  shoves the joints can resist (margin {summary['resistibility_margin']:.0%}): "
          f"{summary['resistible_cases']} of {summary['cases']}; penetrating among them: "
          f"{[c['seed'] for c in summary['penetrating_resistible_cases']] or 'none'}; "
          f"worst case: seed {worst['seed']}, "
          f"{1000 * worst['penetration_m']:.2f} mm ({worst['wall']}), "
          f"{'resistible' if worst['resistible'] else 'irresistible'} "
          f"(holding torque {worst['holding_torque_over_limit']:.2f} of a limit)")
    print(f"  rate-limited ticks while a wall field acts: {summary['rate_limited_ticks_with_wall_active']} of "
          f"{summary['wall_active_ticks']} "
          f"(largest hold-back {summary['max_rate_deficit_with_wall_active_nm']:.2f} N m)")
    if summary["penetrating_cases"]:
        print("  penetrating cases (replay with --replay SEED): "
              + ", ".join(str(c["seed"]) for c in summary["penetrating_cases"]))
    if summary["failed_cases"]:
        print(f"  failed cases: {summary['failed_cases']}")


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=200, help="number of random cases N")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED,
                        help="seed of the first case (the cases use seed, seed+1, ...)")
    parser.add_argument("--seconds", type=float, default=6.0, help="simulated time per case (s)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on the Dask cluster of this scheduler, e.g. tcp://HOST:8786 (default: "
                            "$DASK_SCHEDULER_ADDRESS, else a local cluster)")
    where.add_argument("--workers", type=int, default=None, metavar="W",
                       help="worker processes of the local cluster (default: one per core)")
    where.add_argument("--in-process", action="store_true", help="no Dask: the cases one after the other here")
    parser.add_argument("--resume", action="store_true",
                        help="run only the cases missing from OUTPUT/monte_carlo.cases.jsonl (same settings)")
    parser.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                        help="how long to wait for the scheduler and its first worker (s)")
    parser.add_argument("--progress-every", type=float, default=10.0, metavar="S",
                        help="seconds between progress lines on stderr")
    parser.add_argument("--config", default="", help="controller YAML (default: the packaged iiwa7.yaml)")
    parser.add_argument("--rate-limit", type=float, default=None,
                        help="torque_rate_limit_nm_per_s override (0 = off; default: the config's)")
    parser.add_argument("--shaping", choices=SHAPINGS, default="core",
                        help="core = the ControlLoop's; whole_sum = the rate limit on the whole sum (the old shaping)")
    parser.add_argument("--compare-rate-limit", action="store_true",
                        help="run every case again with the rate limit off and with it on the whole sum")
    parser.add_argument("--delay", type=int, default=1, metavar="D",
                        help="ticks between a command and the plant applying it (0-3 for the stability caps; "
                             "default 1, a real-time loop or FRI); the controller's loop_delay_ticks is set to it")
    parser.add_argument("--encoder-resolution", type=float, default=0.0, metavar="RAD",
                        help="joint encoder resolution (rad); > 0 feeds the controller quantised positions and "
                             "differenced velocities (default 0: exact)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, metavar="SEED",
                        help="run exactly these seeds (e.g. the penetrating cases of a report)")
    parser.add_argument("--replay", type=int, default=None, metavar="SEED", help="run only this seed's case")
    parser.add_argument("--output", default=str(DEFAULT_OUTPUT), help="report directory")
    args = parser.parse_args(argv)
    if args.cases < 1:
        parser.error(f"--cases must be >= 1, got {args.cases}")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0.0):
        parser.error(f"--connect-timeout must be > 0, got {args.connect_timeout}")
    if not (math.isfinite(args.progress_every) and args.progress_every >= 0.0):
        parser.error(f"--progress-every must be >= 0, got {args.progress_every}")
    if args.replay is not None:
        seeds = [args.replay]
    elif args.seeds:
        seeds = list(args.seeds)
    else:
        seeds = list(range(args.seed, args.seed + args.cases))
    from .campaign_errors import CampaignError, CaseFailed
    from .case_stream import STREAM_FILE
    from .dask_cluster import Cluster

    output = Path(args.output)
    # Ctrl-C and SIGTERM stop the campaign and keep the finished cases, also where the
    # shell started this process with SIGINT ignored (a background job, a CI runner):
    # Python keeps an inherited SIG_IGN instead of raising KeyboardInterrupt
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        settings = RunSettings(seconds=args.seconds, config_file=args.config,
                               torque_rate_limit_nm_per_s=args.rate_limit, shaping=args.shaping,
                               command_delay_ticks=args.delay, encoder_resolution_rad=args.encoder_resolution)
        if args.replay is not None:
            print(json.dumps(run_cases(seeds, settings)[0], indent=2))
            return 0
        for variant in campaign_variants(settings, args.compare_rate_limit).values():
            CaseRunner(variant)   # bad settings fail here, with their ConfigError, before any worker starts
        output.mkdir(parents=True, exist_ok=True)
        campaign = {"in_process": args.in_process, "resume": args.resume, "progress_every_s": args.progress_every}
        if not args.in_process:
            campaign["cluster"] = Cluster(args.scheduler, args.workers, args.connect_timeout)
            with campaign["cluster"]:
                report = run_report(seeds, settings, args.compare_rate_limit, output / STREAM_FILE, **campaign)
        else:
            report = run_report(seeds, settings, args.compare_rate_limit, output / STREAM_FILE, **campaign)
    except (ConfigError, InputError, CampaignError) as exc:
        print(f"safety_monte_carlo: {exc}", file=sys.stderr)
        return 2
    except CaseFailed as exc:
        print(f"safety_monte_carlo: {exc}; the finished cases are in {output / STREAM_FILE} (--resume)",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"safety_monte_carlo: interrupted; the finished cases are in {output / STREAM_FILE} (--resume)",
              file=sys.stderr)
        return 130
    partial = output / "monte_carlo.json.partial"
    partial.write_text(json.dumps(report, indent=1))
    os.replace(partial, output / "monte_carlo.json")
    plot_report(report, output / "monte_carlo.png")
    _print_summary(f"rate limit {report['settings']['rate_limit_nm_per_s']:g} N m/s, shaping {args.shaping}",
                   report["aggregate"])
    for name, variant in report.get("variants", {}).items():
        _print_summary(name, variant["aggregate"])
    print(f"wrote {output / 'monte_carlo.json'} and {output / 'monte_carlo.png'} "
          f"({report['wall_time_s']:.0f} s; cases run: {report['campaign']['cases_run']} on "
          f"{report['campaign']['where']}, {report['campaign']['cases_resumed']} taken from {output / STREAM_FILE})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
