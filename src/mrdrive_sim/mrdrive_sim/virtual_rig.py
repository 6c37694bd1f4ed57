"""The virtual rig: the simulated plant behind the I/O of a real rig's DAQ.

ROS-free (no rclpy; ``scripts/mrdrive virtual-rig`` starts it).  It runs
``mrdrive_core.plant.Plant`` in real time, one period (1 ms) at a time, and
talks the UDP protocol of ``mrdrive_driver.device.protocol`` (version 1,
docs/rig-protocol.md) on loopback, as a microcontroller or DAQ would:

* the instruments are the rig file's ``sensing`` section (docs/sensing.md:
  its encoders, lines, torque meters, their bandwidth, noise and seed; an
  ideal rig: ``SensingSpec``'s defaults, every measured cross-section an
  encoder); ``RigConfig``'s fields (``virtual-rig --lines`` etc.) override
  each of them explicitly;
* **encoders**: one quadrature counter per encoder cross-section of the
  rig and per damper ring; ``lines`` per revolution
  (x4 counts, ``protocol.QUADRATURE``), counter = floor(theta * 4 lines /
  2 pi) as a wrapping u32, theta the absolute angle since the rig started
  [rad]; an index pulse once per revolution at ``index_angle_rad`` latches
  the counter.  Shaft angles are exact (theta = C_sensor q, the line's
  output map); ring angles are the trapezoidal integral of the ring speeds
  over each period.
* **torque meters** built into the couplings (default ``coupling_1`` and
  ``coupling_2``): the coupling's torque k_c (theta_b - theta_a) + d_c
  (omega_b - omega_a) [N m] between its two hubs (``model.sensing.
  coupling_torque``) (the sign of the segment
  torques, G J dtheta/dx), through a first-order low-pass of
  ``torque_bandwidth_hz`` (exact discretisation for a torque held over the
  period) plus white Gaussian noise of ``torque_noise_nm`` [N m, 1 sigma]
  from a seeded generator.
* **coil currents**: the set-point I [A] per damper, clipped to [0,
  i_max].  A damper with ``model: viscous``: k = k_min + (k_max - k_min) I /
  i_max (the linear case of the driver's shared map,
  ``mrdrive_driver.device.actuator.CurrentMap``; k_min, k_max of the rig
  file's dampers), applied through the plant's actuator lag (``lag_s``); the
  read-back is the current of the k in effect, I = i_max (k_eff - k_min) /
  (k_max - k_min).  A damper with ``model: bingham``: the coil is the
  plant's current-driven drum (``model.actuator``: the set-point drives its
  current loop with the amplifier's voltage limit, the torque is the Bingham
  torque of the coil current), i_max is the drum's (its wall's saturation,
  not ``i_max_a``) and the read-back is the coil current.
* **hardware watchdog**: with no valid SETPOINT for ``watchdog_s`` (wall
  time) every coil current is set to 0 A (k_min) and MEASUREMENT says
  STATUS_WATCHDOG, until the next valid set-point.

The motor is switched on (plant time 0) at the first HELLO; from then on the
plant runs whether or not a host listens.  Loopback only: ``host`` must be a
loopback address.  Test hooks (a real DAQ's fault injection): SIGUSR1 drops
the next ``drop_burst`` MEASUREMENT frames (their sequence numbers are used
up, so the host sees a gap); SIGUSR2 sends one bad frame of each kind (CRC,
version, magic, length) before the next good one.

Units: SI (s, rad, rad/s, N m, N m s/rad, A); times on the wire in ns.
"""
from __future__ import annotations

import math
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from mrdrive_core.model.rig import Rig, load_rig, probe_rig
from mrdrive_core.model.sensing import (PROBE_OFFSET_M, TorqueMeters,  # noqa: F401 (public)
                                        SensingSpec, coupling_torque, encoder_count)
from mrdrive_core.plant.plant import Plant
from mrdrive_driver.device import protocol as pr
from mrdrive_driver.device.actuator import CurrentMap

#: default UDP port of the virtual rig
DEFAULT_PORT = 47800


