"""``python -m sma_mujoco.cli``: the ``sma-finger`` command."""
from sma_mujoco.cli import entry

entry()
