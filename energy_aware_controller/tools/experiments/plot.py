"""``ros2 run energy_aware_controller plot FILE.mcap [...] [--output DIR]`` — redraw the
figures and the summary from recordings made by the experiment runner (or any
recording with the same topics; ``--experiment N`` says which when the file has no
``/experiment`` record)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path, help=".mcap files")
    parser.add_argument("--output", type=Path, default=Path("results"), help="output directory (default results/)")
    parser.add_argument("--experiment", type=int, choices=(1, 2, 3), default=None,
                        help="experiment number, for files without an /experiment record")
    args = parser.parse_args(argv)
    from .mcap_input import read_experiment_info
    from .runner import analyse_recording
    from .scenario import EXPERIMENT_KEYS, experiment_path, load_experiment
    from .summary import write_summary

    results = []
    for path in args.recordings:
        if not path.is_file():
            print(f"plot: no such file {path}", file=sys.stderr)
            return 1
        info = read_experiment_info(path) or {}
        number = args.experiment or info.get("number")
        if number not in (1, 2, 3):
            print(f"plot: {path} has no /experiment record; pass --experiment N", file=sys.stderr)
            return 1
        experiment = load_experiment(experiment_path(EXPERIMENT_KEYS[number - 1]))
        scale = float(info.get("time_scale", 1.0))
        if scale != 1.0:
            experiment = experiment.quick() if abs(scale - experiment.quick_time_scale) < 1e-9 else experiment
        result = analyse_recording(path, experiment, args.output)
        results.append(result)
        print(f"{path}: experiment {number} {'PASS' if result.passed else 'FAIL'}; "
              + ", ".join(str(p) for p in result.figures))
    md, js = write_summary(results, args.output)
    print(f"wrote {md} and {js}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
