"""The UDP rig link, ROS-free: frames of protocol v1 (round trip, every
rejection, sequence gaps, counter wrap-around), counts -> speed against its
closed form, the virtual rig's hardware models (encoders with index pulse,
torque meters, coil-current map) and the loopback rule.  docs/rig-protocol.md.
"""
from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from mrdrive_driver.device import protocol as pr
from mrdrive_driver.device.udp import CountSpeed, UdpBackend
from mrdrive_driver.device.backend import DeviceError

from tests.core.test_architecture import ROS_PACKAGES, _imports, _package_of

ROOT = Path(__file__).resolve().parents[2]

INFO = pr.Info("nominal", 1_000_000, 50_000_000, ("motor", "tool", "damper_1"),
               (pr.KIND_SHAFT, pr.KIND_SHAFT, pr.KIND_RING), (2048, 5000, 1024),
               ("coupling_1", "coupling_2"), ("damper_1",), (2.0,), (0.02,), (10.0,))
MEAS = pr.Measurement(time_ns=2**40 + 7, status=pr.STATUS_RUNNING | pr.STATUS_WATCHDOG,
                      setpoint_seq=41, rx_bad=1, rx_lost=2, overruns=3,
                      counts=(0, 2**32 - 1, 12345), index_latch=(0, 8192, 4),
                      index_events=(0, 1, 2), torques_nm=(1.5, -2.25),
                      currents_a=(0.75,))


def frame_with(frame: bytes, offset: int, value: bytes, fix_crc: bool = True) -> bytes:
    """``frame`` with bytes replaced at ``offset`` (and a valid CRC again)."""
    b = bytearray(frame)
    b[offset:offset + len(value)] = value
    if fix_crc:
        b[-4:] = struct.pack("<I", zlib.crc32(bytes(b[:-4])))
    return bytes(b)


@pytest.mark.parametrize("msg", [pr.Hello(), INFO, MEAS, pr.Setpoint((0.0, 1.25, 2.0), 99)],
                         ids=["hello", "info", "measurement", "setpoint"])
def test_round_trip(msg):
    frame = pr.encode(msg, 2**32 - 1)
    seq, back = pr.decode(frame)
    assert seq == 2**32 - 1
    assert back == msg          # every value here is exact in its wire type
    assert len(frame) == pr.OVERHEAD + struct.unpack_from("<H", frame, 6)[0]


def test_header_layout():
    """The first 12 bytes as docs/rig-protocol.md states them."""
    frame = pr.encode(pr.Setpoint((1.0,)), 7)
    assert frame[:4] == b"MRDR" and frame[4] == pr.VERSION == 1
    assert frame[5] == pr.FrameType.SETPOINT
    assert struct.unpack_from("<I", frame, 8)[0] == 7
    assert struct.unpack_from("<I", frame, len(frame) - 4)[0] == zlib.crc32(frame[:-4])


GOOD = pr.encode(MEAS, 5)
#: one bad frame per reason of ``decode`` (all but "crc" with a valid CRC)
BAD = {
    "crc": frame_with(GOOD, 20, b"\x00\x01", fix_crc=False),
    "version": frame_with(GOOD, 4, bytes([pr.VERSION + 1])),
    "magic": frame_with(GOOD, 0, b"MRDX"),
    "length": GOOD[:-1],
    "type": frame_with(GOOD, 5, b"\x09"),
    # a SETPOINT whose count field says 3 currents but carries 2
    "payload": frame_with(pr.encode(pr.Setpoint((1.0, 2.0)), 1), pr.HEADER.size + 4,
                          struct.pack("<H", 3)),
}


@pytest.mark.parametrize("reason", sorted(BAD))
def test_bad_frames_are_rejected_with_their_reason(reason):
    with pytest.raises(pr.FrameError) as exc:
        pr.decode(BAD[reason])
    assert exc.value.reason == reason
    counts = pr.LinkCounts()
    assert counts.receive(BAD[reason]) is None
    assert counts.bad[reason] == 1 and counts.good == 0


def test_garbage_never_raises_anything_but_frame_error():
    rng = np.random.default_rng(1)
    counts = pr.LinkCounts()
    for n in (0, 1, 11, 12, 16, 17, 64, 200, 1500):
        for _ in range(50):
            data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
            if n >= 4 and rng.random() < 0.5:
                data = b"MRDR" + bytes([1]) + data[5:]
            assert counts.receive(data) is None
    assert counts.n_bad == 9 * 50


