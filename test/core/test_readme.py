"""README stays current: every controller parameter and every executable is documented."""
import re

import pytest

from energy_aware_controller.core.config import parameter_specs
from helpers import REPO

pytestmark = pytest.mark.core


def test_every_controller_parameter_is_in_the_readme():
    readme = (REPO / "README.md").read_text()
    generic = {"points.names": ["<name>"], "walls.names": ["<name>"]}
    for spec in parameter_specs(generic):
        assert f"`{spec.name}`" in readme, f"README.md does not document {spec.name}"
    from energy_aware_controller.nodes.controller_parameters import NODE_PARAMETERS
    for spec in NODE_PARAMETERS:
        assert f"`{spec.name}`" in readme, f"README.md does not document {spec.name}"


def test_parameter_table_is_the_generated_one():
    from energy_aware_controller.core.parameters_doc import table

    assert table() in (REPO / "README.md").read_text(), \
        "README.md's parameter table is stale: python -m energy_aware_controller.core.parameters_doc --write README.md"


def test_every_executable_is_in_the_readme():
    readme = (REPO / "README.md").read_text()
    setup = (REPO / "setup.py").read_text()
    for name in re.findall(r'f"(\w+) = \{PACKAGE\}', setup):
        assert name in readme, f"README.md does not mention the executable {name}"
