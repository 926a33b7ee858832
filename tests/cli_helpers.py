"""Helpers the command-line test files share: run the CLI in-process, what a directory holds,
a fingerprint of the shipped data (to show a refused command wrote nothing there)."""
import hashlib
from pathlib import Path

from sma_mujoco import cli
from sma_mujoco.resources import data_dir


def run_cli(argv, capsys) -> tuple[int, str, str]:
    """``sma-finger ARGV`` in this process → (exit code, stdout, stderr)."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def tree(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def package_hash() -> str:
    return hashlib.sha256(b"".join(p.name.encode() + p.read_bytes()
                                   for p in sorted(data_dir().iterdir()) if p.is_file())).hexdigest()
