"""What a report records about how it was made: the command line and the
git commit of the checkout (with whether its tracked files were changed).
The report adds the recordings' ROS domain, the rig files' hashes and the
numpy and rclpy versions (``mrdrive_core.experiments.report.provenance_rows``)."""
from __future__ import annotations

import shlex
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def git_commit(root: Path = ROOT) -> str:
    """``<sha> (clean)`` or ``<sha> (dirty: tracked files changed)``; "-"
    outside a git checkout or without git."""
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=30)
        if sha.returncode != 0:
            return "-"
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                 "--untracked-files=no"], capture_output=True, text=True,
                                timeout=60)
    except (OSError, subprocess.SubprocessError):
        return "-"
    dirty = "dirty: tracked files changed" if status.stdout.strip() else "clean"
    return f"{sha.stdout.strip()} ({dirty})"


def of_command(args) -> dict:
    """{what: value} of this invocation, for ``build_report(provenance=...)``."""
    argv = getattr(args, "argv", None) or []
    return {"command line": "`" + shlex.join(["scripts/mrdrive", *argv]) + "`",
            "git commit": git_commit()}