@dataclass(frozen=True)
class RigConfig:
    """What the virtual rig is and how it behaves (SI units).

    rig, model : rig file (name or path) and plant model ("hybrid" | "fem").
    host, port : the UDP address it binds (loopback only; port 0: any free).
    period_s : acquisition period (one MEASUREMENT per period) [s].
    The instruments come from the rig file's ``sensing`` section
    (``model.sensing.SensingSpec``; an ideal rig's: its defaults, every
    measured cross-section an encoder); each of these, when not None,
    overrides it (``scripts/mrdrive virtual-rig --lines`` etc.):
    encoders : the cross-sections (rig sensors) with a shaft encoder
        (``sensing.encoders``; an ideal rig: every rig sensor).
    encoder_lines, ring_encoder_lines : lines per revolution of the shaft and
        ring encoders (counts per revolution = 4 x lines;
        ``sensing.encoder_lines`` both).
    index_angle_rad : angle of the index mark [rad] (same for every encoder).
    torque_meters : names of the coupling elements carrying a torque meter
        (``sensing.torque_meters``).
    torque_bandwidth_hz : first-order bandwidth of the torque meters [Hz]
        (``sensing.torque_bandwidth_hz``).
    torque_noise_nm : white noise of the torque meters [N m, 1 sigma]
        (``sensing.torque_noise_nm``).
    seed : seed of the noise (``sensing.seed``).
    i_max_a : largest coil current of every damper [A].
    watchdog_s : hardware watchdog time [s].
    max_lag_s : the loop, when behind real time by more than this, gives up
        catching up (counted as an overrun) [s].
    drop_burst : MEASUREMENT frames dropped per SIGUSR1.
    """

    rig: str = "nominal"
    model: str = "hybrid"
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    period_s: float = 1e-3
    encoders: tuple[str, ...] | None = None
    encoder_lines: int | None = None
    ring_encoder_lines: int | None = None
    index_angle_rad: float = 0.0
    torque_meters: tuple[str, ...] | None = None
    torque_bandwidth_hz: float | None = None
    torque_noise_nm: float | None = None
    seed: int | None = None

    def resolved(self, rig: Rig) -> "RigConfig":
        """This config with every instrument left None taken from ``rig``'s
        ``sensing`` section (``SensingSpec``; an ideal rig: the spec's
        defaults and an encoder at every rig sensor)."""
        spec = rig.sensing if isinstance(getattr(rig, "sensing", None), SensingSpec) \
            else SensingSpec()
        encoders = spec.encoders if spec.real else tuple(s.name for s in rig.sensors)

        def pick(v, default):
            return default if v is None else v

        return replace(
            self, encoders=tuple(pick(self.encoders, encoders)),
            encoder_lines=int(pick(self.encoder_lines, spec.encoder_lines)),
            ring_encoder_lines=int(pick(self.ring_encoder_lines, spec.encoder_lines)),
            torque_meters=tuple(pick(self.torque_meters, spec.torque_meters)),
            torque_bandwidth_hz=float(pick(self.torque_bandwidth_hz,
                                           spec.torque_bandwidth_hz)),
            torque_noise_nm=float(pick(self.torque_noise_nm, spec.torque_noise_nm)),
            seed=int(pick(self.seed, spec.seed)))
    i_max_a: float = 2.0
    watchdog_s: float = 0.05
    max_lag_s: float = 0.1
    drop_burst: int = 50


# ---------------------------------------------------------------------------
# the hardware models (pure, small)
# ---------------------------------------------------------------------------
class Encoders:
    """A bank of quadrature encoders with an index mark at ``index_angle_rad``.

    ``update(theta)`` [rad] returns the wrapped u32 counters; crossing an
    index mark (theta = index_angle + 2 pi m) latches that encoder's counter
    value there (``latch``) and counts an index event (``events``, u32).
    lines : (n,) lines per revolution.
    """

    def __init__(self, lines, index_angle_rad: float = 0.0):
        self.lines = np.asarray(lines, dtype=np.int64)
        self.index_angle_rad = float(index_angle_rad)
        self.cpr = pr.QUADRATURE * self.lines
        self._index_count = encoder_count(np.full(self.lines.shape, self.index_angle_rad),
                                          self.lines)
        self.latch = np.zeros(self.lines.shape, dtype=np.int64)
        self.events = np.zeros(self.lines.shape, dtype=np.int64)
        self._rev = self._revolution(np.zeros(self.lines.shape))

    def _revolution(self, theta):
        return np.floor((theta - self.index_angle_rad) / (2.0 * math.pi)).astype(np.int64)

    def update(self, theta_rad) -> np.ndarray:
        theta = np.asarray(theta_rad, dtype=float)
        rev = self._revolution(theta)
        crossed = rev != self._rev
        if crossed.any():
            m = np.maximum(rev, self._rev)          # the last boundary crossed
            self.latch = np.where(crossed, (self._index_count + m * self.cpr) & 0xFFFFFFFF,
                                  self.latch)
            self.events = (self.events + np.abs(rev - self._rev)) & 0xFFFFFFFF
            self._rev = rev
        return encoder_count(theta, self.lines) & 0xFFFFFFFF


