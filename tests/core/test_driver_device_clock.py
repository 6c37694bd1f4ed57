"""The driver's loop next to a real device, which is the clock (no rclpy):
lost acquisitions are time passed, and a device slower than the wall clock
paces the driver (mrdrive_driver.device.loop; issue 20, items 3 and 4)."""
from __future__ import annotations

import numpy as np

from mrdrive_core.io.channels import Sample, Schema
from mrdrive_driver.device.backend import DeviceInfo
from mrdrive_driver.device.gate import CommandGate
from mrdrive_driver.device.loop import DeviceLoop

NAMES = ("d1", "d2")
K_MIN = np.array([0.02, 0.02])
K_MAX = np.array([10.0, 8.0])
PERIOD = 1e-3
SCHEMA = Schema(("motor", "tool"), NAMES, ())


class FakeClock:
    """A wall clock the test (and the device) moves [s]."""

    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class FifoDevice:
    """A real (not simulated) device: acquisition n stamped n periods; the
    acquisitions in ``lost`` never arrive; a read of an acquisition that is
    not due on the wall clock yet waits for it (moves the clock there)."""

    def __init__(self, clock: FakeClock, lost=(), wait=True):
        self.clock, self.lost, self.wait = clock, set(lost), wait
        self.next = 0
        self.t0 = None
        self.reads = 0

    def start(self):
        return DeviceInfo(rig_name="fifo", schema=SCHEMA, damper_names=NAMES, k_min=K_MIN,
                          k_max=K_MAX, period_s=PERIOD, simulated=False)

    def read(self):
        if self.t0 is None:
            self.t0 = self.clock.now
        while self.next in self.lost:
            self.next += 1
        due = self.t0 + self.next * PERIOD
        if self.wait and self.clock.now < due:
            self.clock.now = due        # the read blocks until it is acquired
        row = np.full(SCHEMA.n_columns, np.nan)
        row[0] = self.next * PERIOD
        self.next += 1
        self.reads += 1
        return Sample(SCHEMA, row)

    def write(self, k):
        pass

    def fail_safe(self):
        pass

    def stop(self):
        pass


def _loop(device, clock, **kw):
    info = device.start()
    gate = CommandGate(names=NAMES, k_min=K_MIN, k_max=K_MAX, period_s=PERIOD)
    states = []

    def publish(sample, step):
        states.append((step, round(float(sample.t) / PERIOD)))
        return int(round(sample.t * 1e9))

    loop = DeviceLoop(backend=device, info=info, gate=gate, lockstep=False,
                      publish=publish, resend=lambda: None, on_done=lambda: None,
                      log_info=lambda s: None, log_warn=lambda s: None,
                      log_statistics=lambda what, st: None, clock=clock, **kw)
    return loop, states


def test_lost_acquisitions_are_time_passed_not_reads_owed():
    """Acquisitions 3..52 lost: the state after the gap is step 53, and the
    driver does not read 50 acquisitions ahead of the device for them."""
    clock = FakeClock()
    device = FifoDevice(clock, lost=range(3, 53))
    loop, states = _loop(device, clock)
    loop.motor_on()
    loop.resume()
    for _ in range(100):
        clock.now += PERIOD
        loop.realtime_tick()
    # every published state is numbered by its device period, with the gap
    assert all(step == n for step, n in states)
    assert [n for _, n in states][:4] == [0, 1, 2, 53]
    assert loop.counts["overruns"] == 0
    # the device was never asked for an acquisition ahead of the wall clock
    # by more than one period (the driver read what was due, not 50 more)
    assert device.next * PERIOD <= clock.now - device.t0 + 2 * PERIOD


def test_a_device_behind_the_wall_clock_paces_the_driver():
    """The wall clock jumps ahead of the device (the device, not the driver,
    is late): the reads wait for it and the grid is laid anew, so no state
    is skipped and none counted late."""
    clock = FakeClock()
    device = FifoDevice(clock)
    loop, states = _loop(device, clock)
    loop.motor_on()
    loop.resume()
    for i in range(200):
        clock.now += PERIOD
        if i == 50:
            device.t0 += 30 * PERIOD    # the device stalls for 30 periods
        loop.realtime_tick()
    assert loop.counts["overruns"] == 0
    n = [n for _, n in states]
    assert n == list(range(len(n)))            # every acquisition published, in order


def test_a_driver_behind_the_device_still_catches_up_and_skips_the_oldest():
    """The driver stalls (the device kept acquiring, its FIFO holds them):
    the reads do not wait, so the stall shows as late and skipped states."""
    clock = FakeClock()
    device = FifoDevice(clock)
    loop, states = _loop(device, clock, catch_up_states=4)
    loop.motor_on()
    loop.resume()
    clock.now += 10.5 * PERIOD
    loop.realtime_tick()
    assert loop.counts["overruns"] == 6 and loop.counts["late_states"] == 3
    assert [n for _, n in states] == [0, 7, 8, 9, 10]


class FifoWithPending(FifoDevice):
    """A device with a FIFO that says what it holds: ``pending()`` = the
    acquisitions due on the wall clock and not read yet."""

    def pending(self):
        if self.t0 is None:
            return 0
        n, due = 0, self.next
        while self.t0 + due * PERIOD <= self.clock.now + 1e-12:
            if due not in self.lost:
                n += 1
            due += 1
        return n


def test_a_fifo_device_paces_the_driver_one_tick_reads_all_it_holds():
    """With pending(): each tick reads everything acquired, publishes the
    newest catch_up_states (the rest overruns), never reads ahead of the
    device, and follows the device's clock when the tick timer is late or
    early (no grid to drift)."""
    clock = FakeClock()
    device = FifoWithPending(clock, lost=range(100, 110))
    loop, states = _loop(device, clock, catch_up_states=4)
    loop.motor_on()
    loop.resume()
    for _ in range(50):                  # on time: one acquisition per tick
        clock.now += PERIOD
        loop.realtime_tick()
    assert [n for _, n in states] == list(range(51))
    assert loop.counts["overruns"] == loop.counts["late_states"] == 0
    clock.now += 10 * PERIOD             # the driver stalls: 10 acquired meanwhile
    loop.realtime_tick()
    assert [n for _, n in states][-4:] == [57, 58, 59, 60]
    assert loop.counts["overruns"] == 6 and loop.counts["late_states"] == 3
    for _ in range(60):                  # the timer fires twice per period: no reads ahead
        clock.now += PERIOD / 2
        loop.realtime_tick()
        assert device.next * PERIOD <= clock.now - device.t0 + PERIOD + 1e-12
    n = [n for _, n in states]
    assert 100 not in n and 110 in n and all(step == m for step, m in states)
    assert np.all(np.diff(n) > 0)


def test_a_fifo_device_run_ends_at_its_duration_mid_tick():
    clock = FakeClock()
    device = FifoWithPending(clock)
    loop, states = _loop(device, clock, duration_s=20 * PERIOD)
    loop.motor_on()
    loop.resume()
    clock.now += 30 * PERIOD
    loop.realtime_tick()
    assert loop.done and states[-1] == (20, 20)
