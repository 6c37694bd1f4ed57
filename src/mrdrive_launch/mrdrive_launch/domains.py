"""ROS domain ids that no other mrdrive process on this machine is using.

A domain is claimed by an exclusive, non-blocking ``flock`` on
``<tmp>/mrdrive-domain-<id>.lock`` and released when the claim is closed (or
the process ends, whatever way) and every process that inherited the lock
has ended.  Test runs, `mrdrive run` and parallel
developers on one machine therefore never share a domain by accident.

The nodes a claimer starts inherit the lock (``DomainClaim.fileno``,
``mrdrive_launch.supervisor``), so a domain stays claimed until its last
node has ended, even when the claimer was killed.  A domain on which mrdrive
node processes still run without a claim (left by a run before this rule,
or started by hand) is not claimed either (:func:`node_processes`).
DDS traffic stays on loopback regardless (ROS_AUTOMATIC_DISCOVERY_RANGE).
"""
from __future__ import annotations

import fcntl
import os
import re
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

#: highest domain id Fast DDS accepts with the default port mapping
MAX_DOMAIN_ID = 232


@dataclass
class DomainClaim:
    """A claimed domain id; ``close()`` (or the end of the process) frees it."""

    domain_id: int
    _fd: int

    def fileno(self) -> int:
        """The lock's file descriptor: a process that inherits it holds the
        claim until it ends."""
        return self._fd

    def close(self) -> None:
        if self._fd >= 0:
            _stamp(self._fd)      # released now: the next claimer lets it rest
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> "DomainClaim":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _lock_dir() -> Path:
    d = Path(tempfile.gettempdir()) / "mrdrive-domains"
    d.mkdir(exist_ok=True)
    return d


#: how long a released domain rests before it is claimed again [s]: the DDS
#: lease duration (20 s, src/mrdrive_common/config/fastdds_discovery.xml) plus
#: a margin.  A node of a process that died without leaving the graph stays
#: listed by its peers for that long, and a plant refuses to start while
#: "another /plant" is listed on its domain.
REST_S = 25.0


def _stamp(fd: int) -> None:
    """Mark the lock file of ``fd`` as claimed or released now (its mtime)."""
    try:
        os.utime(fd)
    except OSError:
        pass


def _rested_for(path: Path, now: float) -> float:
    """Seconds since the domain of lock file ``path`` was last claimed or
    released (infinite for a domain never claimed)."""
    try:
        return now - path.stat().st_mtime
    except FileNotFoundError:
        return float("inf")


def claim_domain(lo: int = 100, hi: int = 199, start: int | None = None,
                 rest_s: float = REST_S) -> DomainClaim:
    """Claim a free domain id in [lo, hi], searching from ``start`` (default:
    a per-process offset, so concurrent claimers rarely contend).

    A domain claimed or released less than ``rest_s`` ago is taken only when
    no rested one is free (then the longest-rested of them): a node that was
    killed, or is being destroyed, may still be listed on it.

    A domain with mrdrive node processes on it (:func:`node_processes`) is
    taken.  Raises RuntimeError when every id of the range is taken.
    """
    if not 0 <= lo <= hi <= MAX_DOMAIN_ID:
        raise ValueError(f"domain range [{lo}, {hi}] outside [0, {MAX_DOMAIN_ID}]")
    n = hi - lo + 1
    first = (os.getpid() * 13) % n if start is None else (int(start) - lo) % n
    d = _lock_dir()
    now = time.time()
    order = [lo + (first + i) % n for i in range(n)]
    rest = {dom: _rested_for(d / f"mrdrive-domain-{dom}.lock", now) for dom in order}
    # rested domains first, in search order; then the others, longest-rested first
    order = ([dom for dom in order if rest[dom] >= rest_s]
             + sorted((dom for dom in order if rest[dom] < rest_s), key=lambda x: -rest[x]))
    busy = None
    for dom in order:
        fd = os.open(d / f"mrdrive-domain-{dom}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        busy = node_processes() if busy is None else busy
        if dom in busy:
            os.close(fd)
            continue
        _stamp(fd)
        return DomainClaim(dom, fd)
    raise RuntimeError(f"no free ROS domain id in [{lo}, {hi}]")


#: an installed mrdrive executable, as ``ros2 run`` resolves it:
#: <prefix>/lib/<mrdrive package>/<executable>
_NODE_EXECUTABLE = re.compile(rb"/lib/mrdrive_[a-z_]+/[a-z_]+$")


def node_processes() -> dict[int, list[int]]:
    """The mrdrive node processes on this machine, by ROS domain id:
    {domain: [pid, ...]} (the process's ROS_DOMAIN_ID; unset: 0).  Only
    processes whose /proc entries this user may read are seen."""
    found: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            argv = Path(entry.path, "cmdline").read_bytes().split(b"\0")[:3]
            if not any(_NODE_EXECUTABLE.search(a) for a in argv):
                continue
            env = Path(entry.path, "environ").read_bytes().split(b"\0")
        except OSError:          # ended meanwhile, or not ours
            continue
        value = next((e[len(b"ROS_DOMAIN_ID="):] for e in env
                      if e.startswith(b"ROS_DOMAIN_ID=")), b"0")
        if value.strip().isdigit():
            found.setdefault(int(value), []).append(int(entry.name))
    return found


#: default range of `mrdrive run` (MRDRIVE_RUN_DOMAINS): below the test ranges
#: (100-232) and without 42, the default ROS_DOMAIN_ID of scripts/env.sh for
#: nodes started by hand
RUN_DOMAINS = "50-99"


def domain_range(variable: str, default: str) -> tuple[int, int]:
    """The range "lo-hi" in the environment variable ``variable`` (else ``default``)."""
    text = os.environ.get(variable, default)
    try:
        lo, hi = (int(v) for v in text.split("-"))
    except ValueError:
        raise ValueError(f"{variable} must be 'lo-hi', not {text!r}") from None
    if lo > hi:
        raise ValueError(f"{variable}={text}: the first id must not exceed the last")
    if not 0 <= lo <= hi <= MAX_DOMAIN_ID:
        raise ValueError(f"{variable}={text}: outside [0, {MAX_DOMAIN_ID}]")
    return lo, hi


def test_range() -> tuple[int, int]:
    """The domain range tests claim from: MRDRIVE_TEST_DOMAINS="lo-hi"
    (default 100-199)."""
    return domain_range("MRDRIVE_TEST_DOMAINS", "100-199")


def run_range() -> tuple[int, int]:
    """The domain range `mrdrive run` claims from: MRDRIVE_RUN_DOMAINS="lo-hi"
    (default :data:`RUN_DOMAINS`)."""
    return domain_range("MRDRIVE_RUN_DOMAINS", RUN_DOMAINS)