def k_of_current(current_a, i_max_a, k_min, k_max) -> np.ndarray:
    """The damping coefficient [N m s/rad] of a coil current [A]: linear,
    k_min at 0 A, k_max at i_max (the current clipped to [0, i_max]); the
    shared map's linear case (``CurrentMap.k_of``)."""
    i = np.clip(np.asarray(current_a, dtype=float), 0.0, i_max_a)
    return CurrentMap(np.atleast_1d(k_min), np.atleast_1d(k_max), i_max_a).k_of(i).reshape(
        np.shape(i))


def current_of_k(k, i_max_a, k_min, k_max) -> np.ndarray:
    """The inverse of ``k_of_current`` [A] (not clipped: a k below k_min,
    e.g. the plant's k_eff at standstill, reads as a negative current;
    ``CurrentMap.linear_current``)."""
    k = np.asarray(k, dtype=float)
    return CurrentMap(np.atleast_1d(k_min), np.atleast_1d(k_max), i_max_a).linear_current(k)


def instrumented_rig(rig: Rig, couplings) -> tuple[Rig, list[tuple[str, str]]]:
    """The rig with two angle probes per torque-meter coupling and the probe
    names per coupling (``model.rig.probe_rig``)."""
    return probe_rig(rig, couplings)


# ---------------------------------------------------------------------------
# the rig
# ---------------------------------------------------------------------------
class VirtualRig:
    """The virtual rig: plant, hardware models and the UDP endpoint.

    ``serve(stop)`` runs the 1 kHz loop until the threading.Event ``stop``
    is set; ``address`` is the bound (host, port).  ``drop_frames(n)`` and
    ``send_bad_frames()`` are the test hooks (SIGUSR1/SIGUSR2 call them).
    """

    def __init__(self, config: RigConfig):
        host = pr.check_loopback(config.host)
        base = load_rig(config.rig)
        if not base.dampers:
            raise ValueError(f"rig {base.name!r} has no dampers")
        self.config = c = config.resolved(base)
        shaft = {s.name: s for s in base.sensors}
        for name in c.encoders:
            if name not in shaft:
                raise ValueError(f"encoders: rig {base.name!r} has no sensor {name!r} "
                                 f"(have: {', '.join(shaft)})")
        encoders = [shaft[n] for n in c.encoders]
        rig, self._probes = instrumented_rig(base, c.torque_meters)
        self.rig = base
        self.plant = Plant(rig, model=c.model)
        steps = math.ceil(c.period_s / self.plant.dt - 1e-9)
        self.plant.dt = c.period_s / steps
        self.plant.warm_up()
        sn = self.plant.schema.sensor_names
        self._shaft_rows = np.array([sn.index(s.name) for s in encoders], dtype=int)
        self._probe_a = np.array([sn.index(a) for a, _ in self._probes], dtype=int)
        self._probe_b = np.array([sn.index(b) for _, b in self._probes], dtype=int)
        cpl = [rig.element(n) for n in c.torque_meters]
        self._kc = np.array([e.stiffness_nm_rad for e in cpl])
        self._dc = np.array([e.damping_nms_rad for e in cpl])
        self.damper_names = tuple(d.name for d in base.dampers)
        self.k_min = np.array([d.k_min for d in base.dampers])
        self.k_max = np.array([d.k_max for d in base.dampers])
        nd = len(self.damper_names)
        self.map = CurrentMap.from_rig(base, i_max_a=c.i_max_a)
        self.i_max = self.map.i_max.copy()
        self._bingham = np.array([a is not None for a in self.map.actuators])
        # at rest: viscous k_eff at k_min; a bingham coil at 0 A
        self.plant.set_state(k_effective=np.where(self._bingham, 0.0, self.k_min))
        self.encoders = Encoders([c.encoder_lines] * len(self._shaft_rows)
                                 + [c.ring_encoder_lines] * nd, c.index_angle_rad)
        self.meters = TorqueMeters(len(cpl), c.torque_bandwidth_hz, c.torque_noise_nm,
                                   c.seed, c.period_s)
        self._ring_angle = np.zeros(nd)
        self._ring_speed = np.zeros(nd)
        self.info = pr.Info(
            rig_name=base.name, period_ns=int(round(c.period_s * 1e9)),
            watchdog_ns=int(round(c.watchdog_s * 1e9)),
            encoder_names=tuple(s.name for s in encoders) + self.damper_names,
            encoder_kinds=(pr.KIND_SHAFT,) * len(encoders) + (pr.KIND_RING,) * nd,
            encoder_lines=(c.encoder_lines,) * len(encoders)
            + (c.ring_encoder_lines,) * nd,
            torque_meter_names=tuple(c.torque_meters), damper_names=self.damper_names,
            i_max_a=tuple(self.i_max.tolist()), k_at_zero=tuple(self.k_min),
            k_at_max=tuple(self.k_max))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, c.port))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.rx = pr.LinkCounts()
        self.peer = None
        self.running = False
        self.periods = 0
        self.overruns = 0
        self._seq = 0
        self._setpoint = np.zeros(nd)
        self._setpoint_seq = 0
        self._setpoint_wall = None
        self._clipped = False
        self._overrun_flag = False
        self._drop = 0
        self._bad_pending = False
        self._lock = threading.Lock()

    # -- test hooks ------------------------------------------------------
    def drop_frames(self, n: int | None = None) -> None:
        """Drop the next ``n`` (default ``drop_burst``) MEASUREMENT frames."""
        with self._lock:
            self._drop += int(self.config.drop_burst if n is None else n)

    def send_bad_frames(self) -> None:
        """Send one bad frame of each kind before the next good one."""
        self._bad_pending = True

    # -- the link ----------------------------------------------------------
    def _send(self, msg) -> None:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        frame = pr.encode(msg, self._seq)
        if isinstance(msg, pr.Measurement):
            with self._lock:
                if self._drop > 0:
                    self._drop -= 1
                    return
            if self._bad_pending:
                self._bad_pending = False
                for bad in bad_frames(frame):
                    self._sendto(bad)
        self._sendto(frame)

    def _sendto(self, frame: bytes) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(frame, self.peer)
        except OSError:          # the host went away (ICMP port unreachable): keep running
            pass

    def _receive(self, now: float) -> None:
        while True:
            try:
                frame, addr = self.sock.recvfrom(pr.MAX_FRAME + 1)
            except BlockingIOError:
                return
            except OSError:      # ICMP error of an earlier send: not a frame
                continue
            msg = self.rx.receive(frame, session=pr.Hello)
            if isinstance(msg, pr.Hello):
                self.peer = addr
                self.running = True
                self._send(self.info)
            elif isinstance(msg, pr.Setpoint) and addr == self.peer:
                if len(msg.currents_a) != len(self.damper_names) or not all(
                        math.isfinite(i) for i in msg.currents_a):
                    self.rx.bad["payload"] += 1
                    continue
                i = np.asarray(msg.currents_a, dtype=float)
                self._clipped = bool(np.any((i < 0.0) | (i > self.i_max)))
                self._setpoint = np.clip(i, 0.0, self.i_max)
                self._setpoint_seq = self.rx.seq.last
                self._setpoint_wall = now
            elif msg is not None and not isinstance(msg, (pr.Hello, pr.Setpoint)):
                self.rx.bad["type"] += 1         # a rig->host frame sent to the rig

    # -- one period ----------------------------------------------------------
    def watchdog_tripped(self, now: float) -> bool:
        """No valid set-point for the watchdog time (or none yet)."""
        return (self._setpoint_wall is None
                or now - self._setpoint_wall > self.config.watchdog_s)

    def step(self, now: float) -> None:
        """One period: read the link, apply the currents, advance the plant,
        acquire and send a MEASUREMENT."""
        c, P = self.config, self.plant
        self._receive(now)
        tripped = self.watchdog_tripped(now)
        currents = np.zeros_like(self._setpoint) if tripped else self._setpoint
        if self.running:
            k = self.k_min + (self.k_max - self.k_min) * currents / self.i_max
            if self._bingham.any():    # the drums take the currents themselves
                P.advance(c.period_s, k, currents=currents)
            else:
                P.advance(c.period_s, k)
            self.periods += 1
        n, nd = P.n, P.nd
        y = P.state
        q, v = y[:n], y[n:2 * n]
        ring = y[2 * n:2 * n + nd]
        k_eff = y[2 * n + nd:2 * n + 2 * nd]
        self._ring_angle += 0.5 * (self._ring_speed + ring) * c.period_s
        self._ring_speed = ring
        Cs = P.params.Cs
        theta = Cs @ q
        counts = self.encoders.update(np.concatenate([theta[self._shaft_rows],
                                                      self._ring_angle]))
        omega = Cs @ v
        ia, ib = self._probe_a, self._probe_b
        torque = coupling_torque(self._kc, self._dc, theta[ia], theta[ib], omega[ia], omega[ib])
        status = ((pr.STATUS_WATCHDOG if tripped else 0)
                  | (pr.STATUS_RUNNING if self.running else 0)
                  | (pr.STATUS_CLIPPED if self._clipped and not tripped else 0)
                  | (pr.STATUS_OVERRUN if self._overrun_flag else 0))
        self._overrun_flag = False
        msg = pr.Measurement(
            time_ns=int(round(P.t * 1e9)), status=status, setpoint_seq=self._setpoint_seq,
            rx_bad=self.rx.n_bad, rx_lost=self.rx.seq.lost, overruns=self.overruns,
            counts=tuple(counts.tolist()), index_latch=tuple(self.encoders.latch.tolist()),
            index_events=tuple(self.encoders.events.tolist()),
            torques_nm=tuple(self.meters.update(torque).tolist()),
            currents_a=tuple(np.where(self._bingham, P.coil_currents,
                                      self.map.linear_current(k_eff)).tolist()))
        self._send(msg)

    def serve(self, stop: threading.Event) -> None:
        """Run in real time (one ``step`` per period of the monotonic clock)
        until ``stop`` is set; behind by more than ``max_lag_s`` it skips the
        missed periods (one overrun counted)."""
        period = self.config.period_s
        deadline = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            if now < deadline:
                time.sleep(deadline - now)
                now = time.monotonic()
            elif now - deadline > self.config.max_lag_s:
                self.overruns += 1
                self._overrun_flag = True
                deadline = now
            self.step(now)
            deadline += period

    def close(self) -> None:
        self.sock.close()

    def start_line(self) -> str:
        c = self.config
        return (f"virtual-rig: rig {self.rig.name} ({c.model}) on udp "
                f"{self.address[0]}:{self.address[1]}, protocol v{pr.VERSION}, period "
                f"{c.period_s * 1e3:g} ms, encoders {c.encoder_lines}/{c.ring_encoder_lines} "
                f"lines, torque meters {','.join(c.torque_meters)}, watchdog "
                f"{c.watchdog_s * 1e3:g} ms")


