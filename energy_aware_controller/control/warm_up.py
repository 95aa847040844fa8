"""Compile the control kernels into their cache ahead of time (``scripts/setup`` runs it).

The first process that builds a controller after an install or an edit of the core
compiles the kernels (:mod:`.jit`), which takes tens of seconds; every later one loads
them in well under a second. Running this once after the build keeps that delay out
of the nodes' start-up and the tests. It also deletes the caches of other versions of
the core that have not been used for 14 days (:func:`.jit.prune_unused_caches`).

    python -m energy_aware_controller.control.warm_up config/iiwa7.yaml urdf/iiwa7.urdf

The controller configuration and the URDF are given by the caller (``scripts/setup``
passes the packaged ones): the core does not locate packaged files.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", type=Path, help="controller parameter file (config/iiwa7.yaml)")
    parser.add_argument("urdf", type=Path, help="URDF of the arm (urdf/iiwa7.urdf)")
    args = parser.parse_args(argv)
    started = time.monotonic()
    from .control_loop import ControlLoop
    from .controller import EnergyAwareController
    from .jit import kernel_cache_dir

    controller = EnergyAwareController.from_yaml(args.config, urdf_path=args.urdf)
    loop = ControlLoop(controller)
    q = np.zeros(controller.n_joints)
    loop.step(q, np.zeros(controller.n_joints), 0.0)
    loop.step(q, np.full(controller.n_joints, 0.01), 0.001)
    from . import jit
    print(f"[warm_up] control kernels ready in {kernel_cache_dir()} for {jit.__file__.rsplit('/control/', 1)[0]} "
          f"({time.monotonic() - started:.1f} s)")
    for removed in jit.prune_unused_caches():
        print(f"[warm_up] deleted {removed} (kernels of another version of the core, unused for 14 days)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
