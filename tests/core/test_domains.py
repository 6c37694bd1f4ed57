"""ROS domain claims (mrdrive_launch.domains): exclusive, and a
domain just released rests before it is claimed again, so that a node still
listed on it (killed, or being destroyed) cannot meet the next claimer's."""
from __future__ import annotations

import os
import time

import pytest

from mrdrive_launch import domains


@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(domains, "_lock_dir", lambda: tmp_path)
    monkeypatch.setattr(domains, "node_processes", lambda: {})   # none of this machine's
    return tmp_path


def test_a_claimed_domain_is_not_claimed_twice(lock_dir):
    with domains.claim_domain(10, 12, start=10) as a, domains.claim_domain(10, 12, start=10) as b:
        assert a.domain_id == 10 and b.domain_id == 11
    with pytest.raises(RuntimeError, match=r"no free ROS domain id in \[10, 10\]"):
        with domains.claim_domain(10, 10):
            domains.claim_domain(10, 10)


def test_a_released_domain_rests_unless_no_rested_one_is_free(lock_dir):
    domains.claim_domain(10, 12, start=10).close()
    # 10 was released just now: the search passes it over for 11
    with domains.claim_domain(10, 12, start=10) as c:
        assert c.domain_id == 11
    # both rest; 12 never claimed
    with domains.claim_domain(10, 12, start=10) as c:
        assert c.domain_id == 12
    # every one rests: the longest-rested (10) is taken rather than none
    old = time.time() - 5
    os.utime(lock_dir / "mrdrive-domain-10.lock", (old, old))
    with domains.claim_domain(10, 12, start=11) as c:
        assert c.domain_id == 10
    # rested long enough: the search order again
    old = time.time() - domains.REST_S - 1
    for dom in (10, 11, 12):
        os.utime(lock_dir / f"mrdrive-domain-{dom}.lock", (old, old))
    with domains.claim_domain(10, 12, start=11) as c:
        assert c.domain_id == 11
    # an explicit domain (--domain N) is claimed however recently it was used
    with domains.claim_domain(11, 11) as c:
        assert c.domain_id == 11


def test_the_rest_covers_the_dds_lease():
    """The rest must outlast a dead participant's lease (its nodes stay listed)."""
    import re
    from pathlib import Path

    xml = (Path(__file__).resolve().parents[2] / "src" / "mrdrive_common" / "config"
           / "fastdds_discovery.xml").read_text()
    lease = float(re.search(r"<leaseDuration><sec>(\d+)</sec>", xml).group(1))
    assert domains.REST_S > lease


def test_a_domain_with_mrdrive_nodes_on_it_is_not_claimed(lock_dir, monkeypatch):
    monkeypatch.setattr(domains, "node_processes", lambda: {10: [4321]})
    with domains.claim_domain(10, 11, start=10) as a:
        assert a.domain_id == 11
    with pytest.raises(RuntimeError, match=r"no free ROS domain id in \[10, 10\]"):
        domains.claim_domain(10, 10)


def test_node_processes_finds_an_installed_executable_by_its_domain(tmp_path):
    """A process running <prefix>/lib/mrdrive_<pkg>/<exe> with ROS_DOMAIN_ID=N
    is listed under N until it ends."""
    import subprocess
    import sys

    exe = tmp_path / "lib" / "mrdrive_fake" / "node"
    exe.parent.mkdir(parents=True)
    exe.write_text("import sys, time\nsys.stdout.write('up\\n'); sys.stdout.flush()\n"
                   "time.sleep(600)\n")
    p = subprocess.Popen([sys.executable, str(exe)], stdout=subprocess.PIPE, text=True,
                         env=dict(os.environ, ROS_DOMAIN_ID="231"))
    try:
        assert p.stdout.readline() == "up\n"
        assert p.pid in domains.node_processes().get(231, [])
    finally:
        p.kill()
        p.wait()
    assert p.pid not in domains.node_processes().get(231, [])


def test_a_process_that_inherited_the_lock_holds_the_claim_until_it_ends(lock_dir):
    """The nodes of a run inherit its domain's lock (mrdrive_launch.supervisor):
    the domain stays claimed after the claimer let go, until they end."""
    import subprocess
    import sys

    claim = domains.claim_domain(10, 10)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"],
                             pass_fds=(claim.fileno(),))
    try:
        claim.close()
        with pytest.raises(RuntimeError, match="no free ROS domain id"):
            domains.claim_domain(10, 10, rest_s=0.0)
    finally:
        child.kill()
        child.wait()
    domains.claim_domain(10, 10, rest_s=0.0).close()
