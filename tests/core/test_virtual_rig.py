"""The virtual rig (``scripts/mrdrive virtual-rig``) and the driver's ``udp``
backend, without ROS and without launch: start-up, a closed loop, bad and
lost frames, the hardware watchdog, a rig crash and a restart.

Every wait is for an event with a generous deadline (counted in reads or
seconds); nothing depends on how fast the shared machine is.
"""
from __future__ import annotations

import os
import queue
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mrdrive_driver.device.backend import DeviceError
from mrdrive_driver.device.udp import UdpBackend

ROOT = Path(__file__).resolve().parents[2]
MRDRIVE = ROOT / "scripts" / "mrdrive"
#: a rig's start-up builds (or loads) the instrumented line and compiles the kernels
START_DEADLINE_S = 600.0
#: generous link timeout of the backend in these tests (the machine may stall)
LINK_S = 10.0
START_LINE = re.compile(r"udp 127\.0\.0\.1:(\d+)")


class Rig:
    """A virtual-rig process and the port of its start line."""

    def __init__(self, tmp_path: Path, *args: str, port: int = 0):
        self.log = tmp_path / f"virtual_rig_{time.monotonic_ns()}.err"
        self.proc = subprocess.Popen(
            [str(MRDRIVE), "virtual-rig", "--port", str(port), *args],
            stdout=subprocess.PIPE, stderr=self.log.open("w"), text=True)
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in self.proc.stdout],
                         daemon=True).start()
        try:
            self.start_line = lines.get(timeout=START_DEADLINE_S)
        except queue.Empty:
            self.stop()
            pytest.fail(f"no start line from the virtual rig: {self.log.read_text()}")
        m = START_LINE.search(self.start_line)
        assert m, self.start_line
        self.port = int(m.group(1))

    def signal(self, sig) -> None:
        self.proc.send_signal(sig)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=60)
        return self.proc.returncode


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    r = Rig(tmp_path_factory.mktemp("vrig"), "--lines", "5000", "--drop-burst", "50")
    yield r
    assert r.stop() == 0, r.log.read_text()
    assert "virtual-rig: stopped after" in r.log.read_text()


@pytest.fixture
def backend(rig):
    b = UdpBackend(port=rig.port, link_timeout_s=LINK_S, connect_timeout_s=60.0)
    yield b
    b.stop()


def read_until(b, predicate, max_reads: int, write=None):
    """Read (writing ``write`` after each read if given) until predicate(sample)."""
    for _ in range(max_reads):
        s = b.read()
        if write is not None:
            b.write(write)
        if predicate(s):
            return s
    pytest.fail(f"condition not met within {max_reads} reads; counts {b.counts()}")


@pytest.mark.slow
def test_start_up(rig, backend):
    assert "protocol v1" in rig.start_line and "watchdog 50 ms" in rig.start_line
    info = backend.start()
    assert info.rig_name == "nominal" and not info.simulated
    assert info.period_s == pytest.approx(1e-3, abs=1e-12)
    assert info.schema.sensor_names == ("motor", "damper_1", "damper_2", "tool",
                                        "overload_coupling_left", "brake_input")
    assert info.damper_names == ("damper_1", "damper_2")
    assert info.schema.segment_names == ("coupling_1", "coupling_2")     # torque meters
    assert np.allclose(info.k_min, 0.02) and np.allclose(info.k_max, 10.0)
    s0 = backend.read()
    s1 = backend.read()
    assert s1.t > s0.t >= 0.0
    for s in (s0, s1):
        assert np.all(np.isfinite(s.sensor_speeds)) and np.all(np.isfinite(s.ring_speeds))
        assert np.all(np.isfinite(s.segment_torques)) and np.all(np.isfinite(s.k_effective))
        assert np.isnan(s.motor_torque) and np.isnan(s.retarding_torque)   # not measured
        assert np.all(np.isnan(s.damper_torques))
    c = backend.counts()
    assert c["bad"] == 0 and c["good"] >= 3


def test_closed_loop(backend):
    """A few hundred periods of a simple k law on the measured speeds: every
    sample one period or more after the previous one, the k in effect
    following the command (read back as coil current), the counters clean."""
    info = backend.start()
    kmin, kmax = info.k_min, info.k_max
    ts, n = [], 400
    for _ in range(n):
        s = backend.read()
        slip = s.sensor_speeds[[1, 2]] - s.ring_speeds
        k = np.clip(0.5 * np.abs(slip), kmin, kmax)
        backend.write(k)
        ts.append(s.t)
        assert np.all(np.isfinite(s.sensor_speeds)) and np.all(np.isfinite(s.ring_speeds))
        assert np.all(s.k_effective >= kmin - 1e-6) and np.all(s.k_effective <= kmax + 1e-6)
    steps = np.diff(ts)
    assert np.all(steps >= 1e-3 - 1e-9)
    assert np.allclose(steps / 1e-3, np.round(steps / 1e-3), atol=1e-6)   # on the grid
    # the command reaches the coils: a held k = 5 shows up as the k in effect
    k5 = np.full(2, 5.0)
    backend.write(k5)
    s = read_until(backend, lambda s: np.allclose(s.k_effective, 5.0, rtol=1e-3), 5000,
                   write=k5)
    assert np.array_equal(s.k_command, k5)
    c = backend.counts()
    assert c["bad"] == 0 and c["rig_rx_bad"] == 0 and c["out_of_order"] == 0