def bad_frames(frame: bytes) -> list[bytes]:
    """One bad copy of ``frame`` per kind: CRC, version, magic, length."""
    crc = bytearray(frame)
    crc[-1] ^= 0xFF
    version = bytearray(frame)
    version[4] = pr.VERSION + 1
    magic = bytearray(frame)
    magic[0:4] = b"XXXX"
    return [bytes(crc), bytes(version), bytes(magic), frame[:-5]]


def run(config: RigConfig, out=sys.stdout) -> int:
    """Build the rig, print its start line, serve until SIGINT/SIGTERM;
    SIGUSR1 / SIGUSR2 are the test hooks.  Returns the exit code (0)."""
    rig = VirtualRig(config)
    stop = threading.Event()
    handlers = {signal.SIGINT: lambda *_: stop.set(), signal.SIGTERM: lambda *_: stop.set(),
                signal.SIGUSR1: lambda *_: rig.drop_frames(),
                signal.SIGUSR2: lambda *_: rig.send_bad_frames()}
    old = {s: signal.signal(s, h) for s, h in handlers.items()}
    try:
        print(rig.start_line(), file=out, flush=True)
        rig.serve(stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        rig.close()
    print(f"virtual-rig: stopped after {rig.periods} periods ({rig.overruns} overruns, "
          f"{rig.rx.n_bad} bad and {rig.rx.seq.lost} lost host frames)", file=sys.stderr,
          flush=True)
    return 0


