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
