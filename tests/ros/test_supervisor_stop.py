"""``Supervisor.stop_all`` stops every process at once (issue 24: an
interrupted ``mrdrive run`` leaves no node within 2 s of its SIGHUP).

No timing is asserted: each child, on SIGINT, marks that it got it and
exits 0 only once every child has marked it.  Stopped one after the other,
the first child would wait for SIGINTs that come only after it has ended,
and be ended by the SIGTERM after the timeout instead (exit -15)."""
from __future__ import annotations

import sys

CHILD = r"""
import os, signal, sys, time
from pathlib import Path
marks, n, me = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
got = []
signal.signal(signal.SIGINT, lambda *_: got.append(1))
(marks / f"{me}.up").touch()
while not got:
    time.sleep(0.01)
(marks / f"{me}.int").touch()
while len(list(marks.glob("*.int"))) < n:
    time.sleep(0.01)
sys.exit(0)
"""


def test_stop_all_signals_every_process_before_waiting_for_any(tmp_path):
    from mrdrive_launch.supervisor import Supervisor, loopback_env

    from tests.ros.conftest import wait_for
    from tests.timing import deadline

    n = 3
    sup = Supervisor(loopback_env(), log_dir=tmp_path / "logs")
    procs = [sup.start_cmd(f"child_{i}", [sys.executable, "-c", CHILD, str(tmp_path), str(n),
                                          f"child_{i}"]) for i in range(n)]
    try:
        wait_for(lambda: len(list(tmp_path.glob("*.up"))) == n, 60, "every child up")
        # a generous timeout: a child is SIGTERMed only if the others' SIGINT never comes
        codes = sup.stop_all(timeout=deadline(20.0))
    finally:
        for m in procs:
            if m.alive():
                m.proc.kill()
    assert codes == {f"child_{i}": 0 for i in range(n)}, codes
    assert len(list(tmp_path.glob("*.int"))) == n
