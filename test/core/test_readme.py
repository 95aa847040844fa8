"""README stays current: every node's parameter table is the generated one, every executable is documented."""
import re
import subprocess
import sys

import pytest

from energy_aware_controller.config.node_parameters.controller import controller_specs
from energy_aware_controller.config.node_parameters.readme import DOCUMENTS, marked_table
from helpers import REPO

pytestmark = pytest.mark.core


def test_every_controller_parameter_is_in_the_readme():
    readme = (REPO / "README.md").read_text()
    generic = {"points.names": ["<name>"], "walls.names": ["<name>"]}
    for spec in controller_specs(generic):
        assert f"`{spec.name}`" in readme, f"README.md does not document {spec.name}"


@pytest.mark.parametrize("node", sorted(DOCUMENTS))
def test_parameter_table_is_the_generated_one(node):
    assert marked_table(node) in (REPO / DOCUMENTS[node]).read_text(), \
        f"{DOCUMENTS[node]}'s parameter table of {node} is stale: " \
        "python -m energy_aware_controller.config.node_parameters.readme --write ."


def test_the_tables_are_generated_without_rclpy():
    """The schemas and the table generator are ROS-free: with rclpy unimportable they
    still print every table, and nothing imported rclpy."""
    blocker = ("import sys\n"
               "class Block:\n"
               "    def find_spec(self, name, path=None, target=None):\n"
               "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
               "            raise ImportError('rclpy is blocked in this test')\n"
               "sys.meta_path.insert(0, Block())\n"
               "from energy_aware_controller.config.node_parameters import readme\n"
               "for node in readme.DOCUMENTS:\n"
               "    assert readme.table(node)\n"
               "print('rclpy' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", blocker], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "False"


def test_every_executable_is_in_the_readme():
    readme = (REPO / "README.md").read_text()
    setup = (REPO / "setup.py").read_text()
    for name in re.findall(r'f"(\w+) = \{PACKAGE\}', setup):
        assert name in readme, f"README.md does not mention the executable {name}"
