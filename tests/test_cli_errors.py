"""A value the model cannot use is one clear line, refused before anything runs.

Each entry runs ``sma-finger`` in this process (``cli.main``): it must exit 2 with exactly
one line on stderr that names the culprit (the option, or the file and the key), no
traceback, no output on stdout (nothing was simulated: no table), and leave no file.
The entries are the values that used to run (or fail only while running): seeds outside
numpy's range, noise in the wrong unit, durations whose trace cannot fit in memory,
names given twice, sweep values the model rejects, a material or an artifact that is
wrong in one key.
"""
import json
from pathlib import Path

import pytest

from sma_mujoco import cli
from sma_mujoco.resources import data_dir

TINY = """[sweep]
postures = ["tip_palmar"]
paces = ["fast"]
seeds = [0, 1]
[base]
task = { settle_s = 0.2, hold_s = 0.2 }
controller = { kind = "ip" }
"""
EXPLORE = """[study]
trials = 2
[evaluation]
postures = ["cylindrical"]
tipforce_postures = ["cylindrical"]
settle_s = 0.2
hold_s = 0.2
"""


def _artifact(mutate) -> str:
    data = json.loads((data_dir() / "controller_8x150um.json").read_text())
    mutate(data)
    return json.dumps(data)


FILES = {
    "longhold.toml": TINY.replace("hold_s = 0.2", "hold_s = 1e7"),
    "longsettle.toml": TINY.replace("settle_s = 0.2", "settle_s = 1e7"),
    "explore_settle.toml": EXPLORE.replace("settle_s = 0.2", "settle_s = 1e7"),
    "rate.toml": TINY.replace('kind = "ip"', 'kind = "ip", options = { rate_hz = 1e9 }'),
    "noise.toml": TINY.replace('kind = "ip"', 'kind = "ip", options = { noise_std = 2.0 }'),
    "initnoise.toml": TINY.replace("hold_s = 0.2", "hold_s = 0.2, init_noise_deg = 1e6"),
    "wires60.toml": TINY + "design = { wires = 60 }\n",
    "gearneg.toml": TINY + "design = { gear = -1.4 }\n",
    "mat999.toml": TINY + 'design = { material = "999um" }\n',
    "hot.toml": TINY + "disturbance = { ambient_c = 1000.0 }\n",
    "bigseed.toml": TINY.replace("seeds = [0, 1]", "seeds = [4294967296]"),
    "escape.toml": "[material]\nbase = '150um'\nname = '../../../../../ESCAPED'\n",
    "badbase.toml": "[material]\nbase = '999um'\n",
    "binary.toml": b"\xff\xfe\x00" + bytes(range(256)),
    "bigcurrent.toml": "[material]\nbase = '150um'\nmax_current_a = 1e300\n",
    "negtau.json": _artifact(lambda d: d["heatup"].__setitem__("tau_s", -1.5)),
    "negkp.json": _artifact(lambda d: d["gains"]["apid"]["heating"][0].__setitem__("kp", -2.0)),
}