def test_sequence_gaps_duplicates_and_wrap():
    s = pr.SequenceCheck()
    assert s.accept(10) and s.accept(11)
    assert s.accept(15) and s.lost == 3                  # 12, 13, 14 lost
    assert not s.accept(15) and not s.accept(12)         # duplicate, late
    assert s.out_of_order == 2 and s.last == 15
    s.reset()
    assert s.accept(2**32 - 2) and s.accept(2**32 - 1) and s.accept(0)   # wraps
    assert s.accept(3) and s.lost == 3 + 2                # 1, 2 lost across nothing
    s.reset()
    assert s.accept(2**32 - 1) and s.accept(1) and s.lost == 5 + 1       # 0 lost


def test_link_counts_session_restarts_numbering():
    c = pr.LinkCounts()
    assert c.receive(pr.encode(MEAS, 1000)) == MEAS
    assert c.receive(pr.encode(MEAS, 3)) is None         # older: out of order
    assert c.receive(pr.encode(INFO, 1), session=pr.Info) == INFO   # new session
    assert c.receive(pr.encode(MEAS, 2)) == MEAS
    assert c.as_dict()["out_of_order"] == 1 and c.seq.lost == 0


def test_wrapped_difference():
    assert pr.wrapped_difference(5, 2**32 - 3) == 8
    assert pr.wrapped_difference(2**32 - 3, 5) == -8
    assert pr.wrapped_difference(2**31 - 1, 0) == 2**31 - 1


# ---------------------------------------------------------------------------
# counts -> speed (udp backend)
# ---------------------------------------------------------------------------
def _counts(omega, t, cpr, offset=0):
    """Ideal quadrature counter at constant speed, as the wire carries it."""
    return (np.floor(omega * t * cpr / (2 * math.pi)).astype(np.int64) + offset) & 0xFFFFFFFF


@pytest.mark.parametrize("lines", [2048, 5000])
@pytest.mark.parametrize("window", [1, 4])
def test_count_speed_constant_speed_closed_form(lines, window):
    """Constant speed: every estimate within the quantisation bound 2 pi /
    (4 lines W T) of the true speed, and the mean over the run is the exact
    mean speed (the count differences telescope) within 2 pi / (4 lines N T)."""
    T, n, cpr = 1e-3, 2000, 4 * lines
    omegas = np.array([176.0, -37.3, 0.0])
    t = np.arange(n + 1) * T
    # start just below the u32 wrap so the counters wrap during the run
    raw = np.stack([_counts(w, t, cpr, offset=2**32 - 50_000) for w in omegas], axis=1)
    est = CountSpeed([cpr] * 3, window)
    out = np.array([est.push(int(round(tk * 1e9)), raw[k]) for k, tk in enumerate(t)])
    assert np.all(np.isnan(out[0]))
    q = 2 * math.pi / (cpr * T)
    for k in range(window, n + 1):
        assert np.all(np.abs(out[k] - omegas) <= q / window * (1 + 1e-9))
    # the first W-1 estimates use the frames there are (shorter windows)
    for k in range(1, window):
        assert np.all(np.abs(out[k] - omegas) <= q / k * (1 + 1e-9))
    unwrapped = np.floor(np.outer(t, omegas) * cpr / (2 * math.pi))
    exact_mean = (unwrapped[-1] - unwrapped[0]) * 2 * math.pi / (cpr * n * T)
    ones = out[window::window]      # non-overlapping windows tile the run
    assert np.allclose(ones.mean(axis=0), exact_mean, rtol=0, atol=1e-9)
    assert np.all(np.abs(exact_mean - omegas) <= q / n * (1 + 1e-9))


def test_count_speed_uses_the_time_stamps_across_lost_frames():
    """Frames 3..52 lost: the estimate after the gap is the mean over the 51
    periods between the frames there are (quantisation 2 pi / (cpr 51 T))."""
    cpr, T, w = 8192, 1e-3, 150.0
    est = CountSpeed([cpr], 1)
    for k in (0, 1, 2, 53):
        v = est.push(int(round(k * T * 1e9)), _counts(w, np.array([k * T]), cpr))
    assert abs(v[0] - w) <= 2 * math.pi / (cpr * 51 * T) * (1 + 1e-9)


