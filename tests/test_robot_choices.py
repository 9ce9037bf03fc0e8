"""The command line's robot choices come from the registry (kinencode.robots.registry.ROBOTS), and reading them
loads neither Pinocchio nor torch."""

from __future__ import annotations

import subprocess
import sys
import typing

from kinencode.cli import live, main
from kinencode.robots.registry import ROBOTS


def test_every_robot_flag_offers_the_registry():
    for command in (main.serve, main.export, main.publish):
        assert typing.get_args(typing.get_type_hints(command)["robot"]) == tuple(ROBOTS), command.__name__
    assert typing.get_args(typing.get_type_hints(live.live_run)["robot"]) == (*ROBOTS, "none")


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_a_robot_added_to_the_registry_is_a_choice_of_the_command_line():
    code = ("import sys\nfrom kinencode.robots import registry\n"
            "registry.ROBOTS['toy_arm'] = registry.ROBOTS['panda']\n"
            "from kinencode.cli.main import entrypoint\n"
            "for args in (['export', '--help'], ['live', 'run', '--help']):\n"
            "    try:\n        entrypoint(args)\n    except SystemExit:\n        pass\n")
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("{panda,ur5,xarm7,avatar,toy_arm}") == 1, r.stdout
    assert r.stdout.count("{panda,ur5,xarm7,avatar,toy_arm,none}") == 1, r.stdout


def test_the_help_imports_neither_pinocchio_nor_torch():
    code = ("import sys\nfrom kinencode.cli.main import entrypoint\n"
            "try:\n    entrypoint(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('pinocchio' in sys.modules, 'torch' in sys.modules, file=sys.stderr)\n")
    r = _run(code)
    assert r.stderr.split() == ["False", "False"], r.stderr
