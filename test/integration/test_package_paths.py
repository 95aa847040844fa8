"""Paths the package derives from where it was imported: the child processes' PYTHONPATH
and the safety campaign's fingerprint must see the whole package, whatever subpackage
computes them."""
from pathlib import Path

import pytest

import energy_aware_controller
from energy_aware_controller.fri import child_process
from energy_aware_controller.tools.safety.package_fingerprint import fingerprint_files

pytestmark = pytest.mark.integration

PACKAGE = Path(energy_aware_controller.__file__).resolve().parent


def test_a_child_process_imports_the_package_from_where_this_one_did():
    # the first PYTHONPATH entry of the FRI client's and the emulator's processes: the
    # directory that holds the package
    parent = Path(child_process.PACKAGE_PARENT)
    assert (parent / "energy_aware_controller" / "__init__.py").resolve() == PACKAGE / "__init__.py", parent


def test_the_campaign_fingerprint_covers_every_subpackage():
    hashed = {path.resolve() for path in fingerprint_files()}
    for source in ("control/controller.py", "control/tick_kernel.py", "model/robot_model.py",
                   "sim/simulation.py", "tools/safety/case_runner.py", "config/controller_config.py"):
        assert PACKAGE / source in hashed, source