def test_lost_frames(rig, backend):
    """A burst of 50 MEASUREMENT frames dropped by the rig (SIGUSR1): counted
    as lost, the next sample comes after the gap, the link stays up."""
    backend.start()
    read_until(backend, lambda s: True, 10)
    before = backend.counts()["lost"]
    t_prev = [backend.read().t]
    gaps = []

    def gap_seen(s):
        gaps.append(s.t - t_prev[0])
        t_prev[0] = s.t
        return backend.counts()["lost"] - before >= 50

    rig.signal(signal.SIGUSR1)
    s = read_until(backend, gap_seen, 100_000)
    assert max(gaps) >= 0.051 - 1e-9          # 50 frames missing between two samples
    read_until(backend, lambda s: np.all(np.isfinite(s.sensor_speeds)), 10)
    assert backend.counts()["bad"] == 0


def test_bad_frames_both_ways(rig, backend):
    """Bad frames are counted and rejected by both sides, and neither stops:
    the rig sends one of each kind (SIGUSR2), the host's rig receives garbage."""
    backend.start()
    rig.signal(signal.SIGUSR2)
    want = ("bad_crc", "bad_version", "bad_magic", "bad_length")
    read_until(backend, lambda s: all(backend.counts()[k] >= 1 for k in want), 100_000)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as junk:
        for data in (b"", b"hello", b"MRDR" + bytes(40), os.urandom(300)):
            junk.sendto(data, ("127.0.0.1", rig.port))
    read_until(backend, lambda s: backend.counts()["rig_rx_bad"] >= 3, 100_000)
    assert rig.proc.poll() is None


def test_hardware_watchdog(backend):
    """No set-point for the watchdog time: the rig sets the coils to 0 A (k
    falls to k_min) and says so; the next set-point releases it."""
    info = backend.start()
    k5 = np.full(2, 5.0)
    read_until(backend, lambda s: np.allclose(s.k_effective, 5.0, rtol=1e-3), 5000, write=k5)
    trips = backend.counts()["watchdog_trips"]
    read_until(backend, lambda s: backend.counts()["watchdog_tripped"]
               and np.allclose(s.k_effective, info.k_min, rtol=1e-3), 100_000)
    assert backend.counts()["watchdog_trips"] > trips
    read_until(backend, lambda s: not backend.counts()["watchdog_tripped"]
               and np.allclose(s.k_effective, 5.0, rtol=1e-3), 100_000, write=k5)


@pytest.mark.slow
def test_cli_refuses_a_non_loopback_host():
    out = subprocess.run([str(MRDRIVE), "virtual-rig", "--host", "192.168.10.10"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2
    assert "not a loopback address" in out.stderr and len(out.stderr.splitlines()) == 1


def test_start_without_a_rig_is_one_clear_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]           # free again once closed
    b = UdpBackend(port=port, connect_timeout_s=1.0)
    with pytest.raises(DeviceError, match="no INFO from the rig at udp 127.0.0.1:") as exc:
        b.start()
    assert "\n" not in str(exc.value)
    b.stop()
    b.stop()                                # idempotent


@pytest.mark.slow
def test_rig_crash_and_restart(tmp_path):
    """The rig killed (SIGKILL) mid-run: read() raises one DeviceError saying
    the link is lost, fail_safe() holds; a new rig on the same port and a
    new start() run again."""
    rig = Rig(tmp_path)
    b = UdpBackend(port=rig.port, link_timeout_s=2.0, connect_timeout_s=60.0)
    try:
        b.start()
        for _ in range(50):
            b.read()
            b.write(np.full(2, 3.0))
        rig.proc.kill()
        rig.proc.wait(timeout=60)
        t0 = time.monotonic()
        with pytest.raises(DeviceError) as exc:
            for _ in range(1_000_000):
                b.read()
        assert time.monotonic() - t0 < 60.0
        msg = str(exc.value)
        assert msg.startswith("link lost: ") and "\n" not in msg, msg
        b.fail_safe()                       # never raises, the rig being gone
        assert b.counts()["fail_safe"]
        again = Rig(tmp_path, port=rig.port)
        try:
            info = b.start()
            assert info.rig_name == "nominal"
            s0, s1 = b.read(), b.read()
            assert s1.t > s0.t and np.all(np.isfinite(s1.sensor_speeds))
            assert not b.counts()["fail_safe"]          # a new session
        finally:
            b.stop()
            assert again.stop() == 0
    finally:
        b.stop()
        rig.stop()
