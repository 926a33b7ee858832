"""Starting rerun's viewer (the venv's ``rerun`` when it is not on PATH), where there is a display."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path


def _viewer_command() -> list[str]:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    return [exe] if Path(exe).exists() else [sys.executable, "-m", "rerun"]


def spawn_viewer(port: int = 9876) -> None:
    """Start a rerun viewer (the venv's ``rerun`` when it is not on PATH) listening on ``port``."""
    if not _has_display():
        raise RuntimeError("spawn=True needs a display (DISPLAY/WAYLAND_DISPLAY unset): save the recording "
                           "with path=... and open it with `sma-finger replay PATH` where there is one")
    subprocess.Popen(_viewer_command() + ["--port", str(port)], start_new_session=True,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
