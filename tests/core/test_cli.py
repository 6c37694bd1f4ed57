"""`scripts/mrdrive`: every subcommand exists and prints its --help."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mrdrive_cli.__main__ import _subcommands, build_parser

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = {"eigen", "motor", "simulate", "compare", "sweep", "run", "report", "replay",
            "fatigue", "frf", "recover", "identify", "predict", "limit",
            "robustness"}


def test_all_subcommands_are_registered():
    assert EXPECTED <= set(_subcommands())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_subcommand_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([name, "--help"])
    assert exc.value.code == 0
    assert name in capsys.readouterr().out


def test_top_level_help_from_another_directory(tmp_path):
    """The entry point works from any directory (help needs no ROS)."""
    out = subprocess.run([sys.executable, "-m", "mrdrive_cli", "--help"], cwd=tmp_path,
                         env={"PYTHONPATH": str(ROOT / "scripts"), "PATH": "/usr/bin:/bin"},
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for name in EXPECTED:
        assert name in out.stdout
