"""The command line starts without the heavy libraries: building the parser, every command's
``--help`` and parsing a command line load none of them (each command imports its domain
modules when it runs).  Checked on ``sys.modules`` in a fresh interpreter, not on a time."""
import json
import os
import subprocess
import sys

#: What a parser must not load: each costs a second or more to import.
HEAVY = ("scipy", "numba", "optuna", "ray", "matplotlib", "mujoco", "mujoco.batch", "dm_control", "pydantic",
         "rerun", "sma_mujoco.finger.model", "sma_mujoco.control.controller", "sma_mujoco.sim.loop")

PROBE = """
import argparse, json, sys
from sma_mujoco import cli
parser = cli.build_parser()
sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
for p in sub.choices.values():
    p.format_help()
parser.format_help()
parser.parse_args(["rollout", "--posture", "lateral", "--pace", "fast", "--material", "300um", "--seed", "3",
                   "--camera", "top"])
parser.parse_args(["explore", "x.toml", "--seed", "1"])
print(json.dumps(sorted(sys.modules)))
"""


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(os.environ, MUJOCO_GL="disable"))
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_building_the_parser_and_parsing_import_no_heavy_library():
    loaded = _modules_after(PROBE)
    assert "sma_mujoco.cli.rollout" in loaded  # the probe did build every command
    assert not [m for m in HEAVY if m in loaded], [m for m in HEAVY if m in loaded]


def test_help_of_every_command_exits_0_without_a_heavy_library():
    code = ("import json, sys\nfrom sma_mujoco import cli\n"
            "for name in ['--help', 'rollout', 'size', 'calibrate', 'sweep', 'explore', 'identify', 'view']:\n"
            "    try:\n"
            "        cli.main([name, '--help'] if name != '--help' else [name])\n"
            "    except SystemExit as e:\n"
            "        assert e.code == 0, (name, e.code)\n"
            "print(json.dumps(sorted(sys.modules)))\n")
    loaded = _modules_after(code)
    assert not [m for m in HEAVY if m in loaded], [m for m in HEAVY if m in loaded]


def test_a_command_loads_its_domain_modules_when_it_runs(tmp_path):
    """The other side of the deferral: running ``size`` does import the finger model (the
    command is not a stub that skips its work)."""
    code = ("import json, sys\nfrom sma_mujoco import cli\n"
            f"assert cli.main(['size', '--json', {str(tmp_path / 'size.json')!r}]) == 0\n"
            "print(json.dumps(sorted(sys.modules)))\n")
    loaded = _modules_after(code)
    assert "sma_mujoco.finger.model" in loaded and "mujoco" in loaded
    assert json.loads((tmp_path / "size.json").read_text())["recommended"]