BAD_VALUES = [
    # argv, words the one stderr line must contain
    # seeds: numpy's RandomState takes 0 .. 2**32 - 1
    (["rollout", "--seed", "-1"], ["--seed", "-1"]),
    (["rollout", "--seed", "4294967296"], ["--seed", "4294967296"]),
    (["sweep", "bigseed.toml", "--out", "o"], ["bigseed.toml", "seeds"]),
    # noise in the wrong unit, angles past every joint's range
    (["rollout", "--noise", "200"], ["--noise", "200"]),
    (["rollout", "--noise", "1e300"], ["--noise"]),
    (["rollout", "--init-noise-deg", "1e6"], ["--init-noise-deg"]),
    (["sweep", "noise.toml", "--out", "o"], ["noise.toml", "controller.options.noise_std"]),
    (["sweep", "initnoise.toml", "--out", "o"], ["initnoise.toml", "task.init_noise_deg"]),
    # durations whose trace cannot fit in memory, a rate the grip loop does not run at
    (["sweep", "longhold.toml", "--out", "o"], ["longhold.toml", "task.hold_s", "memory"]),
    (["sweep", "longsettle.toml", "--out", "o"], ["longsettle.toml", "task.settle_s", "memory"]),
    (["explore", "explore_settle.toml", "--out", "o"], ["explore_settle.toml", "evaluation.settle_s", "memory"]),
    (["sweep", "rate.toml", "--out", "o"], ["rate.toml", "controller.options.rate_hz"]),
    # sweep values the model rejects: refused before the sweep makes a file
    (["sweep", "wires60.toml", "--out", "o"], ["wires60.toml", "design.wires", "52"]),
    (["sweep", "gearneg.toml", "--out", "o"], ["gearneg.toml", "design.gear", "-1.4"]),
    (["sweep", "mat999.toml", "--out", "o"], ["mat999.toml", "design.material", "999um"]),
    (["sweep", "hot.toml", "--out", "o"], ["hot.toml", "disturbance.ambient_c", "1000"]),
    # names given twice would run twice
    (["rollout", "--posture", "tip_palmar,tip_palmar"], ["--posture", "tip_palmar", "twice"]),
    (["rollout", "--pace", "fast,slow,fast"], ["--pace", "fast", "twice"]),
    (["tipforce", "--postures", "lateral,lateral"], ["--postures", "lateral", "twice"]),
    (["tipforce", "--wires", "20,20,45", "--wires", "20,20,45"], ["--wires", "20,20,45"]),
    (["tipforce", "--wires", "15,18,45"], ["--wires", "energy_efficient"]),
    # one wrong key of a material or an artifact, named with its file
    (["tipforce", "--wires", "\u00b2,18,45"], ["--wires", "\u00b2,18,45"]),
    (["identify", "--material", "escape.toml", "--out", "m.json"], ["escape.toml", "name"]),
    (["identify", "--material", "badbase.toml", "--out", "m.json"], ["badbase.toml", "base", "999um"]),
    (["identify", "--material", "binary.toml", "--out", "m.json"], ["binary.toml", "TOML"]),
    (["identify", "--material", "bigcurrent.toml", "--out", "m.json"], ["bigcurrent.toml", "max_current_a"]),
    (["control-experiments", "--model", "negtau.json"], ["negtau.json", "heatup.tau_s", "-1.5"]),
    (["control-experiments", "--model", "negkp.json"], ["negkp.json", "gains.apid.heating[0].kp"]),
]


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    for name, content in FILES.items():
        (tmp_path / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _tree(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def run_cli(argv, capsys) -> tuple[int, str, str]:
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv, culprit", BAD_VALUES, ids=[" ".join(a) for a, _ in BAD_VALUES])
def test_a_value_the_model_cannot_use_is_refused_before_anything_runs(argv, culprit, scratch, capsys):
    before = _tree(scratch)
    rc, out, err = run_cli(argv, capsys)
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert "Traceback" not in err
    assert len(lines) == 1, lines
    for word in culprit:
        assert word.lower() in lines[0].lower(), (word, lines[0])
    assert out == ""  # no table: nothing was simulated
    assert _tree(scratch) == before


def test_an_escaping_material_name_writes_nothing_outside(scratch, capsys):
    """The name would have made the artifact's default path climb out of runs/controllers/."""
    outside = set(scratch.parent.iterdir())
    rc, _out, err = run_cli(["identify", "--material", "escape.toml", "--levels", "2"], capsys)
    assert rc == 2 and "name" in err
    assert set(scratch.parent.iterdir()) == outside
    assert not (scratch / "runs").exists()


def test_the_largest_seed_is_accepted(capsys):
    parser = cli.build_parser()
    args = parser.parse_args(["rollout", "--seed", "4294967295"])
    assert args.seed == 2**32 - 1
