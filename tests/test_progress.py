"""Progress of a long command: without a terminal, a timestamped line with an estimate now
and then; stages of unequal cost advance the bar by their weight."""
import time

from sma_mujoco import progress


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