def test_k_to_current_is_the_inverse_of_the_rigs_map():
    vr = pytest.importorskip("mrdrive_sim.virtual_rig")
    b = UdpBackend()
    b.k0, b.k1, b.i_max = np.array([0.02, 0.5]), np.array([10.0, 20.0]), np.array([2.0, 1.5])
    k = np.array([3.7, 12.0])
    i = b.currents_of(k)
    assert np.allclose(vr.k_of_current(i, b.i_max, b.k0, b.k1), k, rtol=1e-14)
    assert np.allclose(vr.current_of_k(k, b.i_max, b.k0, b.k1), i, rtol=1e-14)
    assert np.array_equal(b.currents_of([0.0, 1e3]), [0.0, 1.5])      # clipped


# ---------------------------------------------------------------------------
# the virtual rig's hardware models
# ---------------------------------------------------------------------------
def test_encoder_counts_and_index_pulse():
    vr = pytest.importorskip("mrdrive_sim.virtual_rig")
    lines = 2048
    cpr = 4 * lines
    idx = 0.3
    enc = vr.Encoders([lines], idx)
    latch0 = math.floor(idx * cpr / (2 * math.pi))
    theta = np.linspace(0.0, 3.5 * 2 * math.pi, 5000)       # marks 0..3 passed
    for th in theta:
        c = enc.update([th])
    assert c[0] == math.floor(theta[-1] * cpr / (2 * math.pi))
    assert enc.events[0] == 4 and enc.latch[0] == latch0 + 3 * cpr
    # backwards through the marks of revolutions 3, 2, 1: the last one latched
    for th in np.linspace(theta[-1], 2 * math.pi + idx - 0.1, 100):
        c = enc.update([th])
    assert enc.events[0] == 7 and enc.latch[0] == latch0 + cpr
    c = enc.update([-0.5])                    # through mark 0, below zero: wraps
    assert c[0] == (math.floor(-0.5 * cpr / (2 * math.pi)) & 0xFFFFFFFF) > 2**31
    assert enc.events[0] == 8 and enc.latch[0] == latch0


def test_torque_meter_step_response_and_noise():
    vr = pytest.importorskip("mrdrive_sim.virtual_rig")
    T, fc = 1e-3, 200.0
    m = vr.TorqueMeters(1, fc, 0.0, 0, T)
    y = [m.update([10.0])[0] for _ in range(20)]
    n = np.arange(1, 21)
    assert np.allclose(y, 10.0 * (1 - np.exp(-2 * math.pi * fc * T * n)), rtol=1e-12)
    a = vr.TorqueMeters(2, 1e6, 0.3, 7, T)
    b = vr.TorqueMeters(2, 1e6, 0.3, 7, T)
    ra = np.array([a.update([0.0, 0.0]) for _ in range(4000)])
    rb = np.array([b.update([0.0, 0.0]) for _ in range(4000)])
    assert np.array_equal(ra, rb)                             # seeded
    assert abs(ra.std() / 0.3 - 1) < 0.05                     # 1 sigma (8000 draws)


def test_loopback_only():
    assert pr.check_loopback("127.0.0.1") == "127.0.0.1"
    assert pr.check_loopback("localhost").startswith("127.")
    for host in ("10.0.0.1", "192.168.1.20", "0.0.0.0"):
        with pytest.raises(ValueError, match="not a loopback"):
            pr.check_loopback(host)
    with pytest.raises(DeviceError, match="not a loopback"):
        UdpBackend(host="10.1.2.3")


def test_device_side_is_ros_free():
    """Nothing under mrdrive_driver.device, nor the virtual rig, imports ROS."""
    files = sorted((ROOT / "src/mrdrive_driver/mrdrive_driver/device").rglob("*.py"))
    files.append(ROOT / "src/mrdrive_sim/mrdrive_sim/virtual_rig.py")
    offenders = []
    for f in files:
        src = ROOT / "src" / f.relative_to(ROOT / "src").parts[0]
        for name in _imports(f, _package_of(f, src)):
            if name.split(".")[0] in ROS_PACKAGES:
                offenders.append(f"{f.relative_to(ROOT)} imports {name}")
    assert not offenders, offenders
