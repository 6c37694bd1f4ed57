"""A log that runs out of room (full disk, quota, file-size limit) ends as a
valid MCAP file with every chunk written before the failure (issue 24)."""
from __future__ import annotations

import errno
import os
import resource
import signal
import subprocess
import sys
import textwrap

import pytest
from mcap.reader import make_reader

from mrdrive_core.io import mcaplog as ml

F64 = "std_msgs/msg/Float64"
PAYLOAD = bytes(range(256)) * 40           # 10 KiB, a large spectrum's order


def _fill(path, sink_limit=None, n=2000):
    """Write ``n`` messages until the log refuses; returns (log, error)."""
    log = ml.McapLog(path, {"mode": "off"}, chunk_flush_s=10.0, background_flush=False,
                     compression="")
    cid = log.add_topic("/value", F64, definition="float64 data\n", type_hash_str="")
    err = None
    try:
        for i in range(n):
            log.write(cid, PAYLOAD, 1_000_000 * i)
        log.close()
    except ml.LogFullError as exc:
        err = exc
    return log, err


def _read_all_ways(path):
    ours = list(ml.read_messages(path))
    with open(path, "rb") as f:
        theirs = list(make_reader(f).iter_messages())
    return ours, theirs


def test_a_full_disk_closes_a_valid_file_with_every_whole_chunk(tmp_path, monkeypatch):
    room = 600_000                      # bytes the "disk" holds; a cut frees them again
    real_write = os.write

    def write(fd, data):
        if fd == state["fd"]:
            left = room - os.lseek(fd, 0, os.SEEK_CUR)
            if left <= 0:
                raise OSError(errno.ENOSPC, "No space left on device")
            data = bytes(data[:left])      # a partial write, as a filling disk gives
        return real_write(fd, data)

    state = {"fd": None}
    real_open = ml._Sink.__init__

    def sink_init(self, path):
        real_open(self, path)
        state["fd"] = self.fd

    monkeypatch.setattr(ml._Sink, "__init__", sink_init)
    monkeypatch.setattr(ml.os, "write", write)
    path = tmp_path / "full.mcap"
    log, err = _fill(path)
    monkeypatch.undo()
    assert err is not None and err.errno == errno.ENOSPC
    assert 0 < err.n_kept < err.n_messages
    assert ml.is_complete(path)              # ends with the magic: a valid file
    ours, theirs = _read_all_ways(path)
    assert len(ours) == len(theirs) == err.n_kept
    assert all(m[3] == PAYLOAD for m in ours)
    with pytest.raises(ml.LogFullError):     # the log stays failed, never half-written
        log.write(1, PAYLOAD, 10**12)
    log.close()                              # idempotent after a failure


def test_a_file_size_limit_closes_a_valid_file(tmp_path):
    """``ulimit -f``: the OS refuses with EFBIG (SIGXFSZ ignored, as Python does
    not; a recorder started under such a limit must not die of the signal)."""
    path = tmp_path / "limited.mcap"
    child = textwrap.dedent(f"""
        import resource, signal, sys
        sys.path[:0] = {sys.path!r}
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (400 * 1024, 400 * 1024))
        from tests.core.test_mcaplog_full import _fill
        log, err = _fill({str(path)!r})
        print(err.errno, err.n_kept, err.n_messages)
    """)
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True,
                         timeout=120, cwd=os.getcwd())
    assert out.returncode == 0, out.stderr
    code, kept, total = map(int, out.stdout.split())
    assert code == errno.EFBIG and 0 < kept < total
    assert path.stat().st_size <= 400 * 1024
    ours, theirs = _read_all_ways(path)
    assert len(ours) == len(theirs) == kept


def test_chunks_close_by_size_so_large_messages_reach_the_disk_early(tmp_path):
    """Start-up spectra are up to about 120 KB each: the first chunk must not
    wait for ``chunk_flush_s`` while it grows to megabytes."""
    path = tmp_path / "big.mcap"
    log = ml.McapLog(path, {}, chunk_flush_s=10.0, background_flush=False)
    cid = log.add_topic("/value", F64, definition="float64 data\n", type_hash_str="")
    spectrum = os.urandom(120_000)
    for i in range(5):
        log.write(cid, spectrum, i)
    # 5 x 120 kB > 256 KiB: at least one whole chunk is on disk, unclosed log
    assert len(list(ml.read_messages(path))) >= 2
    log.close()
