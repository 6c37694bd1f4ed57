"""No orphaned nodes (issue 24): the nodes of `mrdrive run` die with it,
whatever signal it gets (SIGHUP: the terminal closed; SIGKILL), its ROS
domain is free only once they are gone, and a domain that still has
mrdrive nodes on it is refused before a run starts."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from tests.timing import deadline as scaled

psutil = pytest.importorskip("psutil")

#: deadlines [s] on a quiet machine, generous; scaled to this one (tests/timing.py)
START_S = 240.0
GONE_S = 60.0


def _cli_env() -> dict:
    from mrdrive_launch.domains import test_range

    lo, hi = test_range()
    return dict(os.environ, MRDRIVE_RUN_DOMAINS=f"{lo}-{hi}")


def _alive(proc) -> bool:
    """Whether any thread of the process still runs: a process whose main
    thread has ended is listed as a zombie while its other threads are being
    torn down, and its files (the inherited lock) close only after the last."""
    if not proc.is_running():      # ended and reaped (or the pid reused)
        return False
    try:
        tasks = os.listdir(f"/proc/{proc.pid}/task")
    except FileNotFoundError:
        return False
    for tid in tasks:
        try:
            with open(f"/proc/{proc.pid}/task/{tid}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, IndexError):
            continue
        if state not in ("Z", "X"):
            return True
    return False


def _claimed_by(domain_id: int, pid: int) -> bool:
    """Whether the claim that process ``pid`` took of the domain still holds:
    a flock of the domain's lock file placed by ``pid`` is listed in
    /proc/locks (it stays listed under that pid while any process that
    inherited it lives, also after ``pid`` died; another claimer of the
    freed domain, e.g. a test of another checkout, is listed under its own)."""
    from mrdrive_launch import domains

    inode = str(os.stat(domains._lock_dir() / f"mrdrive-domain-{domain_id}.lock").st_ino)
    with open("/proc/locks") as f:
        for line in f:
            fields = line.split()
            if "FLOCK" in fields and fields[-3].split(":")[-1] == inode \
                    and fields[-4] == str(pid):
                return True
    return False


def _start_run(tmp_path):
    """`mrdrive run` of one graph long enough to be killed while it runs;
    returns (process, its node processes, its domain) once the graph runs.

    A run whose graph fails before it runs is not what these tests are about
    (their subject is what a signal leaves behind): it is reported as a
    warning with its output and logs, and a second run is tried once."""
    first = _try_start_run(tmp_path / "out")
    if not isinstance(first, str):
        return first
    warnings.warn(f"test_orphans: a run failed before its graph ran; trying once more:\n{first}")
    second = _try_start_run(tmp_path / "out2")
    if isinstance(second, str):
        pytest.fail(f"two runs failed before their graph ran:\n{first}\n=====\n{second}")
    return second


def _try_start_run(out: Path):
    """(process, node processes, domain) once the graph runs, or the text of
    why it did not."""
    p = subprocess.Popen([sys.executable, "-m", "mrdrive_cli", "run", "--rig", "nominal",
                          "--mode", "off", "--duration", "10", "--no-build", "--no-report",
                          "--jobs", "1", "--out", str(out)],
                         cwd=out.parent, env=_cli_env(), stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    lines, domain = [], None
    deadline = time.monotonic() + scaled(START_S)
    for line in p.stderr:
        lines.append(line.rstrip("\n"))
        found = re.search(r"on ROS domain (\d+)", line)
        if found:
            domain = int(found.group(1))
        if "nominal_off: starting the graph" in line:
            break
        assert time.monotonic() < deadline, "\n".join(lines)
    else:
        return _why(p, out, lines, "the run ended before its graph started")
    # the graph runs once its plant logs progress (run shows bars only on a terminal)
    plant_log = out / "logs" / "nominal_off" / "plant.log"
    while not (plant_log.is_file()
               and re.search(r"progress +[1-9]\d* %", plant_log.read_text(errors="replace"))):
        if p.poll() is not None:
            return _why(p, out, lines, "the graph did not run")
        assert time.monotonic() < deadline, _why(p, out, lines, "the graph did not run in time")
        time.sleep(0.1)
    nodes = psutil.Process(p.pid).children()
    names = sorted(os.path.basename(n.cmdline()[1]) for n in nodes)
    assert names == ["controller", "estimator", "plant", "recorder"], names
    return p, nodes, domain


def _why(p, out: Path, lines: list, what: str) -> str:
    """What the run printed and its nodes logged (the run is stopped)."""
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    rest = p.stderr.read()
    p.stderr.close()
    logs = {f.name: f.read_text(errors="replace")[-1500:]
            for f in sorted((out / "logs").rglob("*.log"))}
    return (f"{what} (exit {p.returncode}):\n" + "\n".join(lines) + "\n" + rest
            + "".join(f"\n--- {n}:\n{t}" for n, t in logs.items()))


def _assert_gone_and_then_free(nodes, domain: int, run_pid: int) -> None:
    """Every node ends within GONE_S; the run's claim of the domain is never
    released while one is alive, and released once all are gone."""
    deadline = time.monotonic() + scaled(GONE_S)
    while True:
        alive = [n for n in nodes if _alive(n)]
        if not alive:
            break
        if not _claimed_by(domain, run_pid):
            still = [n.pid for n in alive if _alive(n)]
            assert not still, f"domain {domain} free while nodes {still} run"
        assert time.monotonic() < deadline, f"nodes left: {[n.pid for n in alive]}"
        time.sleep(0.05)
    assert not _claimed_by(domain, run_pid)


def _stop(p) -> None:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    p.stderr.close()


def test_sighup_stops_the_graph_like_sigterm(tmp_path):
    p, nodes, domain = _start_run(tmp_path)
    try:
        os.kill(p.pid, signal.SIGHUP)          # the terminal closed
        rest = p.stderr.read()
        assert p.wait(timeout=GONE_S) == 130, rest
        assert "interrupted; all nodes stopped" in rest, rest
        _assert_gone_and_then_free(nodes, domain, p.pid)
    finally:
        _stop(p)


def test_sigkill_of_run_leaves_no_node(tmp_path):
    p, nodes, domain = _start_run(tmp_path)
    try:
        os.kill(p.pid, signal.SIGKILL)         # no handler runs
        p.wait(timeout=30)
        _assert_gone_and_then_free(nodes, domain, p.pid)
    finally:
        _stop(p)


def test_a_domain_with_nodes_left_on_it_is_refused(tmp_path, supervisor, domain_id):
    """A node on the domain that holds no claim of it (left by an earlier
    run, or started by hand): `run --domain` refuses it in one line."""
    from tests.core.test_cli_input import refused

    supervisor.start("controller", "mrdrive_controller", "controller")
    line = refused("run", "--domain", domain_id, "--no-build", "--out", tmp_path / "o",
                   needle=f"--domain {domain_id}: ", cwd=tmp_path)
    assert "mrdrive node process" in line and "still on it" in line, line
    assert not (tmp_path / "o").exists()
