"""`scripts/mrdrive run`, `report` and `replay` on the installed graph:
a rig file given by path, a ROS domain of its own, what Ctrl-C leaves, and
the warnings on a cut recording."""
from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _env(domain_id: int | None = None) -> dict:
    """The environment of a CLI child: `run` claims its domain from the test
    range; other subcommands run on ``domain_id``."""
    from mrdrive_launch.domains import test_range

    lo, hi = test_range()
    env = dict(os.environ, MRDRIVE_RUN_DOMAINS=f"{lo}-{hi}")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def _mrdrive(*args, domain_id=None, cwd=None, timeout=120):
    """(exit code, stdout, stderr) of `python -m mrdrive_cli ARGS`."""
    from tests.core.test_cli_input import cli

    return cli(*args, cwd=cwd, env=_env(domain_id), timeout=timeout)


@pytest.fixture(scope="module")
def interrupted(rig_files):
    """`run --rig <file>` of all four modes (off, passive, semi-active, feedback), Ctrl-C
    once the first run is done (the rig file: tests/conftest.py's ``my_rig.yaml``)."""
    d = rig_files
    rig = d / "my_rig.yaml"
    out = d / "out"
    p = subprocess.Popen([sys.executable, "-m", "mrdrive_cli", "run", "--rig", str(rig),
                          "--duration", "0.3", "--no-build", "--out", str(out),
                          "--jobs", "1"],   # one at a time: exactly one run done
                         cwd=d, env=_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines = []
    from tests.timing import deadline as scaled

    deadline = time.monotonic() + scaled(240)
    try:
        for line in p.stderr:
            lines.append(line.rstrip("\n"))
            if "my_rig_off: done in" in line:
                break
            assert time.monotonic() < deadline, lines
        else:   # the run ended without finishing its first graph
            p.wait(timeout=scaled(60))
            logs = sorted((out / "logs").glob("*/*.log")) if (out / "logs").is_dir() else []
            pytest.fail("mrdrive run ended (exit code %s) before my_rig_off was done:\n%s\n%s"
                        % (p.returncode, "\n".join(lines),
                           "\n".join(f"== {f}\n{f.read_text()[-2000:]}" for f in logs)))
        p.send_signal(signal.SIGINT)          # what Ctrl-C sends to the process
        _, rest = p.communicate(timeout=scaled(60))
        lines += rest.splitlines()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return p.returncode, lines, d, out


def test_run_takes_a_rig_path_and_a_domain_of_its_own(interrupted):
    from mrdrive_launch.domains import test_range
    from mrdrive_core.io.runlog import read_run, rig_of

    _, lines, d, out = interrupted
    head = next(line for line in lines if line.startswith("mrdrive run: 4 run(s)"))
    dom = int(re.search(r"on ROS domain (\d+)", head).group(1))
    lo, hi = test_range()
    assert lo <= dom <= hi, head
    log = read_run(out / "my_rig_off.mcap")
    assert log.metadata["rig_name"] == "my_rig" and len(log.t) == 301
    rig = rig_of(log)          # the file's rig, not the bundled one it extends
    assert rig.name == "my_rig" and rig.control == {"k_grid": 8}


def test_ctrl_c_lists_the_finished_runs_and_the_report_command(interrupted, tmp_path):
    rc, lines, d, out = interrupted
    assert rc == 130, lines
    i = next(i for i, line in enumerate(lines) if "interrupted; all nodes stopped" in line)
    tail = lines[i:]
    assert "Finished 1 of 4 run(s):" in tail[0], tail
    assert tail[1].split() == ["my_rig_off", "out/my_rig_off.mcap"], tail
    if tail[2].startswith("  (interrupted:"):   # unless Ctrl-C came between two runs
        assert "my_rig_passive" in tail[2] and "partial recording is not listed" in tail[2]
        tail = tail[:2] + tail[3:]
    assert tail[2] == "Build the report from them with:"
    cmd = shlex.split(tail[3])
    assert cmd[:2] == [str(ROOT / "scripts" / "mrdrive"), "report"], cmd
    assert cmd[2:] == ["out/my_rig_off.mcap", "--out", "out"]
    # the command it prints builds the report (run here through the same CLI)
    rc, _, err = _mrdrive(*cmd[1:-2], "--out", tmp_path, cwd=d, timeout=600)
    assert rc == 0, err
    assert (tmp_path / "report.md").is_file() and "WARNING" not in err
    # where the report came from (issue 24): command line, commit, domain, versions
    text = (tmp_path / "report.md").read_text()
    dom = next(re.search(r"on ROS domain (\d+)", line).group(1) for line in lines
               if "on ROS domain" in line)
    assert "## Provenance" in text
    assert "| command line | `scripts/mrdrive report out/my_rig_off.mcap --out " in text
    assert f"| ROS domain (from the recordings) | {dom} |" in text
    assert re.search(r"\| git commit \| [0-9a-f]{40} \((clean|dirty: tracked files changed)\)",
                     text), text
    assert re.search(r"\| rig `my_rig` file sha256 \| [0-9a-f]{64} \|", text)
    assert re.search(r"\| numpy \| \d", text) and re.search(r"\| rclpy \| \d", text)


def test_cut_recording_is_replayed_and_reported_with_a_warning(interrupted, tmp_path,
                                                              domain_id):
    """A recording cut as a crash leaves it: `replay` and `report` say how much
    of the declared run it holds (and still use it); `recover` completes it."""
    from mrdrive_core.io import mcaplog

    _, _, _, out = interrupted
    from mcap.reader import make_reader

    src = out / "my_rig_off.mcap"
    with open(src, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 2
    # a crash right after the first chunk was flushed: 10 bytes of the next record
    end = chunks[0].chunk_start_offset + chunks[0].chunk_length + 10
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[:end])
    assert not mcaplog.is_complete(cut) and 0 < len(list(mcaplog.read_messages(cut)))
    rc, _, err = _mrdrive("replay", cut, "--rate", "50", cwd=tmp_path, domain_id=domain_id)
    assert rc == 0, err
    warn = [line for line in err.splitlines() if line.startswith("mrdrive replay: WARNING")]
    assert len(warn) == 1, err
    assert "cut.mcap is truncated" in warn[0] and "of the 0.3 s its run declared" in warn[0]
    assert "of 301 states" in warn[0] and "scripts/mrdrive recover cut.mcap" in warn[0]
    # the report says so on stderr and at the top of report.md
    rc, _, err = _mrdrive("report", cut, "--out", tmp_path / "rep", cwd=tmp_path, timeout=600)
    assert rc == 0, err
    assert "report: WARNING: cut.mcap is truncated" in err
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "Warning: incomplete recordings" in text and "of the 0.3 s its run declared" in text
    rc, _, err = _mrdrive("recover", cut, cwd=tmp_path)
    assert rc == 0 and mcaplog.is_complete(tmp_path / "cut.recovered.mcap"), err


FAKE_SETUP = """#!/usr/bin/env bash
# stands in for scripts/setup: the venv and the workspace of the real checkout
set -euo pipefail
root="$(cd "$(dirname "${{BASH_SOURCE[0]}}")/.." && pwd)"
mkdir -p "$root/.venv/bin" "$root/ros2_ws/install"
echo "source {venv}/bin/activate" > "$root/.venv/bin/activate"
ln -sf {venv}/bin/python "$root/.venv/bin/python"
echo "source {ws}/install/local_setup.bash" > "$root/ros2_ws/install/local_setup.bash"
cp "$root/ros2_ws/install/local_setup.bash" "$root/ros2_ws/install/setup.bash"
echo "[setup] ready (source scripts/env.sh)" >&2
"""


def test_first_run_says_setup_ready_once(tmp_path):
    """`scripts/mrdrive run` on first use: scripts/mrdrive sets up and `run`
    does not set up again, so "[setup] ready" appears once (a later run sets
    up once, in `run`, since scripts/mrdrive then skips it)."""
    import shutil

    root = tmp_path / "checkout"
    (root / "scripts").mkdir(parents=True)
    for f in ("mrdrive", "env.sh"):
        shutil.copy2(ROOT / "scripts" / f, root / "scripts" / f)
    shutil.copytree(ROOT / "scripts" / "mrdrive_cli", root / "scripts" / "mrdrive_cli",
                    ignore=shutil.ignore_patterns("__pycache__"))
    setup = root / "scripts" / "setup"
    setup.write_text(FAKE_SETUP.format(venv=ROOT / ".venv", ws=ROOT / "ros2_ws"))
    setup.chmod(0o755)
    env = _env()
    env.pop("MRDRIVE_SETUP_DONE", None)
    out = subprocess.run([str(root / "scripts" / "mrdrive"), "run", "--rig", "nominal",
                          "--mode", "off", "--duration", "0.05", "--no-report",
                          "--out", str(tmp_path / "out")], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "first use, setting up" in out.stderr
    assert out.stderr.count("[setup] ready") == 1, out.stderr
    assert (tmp_path / "out" / "nominal_off.mcap").is_file()
