"""Shared fixtures: what many test files would otherwise build again, built once per run.

The compiled models are shared read-only: a test makes its own ``mujoco.MjData`` from them
and never changes the model (a test that edits a model, e.g. paints it, builds its own).
"""
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "disable")
# every figure a test checks is computed by this run, never read from a cache an earlier run
# left on disk (studies.limits.cached; its own test turns the cache on in a temporary home)
os.environ["SMA_MUJOCO_NO_CACHE"] = "1"


@pytest.fixture(scope="session")
def finger_model():
    """The default finger with its scene (``finger.build_model()``), compiled once."""
    from sma_mujoco import finger

    return finger.build_model()


@pytest.fixture(scope="session")
def finger_alone_model():
    """The default finger without the scene (``build_model(scene=False)``): nothing to catch it."""
    from sma_mujoco import finger

    return finger.build_model(scene=False)


@pytest.fixture(scope="session")
def passive_finger_model():
    """The default finger's mechanics without actuators (``build_model(actuation="none")``)."""
    from sma_mujoco import finger

    return finger.build_model(actuation="none")


@pytest.fixture(scope="session")
def bundle_identifications():
    """The shipped controller models of the default design's three bundles."""
    from sma_mujoco import finger
    from sma_mujoco.studies.artifacts import load_bundle_identifications

    return load_bundle_identifications(finger.FingerParams())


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
