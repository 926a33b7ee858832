import os

import pytest

os.environ.setdefault("MUJOCO_GL", "disable")


@pytest.fixture(scope="session")
def small_rrd(tmp_path_factory):
    """One short recording for the session (a two-wire test bed heated for 0.3 s), as bytes."""
    from sma_mujoco import testbed
    from sma_mujoco.viz import replay

    path = tmp_path_factory.mktemp("small_rrd") / "small.rrd"
    tb = testbed.Testbed(wires=2)
    rec = replay.Recorder(tb.model, path=path)
    for _ in range(30):
        tb.step(0.3, 10)
        rec.log(tb.data)
    rec.close()
    return path.read_bytes()
