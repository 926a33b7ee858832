"""Hardening: every bad input gets one clear line, every interrupt ends
cleanly, nothing shipped is ever overwritten.

The bad-input table runs ``sma-finger`` in this process (``cli.main``): each entry
must exit ≠ 0 with exactly one line on stderr that names the culprit, no traceback,
and leave no file behind.  The interrupt tests run it as a real process and send
real signals.
"""
import fcntl
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from sma_mujoco import cli, interrupts, io, progress
from sma_mujoco.resources import data_dir
from sma_mujoco.studies import parallel

ROOT = Path(__file__).resolve().parents[1]
TINY = """[sweep]
postures = ["tip_palmar"]
paces = ["fast"]
seeds = [0, 1, 2, 3]
[base]
task = { settle_s = 0.2, hold_s = 0.2 }
controller = { kind = "ip" }
"""
BIG = """[sweep]
postures = "all"
paces = "all"
seeds = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
[base]
task = { settle_s = 0.2, hold_s = 0.2 }
controller = { kind = "ip" }
[grid]
"design.gear.pip" = [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9]
"""


def _artifact(mutate) -> str:
    data = json.loads((data_dir() / "controller_8x150um.json").read_text())
    mutate(data)
    return json.dumps(data)


@pytest.fixture
def scratch(tmp_path, monkeypatch, small_rrd):
    """A working directory with the files the bad inputs point at."""
    files = {"tiny.toml": TINY, "not.toml": "[sweep\n", "big.toml": BIG,
             "nan.toml": TINY.replace("settle_s = 0.2", "settle_s = nan"),
             "inf.toml": TINY.replace("hold_s = 0.2", "hold_s = inf"),
             "wirekey.toml": TINY + "design = { wire = 20 }\n",
             "negimax.toml": TINY.replace('kind = "ip"', 'kind = "ip", options = { i_max_a = -5 }'),
             "afile": "x\n", "empty.rrd": b"", "random.rrd": bytes(range(256)) * 16, "model.rrd": "{}\n",
             "trunc.rrd": small_rrd[: len(small_rrd) // 2],
             "flip.rrd": small_rrd[:64] + bytes(b ^ 0xFF for b in small_rrd[64:256]) + small_rrd[256:],
             "corrupt.json": "{not json", "notmodel.json": '{"format": "something else"}\n',
             "noeverett.json": _artifact(lambda d: d.pop("everett")),
             "nogains.json": _artifact(lambda d: d.__setitem__("gains", [])),
             "badmat.toml": "[material]\nbase = '150um'\ndiameter_m = -1\n"}
    for name, content in files.items():
        (tmp_path / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    for name in ("adir", "cfgdir.toml", "dir.rrd"):
        (tmp_path / name).mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _tree(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def _package_hash() -> str:
    return hashlib.sha256(b"".join(p.name.encode() + p.read_bytes()
                                   for p in sorted(data_dir().iterdir()) if p.is_file())).hexdigest()


BAD_INPUTS = [
    # argv, words the one stderr line must contain
    (["rollout", "--posture", ""], ["--posture"]),
    (["rollout", "--posture", ",,"], ["--posture"]),
    (["rollout", "--posture", "fist"], ["fist"]),
    (["rollout", "--pace", "sprint"], ["sprint"]),
    (["rollout", "--controller", "mpc"], ["--controller", "mpc"]),
    (["rollout", "--seed", "x"], ["--seed", "x"]),
    (["rollout", "--json", "adir"], ["--json", "adir"]),
    (["rollout", "--json", "afile/r.json"], ["--json", "afile"]),
    (["rollout", "--rrd", "adir", "--posture", "tip_palmar", "--pace", "fast"], ["--rrd", "adir"]),
    (["rollout", "--plots", "afile"], ["--plots", "afile"]),
    (["sweep", "nope.toml"], ["nope.toml"]),
    (["sweep", "cfgdir.toml"], ["cfgdir.toml", "directory"]),
    (["sweep", "not.toml"], ["not.toml", "TOML"]),
    (["sweep", "nan.toml", "--out", "o"], ["nan.toml", "task.settle_s", "nan"]),
    (["sweep", "inf.toml", "--out", "o"], ["inf.toml", "task.hold_s", "inf"]),
    (["sweep", "wirekey.toml", "--out", "o"], ["wirekey.toml", "'wire'"]),
    (["sweep", "negimax.toml", "--out", "o"], ["negimax.toml", "controller.options.i_max_a", "-5"]),
    (["sweep", "tiny.toml", "--workers", "0", "--out", "o"], ["--workers", "0"]),
    (["sweep", "tiny.toml", "--workers", "-1", "--out", "o"], ["--workers", "-1"]),
    (["sweep", "tiny.toml", "--workers", "x", "--out", "o"], ["--workers", "x"]),
    (["sweep", "tiny.toml", "--address", "127.0.0.1:1", "--out", "o"], ["--address", "--backend ray"]),
    (["sweep", "tiny.toml", "--backend", "ray", "--address", "127.0.0.1:1", "--out", "o"], ["127.0.0.1:1"]),
    (["sweep", "tiny.toml", "--backend", "ray", "--address", "nocolon", "--out", "o"], ["nocolon"]),
    (["sweep", "tiny.toml", "--backend", "dask"], ["--backend", "dask"]),
    (["sweep", "tiny.toml", "--out", "afile"], ["--out", "afile"]),
    (["sweep", "tiny.toml", "--out", "afile/o"], ["--out", "afile"]),
    (["replay", "--info", "missing.rrd"], ["missing.rrd"]),
    (["replay", "--info", "empty.rrd"], ["empty.rrd"]),
    (["replay", "--info", "random.rrd"], ["random.rrd"]),
    (["replay", "--info", "trunc.rrd"], ["trunc.rrd"]),
    (["replay", "--info", "flip.rrd"], ["flip.rrd"]),
    (["replay", "--info", "dir.rrd"], ["dir.rrd", "directory"]),
    (["replay", "--info", "model.rrd"], ["model.rrd"]),
    (["identify", "--wires", "100000"], ["--wires", "100000"]),
    (["identify", "--levels", "100000"], ["--levels", "100000"]),
    (["identify", "--levels", "1"], ["--levels", "1"]),
    (["identify", "--wires", "0"], ["--wires", "0"]),
    (["identify", "--out", "adir"], ["--out", "adir"]),
    (["identify", "--out", "afile"], ["--out", "afile", "--force"]),
    (["identify", "--out", str(data_dir() / "controller_8x150um.json"), "--force"], ["--out", "package"]),
    (["identify", "--out", str(data_dir() / "new.json")], ["--out", "package"]),
    (["identify", "--material", "missing.toml", "--out", "m.json"], ["missing.toml"]),
    (["identify", "--material", "badmat.toml", "--out", "m.json"], ["badmat.toml", "diameter_m"]),
    (["identify", "--material", "unobtainium", "--out", "m.json"], ["unobtainium"]),
    (["control-experiments", "--only", "CV9"], ["CV9"]),
    (["control-experiments", "--only", ""], ["--only"]),
    (["control-experiments", "--model", "none.json"], ["none.json"]),
    (["control-experiments", "--model", "corrupt.json"], ["corrupt.json", "JSON"]),
    (["control-experiments", "--model", "notmodel.json"], ["notmodel.json"]),
    (["control-experiments", "--model", "noeverett.json"], ["noeverett.json", "everett"]),
    (["control-experiments", "--model", "nogains.json"], ["nogains.json", "gains"]),
    (["control-experiments", "--json", "adir"], ["--json", "adir"]),
    (["control-experiments", "--plots", "afile"], ["--plots", "afile"]),
    (["tipforce", "--wires", "1,2"], ["--wires", "1,2"]),
    (["tipforce", "--wires", "60,1,1"], ["60"]),
    (["tipforce", "--postures", "fist"], ["fist"]),
    (["tipforce", "--postures", ""], ["--postures"]),
    (["tipforce", "--json", "adir"], ["--json", "adir"]),
    (["characterize", "--json", "adir"], ["--json", "adir"]),
    (["characterize", "--plots", "afile"], ["--plots", "afile"]),
    (["size", "--json", "adir"], ["--json", "adir"]),
    (["size", "--json", "afile/s.json"], ["--json", "afile"]),
    (["demo", "--out", "afile"], ["--out", "afile"]),
    (["bench", "--workers", "0"], ["--workers", "0"]),
    (["bench", "--batch", "-3"], ["--batch", "-3"]),
    (["bench", "--repeats", "0"], ["--repeats", "0"]),
    (["bench", "--posture", "fist"], ["--posture", "fist"]),
    (["bench", "--pace", "sprint"], ["--pace", "sprint"]),
    (["bench", "--json", "adir"], ["--json", "adir"]),
    (["fly"], ["fly"]),
]


def run_cli(argv, capsys) -> tuple[int, str, str]:
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv, culprit", BAD_INPUTS, ids=[" ".join(a) or "''" for a, _ in BAD_INPUTS])
def test_bad_input_gets_one_clear_line_and_leaves_nothing(argv, culprit, scratch, capsys):
    before, package = _tree(scratch), _package_hash()
    rc, _out, err = run_cli(argv, capsys)
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc not in (0, None), err
    assert "Traceback" not in err
    assert len(lines) == 1, lines
    for word in culprit:
        assert word.lower() in lines[0].lower(), (word, lines[0])
    assert _tree(scratch) == before
    assert _package_hash() == package


def test_a_large_sweep_wants_yes_and_says_how_long(scratch, capsys):
    rc, _out, err = run_cli(["sweep", "big.toml", "--out", "o", "--workers", "2"], capsys)
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2 and "Traceback" not in err
    assert "1200 cases to run" in lines[-1] and "--yes" in lines[-1] and "about" in lines[-1]
    assert "calibration" in lines[-1]
    assert not (scratch / "o").exists()


def test_another_sweep_writing_and_a_damaged_line_are_one_line(scratch, capsys):
    out = scratch / "o"
    out.mkdir()
    with open(out / ".lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        rc, _o, err = run_cli(["sweep", "tiny.toml", "--out", "o"], capsys)
    assert rc == 1 and err.count("\n") == 1 and "another sweep is writing to o" in err
    (out / "results.jsonl").write_text('{"case_id": "0"\n{"case_id": "1", "status": "ok"}\n')
    rc, _o, err = run_cli(["sweep", "tiny.toml", "--out", "o", "--workers", "1"], capsys)
    assert rc == 1 and "line 1 is damaged" in err and "Traceback" not in err
    assert err.strip().count("\n") == 0


def test_a_broken_pipe_ends_quietly(scratch, capsys, monkeypatch):
    class Closed:
        def write(self, _text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

        def fileno(self):
            return os.open(os.devnull, os.O_WRONLY)

    monkeypatch.setattr(sys, "stdout", Closed())
    assert cli.main(["size"]) == 141
    assert capsys.readouterr().err == ""


def test_warnings_are_one_line_each_on_the_command_line():
    line = cli._warning_line(UserWarning("a\nlong   text"), UserWarning, "x.py", 3)
    assert line == "warning: UserWarning: a long text\n"


# ----------------------------------------------------------------------------- what is shipped
@pytest.mark.slow
def test_identify_never_writes_into_the_package(scratch, capsys):
    from sma_mujoco.cli.identify import default_artifact_path
    from sma_mujoco.wire.materials import FLEXINOL_150UM

    package = _package_hash()
    assert default_artifact_path(8, FLEXINOL_150UM) == Path("runs/controllers/controller_8x150um.json")
    rc, out, err = run_cli(["identify", "--levels", "2"], capsys)
    assert rc == 0, err
    written = scratch / "runs" / "controllers" / "controller_8x150um.json"
    assert written.is_file() and f"wrote {default_artifact_path(8, FLEXINOL_150UM)}" in out
    assert json.loads(written.read_text())["protocol"]["wire_temperature"]["150um"]["over_safe"] is False
    rc, _out, err = run_cli(["identify", "--levels", "2"], capsys)
    assert rc == 2 and "--force" in err  # an existing artifact is not replaced silently
    assert _package_hash() == package


# ----------------------------------------------------------------------------- files left behind
def test_stale_temporaries_of_dead_writers_are_swept(tmp_path):
    target = tmp_path / "r.json"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    stale = tmp_path / f".r.json.{dead.stdout.strip()}.abc.json.part"
    stale.write_text("half")
    alive = tmp_path / f".r.json.{os.getppid()}.abc.json.part"  # a running writer's: kept
    alive.write_text("busy")
    io.write_json_atomic(target, {"a": 1})
    assert not stale.exists() and alive.exists()
    assert json.loads(target.read_text()) == {"a": 1}


def test_an_interrupted_write_leaves_no_temporary(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with io.atomic_path(tmp_path / "x.json"):
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    tmp = io.new_temporary(tmp_path / "y.rrd")
    assert tmp.exists()
    io.remove_open_temporaries()  # what an interrupt and interpreter exit do
    assert not tmp.exists()


def test_check_output_paths_create_nothing(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(io.OutputPathError, match="is a directory"):
        io.check_output_file(tmp_path)
    with pytest.raises(io.OutputPathError, match="is a file"):
        io.check_output_file(tmp_path / "f" / "x.json")
    with pytest.raises(io.OutputPathError, match="is a file"):
        io.check_output_dir(tmp_path / "f")
    assert io.check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


# ----------------------------------------------------------------------------- rollout keeps its rows
def test_rollout_interrupted_keeps_the_finished_rows(scratch, capsys, monkeypatch):
    from sma_mujoco.studies import rollout

    real = rollout.run_episodes

    def interrupted_after_the_first(cases, *args, on_done=None, **kwargs):
        """Ctrl-C while the batch runs, right after its first cycle (the fast one) finished."""
        def done(i, trace, cycle):
            on_done(i, trace, cycle)
            raise interrupts.Interrupted(signal.SIGINT)
        return real(cases, *args, on_done=done, **kwargs)

    monkeypatch.setattr(rollout, "run_episodes", interrupted_after_the_first)
    rc, out, err = run_cli(["rollout", "--posture", "tip_palmar", "--pace", "fast,medium", "--controller", "ip",
                            "--json", "r.json"], capsys)
    assert rc == 130 and "Traceback" not in err
    data = json.loads((scratch / "r.json").read_text())
    assert [r["pace"] for r in data["rollouts"]] == ["fast"]
    assert data["interrupted"] is True and data["unfinished"] == ["tip_palmar/medium"]
    row = data["rollouts"][0]
    assert row["safe_wire_temp_c"] == 150.0 and row["over_safe_temp"] is False
    assert "tip_palmar/medium" in err.splitlines()[-1] and "interrupted" in err.splitlines()[-1]
    assert "tip_palmar" in out  # the table of the finished cycle


# ----------------------------------------------------------------------------- safe temperature
def test_overheating_is_reported_per_material():
    from sma_mujoco.testbed import TemperatureWatch, Testbed
    from sma_mujoco.wire.materials import FLEXINOL_300UM

    with TemperatureWatch() as watch:
        Testbed(wires=1, material=FLEXINOL_300UM).run(1.75, 8.0)
        Testbed(wires=1).run(0.4, 3.0)
    r = watch.report()
    assert r["300um"]["over_safe"] and r["300um"]["max_c"] > r["300um"]["safe_c"] == 150.0
    assert not r["150um"]["over_safe"] and r["150um"]["max_c"] > 60


# ----------------------------------------------------------------------------- progress
def test_progress_without_a_terminal_prints_an_estimate_now_and_then(capsys):
    with progress.Progress(4, "work", "steps", every_s=0.3, tty=False) as bar:
        bar.advance(1, "first step")
        bar.working_on("step 2")
        time.sleep(1.6)
    err = capsys.readouterr().err
    assert "first step" in err
    assert "work (step 2): 1/4 steps" in err and "left" in err


def test_stages_are_weighted():
    bar = progress.Progress(10, "x", tty=False, every_s=1e9)
    stages = progress.Stages(bar, is_stage=lambda m: m.startswith("S"), weight=lambda m: 7 if m == "S1" else 3)
    stages("S1")
    stages("a plain message")
    assert bar.done == 0
    stages("S2")
    assert bar.done == 7
    stages.finish()
    assert bar.done == 10
    bar.close()


def test_sweep_warnings_are_summarised_once_per_case():
    from sma_mujoco.studies import sweep

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3):
            warnings.warn("bundle 'mcp': 3 step(s) clamped", UserWarning)
        warnings.warn("other", RuntimeWarning)
    assert sweep.summarize_warnings(caught) == ("UserWarning: bundle 'mcp': 3 step(s) clamped (x3); "
                                                "RuntimeWarning: other")


# ----------------------------------------------------------------------------- ray
@pytest.mark.parametrize("address, message", [("127.0.0.1:1", "cannot reach the Ray cluster at '127.0.0.1:1'"),
                                              ("nocolon", "expected host:port"),
                                              ("ray://host:notaport", "expected host:port")])
def test_an_unreachable_ray_address_fails_fast_with_the_address(address, message):
    with pytest.raises(ValueError, match=message):
        parallel.check_ray_address(address)


# ----------------------------------------------------------------------------- signals (real processes)
def _env() -> dict:
    env = dict(os.environ, MUJOCO_GL="disable", PYTHONPATH=str(ROOT))
    env.pop("SMA_FINGER_TRACEBACK", None)
    return env


def _until(pred, limit_s: float = 120.0) -> bool:
    """Poll ``pred`` (a bound against a hang, not a timing)."""
    t_end = time.monotonic() + limit_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.1)
    return pred()


def _rows(out: Path) -> list[dict]:
    p = out / "results.jsonl"
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()] if p.exists() else []


def _start_sweep(tmp_path: Path, out: Path, config: str = TINY) -> subprocess.Popen:
    """The sweep as a process of its own group (a terminal's Ctrl-C reaches the group); stderr → tmp/err."""
    signal.signal(signal.SIGINT, signal.default_int_handler)  # never hand an ignored SIGINT to the child
    (tmp_path / "tiny.toml").write_text(config)
    with open(tmp_path / "err", "w") as err:
        return subprocess.Popen([sys.executable, "-m", "sma_mujoco.cli", "sweep", "tiny.toml", "--workers", "2",
                                 "--out", str(out)], cwd=tmp_path, env=_env(), stdout=subprocess.DEVNULL,
                                stderr=err, text=True, process_group=0)


def _no_orphans(family: set[int]) -> bool:
    return _until(lambda: not any(io.pid_alive(p) for p in family), 30.0)


@pytest.fixture(scope="module")
def reference_rows(tmp_path_factory):
    """The tiny sweep, uninterrupted, in this process: the metrics a resumed sweep must match."""
    import tomllib

    from sma_mujoco.studies import sweep

    out = tmp_path_factory.mktemp("reference")
    sweep.run_sweep(sweep.parse_config(tomllib.loads(TINY)), out, workers=1)
    return {r["case_id"]: r["metrics"] for r in _rows(out)}


# SIGTERM takes the same path as SIGINT (interrupts.install): in the full suite only
@pytest.mark.parametrize("how", ["SIGINT", pytest.param("SIGTERM", marks=pytest.mark.slow)])
def test_a_signal_stops_the_sweep_cleanly_and_the_resume_is_exact(how, tmp_path, reference_rows):
    out = tmp_path / "out"
    proc = _start_sweep(tmp_path, out)
    assert _until(lambda: proc.poll() is not None or len(_rows(out)) >= 1)
    family = parallel.descendants(proc.pid)
    if how == "SIGINT":
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    else:
        os.kill(proc.pid, signal.SIGTERM)   # what `kill PID` does
    proc.wait(timeout=300)
    err = (tmp_path / "err").read_text()
    assert proc.returncode == (130 if how == "SIGINT" else 143), err
    assert "Traceback" not in err
    assert "run the same command to resume" in err.splitlines()[-1]
    assert _no_orphans(family)
    assert not list(out.rglob("*.part"))
    kept = _rows(out)
    assert kept and all(r["status"] == "ok" for r in kept)  # no case recorded as lost by the stop
    # resume: every case exactly once, the same metrics as an uninterrupted run
    done = subprocess.run([sys.executable, "-m", "sma_mujoco.cli", "sweep", "tiny.toml", "--workers", "2",
                           "--out", str(out)], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    rows = _rows(out)
    assert sorted(r["case_id"] for r in rows) == sorted(reference_rows)
    assert all(json.dumps(r["metrics"]) == json.dumps(reference_rows[r["case_id"]]) for r in rows)


def test_a_second_ctrl_c_terminates_the_workers_at_once(tmp_path):
    out = tmp_path / "out"
    # cases long enough (a 300 s hold: several seconds of wall time each) that the first stop
    # is still waiting for them when the second comes; stop once both workers run a case
    proc = _start_sweep(tmp_path, out, TINY.replace("hold_s = 0.2", "hold_s = 300.0"))
    assert _until(lambda: proc.poll() is not None or ("to run" in (tmp_path / "err").read_text()
                                                      and len(parallel.descendants(proc.pid)) >= 3))
    time.sleep(1.0)  # the workers have taken their first cases (each takes seconds)
    family = parallel.descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    assert _until(lambda: proc.poll() is not None or "waiting for" in (tmp_path / "err").read_text())
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=120)
    err = (tmp_path / "err").read_text()
    assert proc.returncode == 130 and "Traceback" not in err
    assert "SIGINT again: stopped at once" in err.splitlines()[-1]
    assert "run the same command to resume" in err.splitlines()[-1]
    assert _no_orphans(family)
    assert all(r["status"] == "ok" for r in _rows(out))
    assert not list(out.rglob("*.part"))


WORKER_POOL = """
import sys, time
from sma_mujoco.studies import parallel
pool = parallel.Pool(2)
pool.warm()
print(" ".join(str(p) for p in pool._executor._processes), flush=True)
time.sleep(600)
"""


def test_workers_die_with_a_killed_parent(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", WORKER_POOL], env=_env(), stdout=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    workers = [int(p) for p in proc.stdout.readline().split()]
    family = parallel.descendants(proc.pid)
    assert len(workers) == 2 and set(workers) <= family
    proc.kill()  # SIGKILL: no handler of the parent runs
    proc.wait()
    assert _no_orphans(family), [p for p in family if io.pid_alive(p)]


def test_a_stop_swallowed_by_a_native_call_is_raised_at_the_next_progress_line(monkeypatch):
    """pybind11 can swallow the KeyboardInterrupt a signal raised; the stop must still happen."""
    interrupts.reset()
    monkeypatch.setattr(interrupts, "_count", 1)  # a signal came; its exception was lost
    monkeypatch.setattr(interrupts, "_signum", signal.SIGTERM)
    bar = progress.Progress(3, "x", tty=False, every_s=1e9)
    try:
        with pytest.raises(interrupts.Interrupted) as exc:
            bar.advance(1, "next line")
        assert exc.value.exit_code == 143
        interrupts.acknowledge()  # taken on purpose (a pool draining its running cases)
        bar.advance(1, "drained case")
    finally:
        bar.close()
        interrupts.reset()


def test_a_stop_turned_into_another_error_by_a_library_is_still_the_stop(monkeypatch, capsys):
    """A Ctrl-C that lands inside a library call which re-raises it as an error of its own
    (a numba compilation, say) ends like any stop: exit 130, one line, no traceback."""
    from sma_mujoco.studies import limits

    def swallowing_library(**_kw):
        try:
            interrupts._handle(signal.SIGINT, None)   # the signal arrives inside the call …
        except KeyboardInterrupt:
            raise RuntimeError("no compiled object yet") from None   # … which turns it into its own error

    monkeypatch.setattr(limits, "limits", swallowing_library)
    assert cli.main(["limits"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("sma-finger limits: interrupted (Ctrl-C)")
    assert not any("Traceback" in line or "no compiled object" in line for line in err)
