"""LeRobot's own plugin discovery finds every type this package registers."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_daiss.plugins import PLUGIN_TYPES

# The CLI whose --help lists the choices of each config group.
CLI_OF_KIND = {
    "policy": "lerobot-train",
    "env": "lerobot-train",
    "robot": "lerobot-record",
    "teleop": "lerobot-record",
    "strategy": "lerobot-rollout",
}


def cli_path(name: str) -> str:
    path = Path(sys.executable).parent / name
    return str(path) if path.exists() else shutil.which(name)


def listed_choices(cli: str, kind: str) -> set[str]:
    out = subprocess.run(
        [cli_path(cli), "--help"], capture_output=True, text=True, timeout=300, check=True
    ).stdout
    match = re.search(rf"--{kind}\.type \{{([^}}]*)\}}", out)
    assert match, f"{cli} --help lists no --{kind}.type choices"
    return set(match.group(1).split(","))


def test_every_plugin_type_is_declared_once():
    assert PLUGIN_TYPES, "the package registers no LeRobot type"
    keys = [(p.kind, p.name) for p in PLUGIN_TYPES]
    assert len(keys) == len(set(keys))
    assert {p.kind for p in PLUGIN_TYPES} <= set(CLI_OF_KIND)


@pytest.mark.parametrize("cli", sorted({CLI_OF_KIND[p.kind] for p in PLUGIN_TYPES}))
def test_real_cli_lists_the_registered_types_with_no_extra_flags(cli):
    expected = [p for p in PLUGIN_TYPES if CLI_OF_KIND[p.kind] == cli]
    for kind in {p.kind for p in expected}:
        choices = listed_choices(cli, kind)
        for plugin in (p for p in expected if p.kind == kind):
            assert plugin.name in choices, f"--{kind}.type lacks {plugin.name}: {sorted(choices)}"


def test_lerobot_discovery_imports_the_distribution_in_a_fresh_interpreter():
    code = (
        "import sys\n"
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "register_third_party_plugins()\n"
        "assert 'lerobot_robot_daiss' in sys.modules, 'not discovered'\n"
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "print(sorted(PreTrainedConfig.get_known_choices()))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    ).stdout
    for plugin in (p for p in PLUGIN_TYPES if p.kind == "policy"):
        assert repr(plugin.name) in out
