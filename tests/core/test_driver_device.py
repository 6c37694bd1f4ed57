"""The device side of the rig driver without rclpy (mrdrive_driver.device):
the command gate, the lockstep and realtime pacers, and the loop composing
them with a backend (issue 20, items 1 and 4; issue 24, item 2)."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.io.channels import Sample, Schema
from mrdrive_driver.device.backend import (DeviceError, DeviceInfo, RigBackend, backend_class,
                                           check_info, make_backend)
from mrdrive_driver.device.gate import VALID_MODES, CommandGate
from mrdrive_driver.device.loop import DeviceLoop
from mrdrive_driver.device.pacer import LockstepPacer, RealtimePacer

NAMES = ("d1", "d2")
K_MIN = np.array([0.02, 0.02])
K_MAX = np.array([10.0, 8.0])
PERIOD = 1e-3


class FakeClock:
    """A wall clock the test moves [s]."""

    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _gate(**kw) -> tuple[CommandGate, list]:
    said = []
    gate = CommandGate(names=NAMES, k_min=K_MIN, k_max=K_MAX, period_s=PERIOD,
                       warn=said.append, info=said.append, **kw)
    return gate, said


def _offer(gate, k=(1.0, 2.0), mode="passive", names=NAMES, state_t=0.0, now_t=0.0):
    return gate.offer(names=names, k=list(k), mode=mode, state_t=state_t, now_t=now_t)


# -- the gate ------------------------------------------------------------------------
def test_fail_safe_until_the_first_valid_command():
    gate, _ = _gate()
    assert gate.failsafe and gate.k_in_effect(0.0).tolist() == K_MIN.tolist()
    assert _offer(gate).kind == "valid"
    assert not gate.failsafe and gate.k_in_effect(0.0).tolist() == [1.0, 2.0]


@pytest.mark.parametrize("mode", ["turbo", "", "OFF", "Passive", "semi_active"])
def test_a_mode_outside_the_message_constants_is_rejected_and_counted(mode):
    gate, said = _gate()
    verdict = _offer(gate, mode=mode)
    assert verdict.kind == "rejected" and "mode" in verdict.reason
    assert gate.counts["rejected"] == 1 and gate.counts["valid"] == 0
    assert gate.failsafe, "a rejected command must not release the fail-safe"
    assert gate.k_in_effect(0.0).tolist() == K_MIN.tolist()
    assert any("rejected DamperCommand" in s for s in said)


def test_the_valid_modes_are_the_controllers():
    from mrdrive_core.control.controllers import MODES

    assert set(VALID_MODES) == set(MODES)
    gate, _ = _gate()
    for mode in VALID_MODES:
        assert gate.why_invalid(NAMES, [1.0, 1.0], mode) is None, mode


@pytest.mark.parametrize("names,k,what", [
    (NAMES, [1.0], "wrong number"),
    (("d2", "d1"), [1.0, 1.0], "damper names"),
    (NAMES, [np.nan, 1.0], "non-finite"),
    (NAMES, [np.inf, 1.0], "non-finite"),
    (NAMES, [-1e-9, 1.0], "negative"),
    (NAMES, [10.0, 8.0001], "above"),
])
def test_invalid_commands_are_rejected_and_the_last_valid_kept(names, k, what):
    gate, said = _gate()
    _offer(gate, k=(3.0, 4.0))
    verdict = _offer(gate, k=k, names=names)
    assert verdict.kind == "rejected" and what in verdict.reason
    assert gate.k_in_effect(0.0).tolist() == [3.0, 4.0]
    assert gate.counts == {"valid": 1, "rejected": 1, "stale": 0, "failsafe_trips": 0,
                           "age_limit_widened": 0, "slow_holds": 0, "scaled_holds": 0,
                           "planned_delay_commands": 0, "planned_delay_capped": 0,
                           "timed_holds": 0}


def test_the_range_is_zero_to_k_max_and_below_k_min_is_applied_as_k_min():
    gate, _ = _gate()
    for ok in ([0.0, 0.0], [0.01, 0.01], [10.0, 8.0]):
        assert gate.why_invalid(NAMES, ok, "passive") is None, ok
    assert gate.why_invalid((), [1.0, 1.0], "passive") is None     # names may be empty
    _offer(gate, k=(0.01, 8.0))
    assert gate.k_in_effect(0.0).tolist() == [0.02, 8.0]


def test_mode_off_is_k_zero_exactly_whatever_k_says():
    gate, _ = _gate()
    _offer(gate, k=(5.0, 5.0), mode="off")
    assert gate.k_cmd is None and gate.k_in_effect(0.0).tolist() == [0.0, 0.0]


def test_a_stale_command_is_ignored_and_counted_once_logged():
    gate, said = _gate(max_command_age_periods=5.0)
    _offer(gate, k=(1.0, 1.0), state_t=0.0, now_t=0.0)
    # answering a state 5 periods old: still fresh; 6 periods: stale
    assert _offer(gate, k=(2.0, 2.0), state_t=0.010, now_t=0.015).kind == "valid"
    for _ in range(3):
        assert _offer(gate, k=(3.0, 3.0), state_t=0.010, now_t=0.016).kind == "stale"
    assert gate.counts["stale"] == 3 and gate.k_in_effect(0.016).tolist() == [2.0, 2.0]
    assert sum("stale" in s for s in said) == 1


def test_a_late_loop_widens_the_age_limit_within_its_bound_and_it_narrows_back():
    """Graceful degradation: commands 8 periods old (a slow loop) are applied
    once the limit widens (counted, logged once, ``degraded``); one older than
    the bound stays stale; fresh commands for a window narrow the limit back
    to the base."""
    gate, said = _gate(max_command_age_periods=5.0, widen_age_to_periods=20.0)
    _offer(gate, state_t=0.0, now_t=0.0)
    assert not gate.degraded and gate.age_limit == 5.0
    t = 0.010
    for i in range(10):   # every command answers a state 8 periods old
        assert _offer(gate, state_t=t - 8 * PERIOD, now_t=t).kind == "valid"
        t += PERIOD
    assert gate.degraded and 8.0 <= gate.age_limit <= 20.0
    assert gate.age_limit >= 2 * 5.0          # at least doubled at the first late one
    assert gate.counts["age_limit_widened"] == 1 and gate.counts["stale"] == 0
    assert sum("widened" in s for s in said) == 1
    # older than the bound: a backlog, not a slow loop
    assert _offer(gate, state_t=t - 21 * PERIOD, now_t=t).kind == "stale"
    assert gate.age_limit <= 20.0 and gate.counts["stale"] == 1
    # fresh again for more than a window of device time: back to the base
    end = t + 2.5
    while t < end:
        assert _offer(gate, state_t=t, now_t=t).kind == "valid"
        t += 10 * PERIOD
    assert not gate.degraded and gate.age_limit == 5.0
    assert gate.age_limit_max >= 10.0       # the widest used is kept for the run's report


def test_a_declared_planned_delay_widens_that_commands_age_limit_and_no_further():
    """A law that plans its k for 5 ms after the state it answers
    (``planned_delay_s``): with the base limit of 5 periods, a command 10
    periods old is applied, one 11 periods old is stale; without the
    declaration the 10-period one is stale; the limit in effect itself is not
    widened (the next undeclared command is judged by the base)."""
    gate, said = _gate(max_command_age_periods=5.0, max_planned_delay_s=0.010)
    _offer(gate, state_t=0.0, now_t=0.0)

    def offer(age, delay):
        now = 1.0
        return gate.offer(names=NAMES, k=[2.0, 2.0], mode="receding",
                          state_t=now - age * PERIOD, now_t=now, planned_delay_s=delay)

    assert offer(10, 0.005).kind == "valid"
    assert offer(11, 0.005).kind == "stale"
    assert offer(10, 0.0).kind == "stale"
    assert offer(6, 0.0).kind == "stale" and gate.age_limit == 5.0
    assert gate.counts["planned_delay_commands"] == 2 and gate.counts["planned_delay_capped"] == 0
    assert not gate.degraded


def test_a_planned_delay_counts_only_up_to_the_devices_bound():
    """A declaration past ``max_planned_delay_s`` is capped (counted, logged
    once): a really stale command stays stale whatever it declares; with the
    bound 0 no declaration counts."""
    gate, said = _gate(max_command_age_periods=5.0, max_planned_delay_s=0.010)
    _offer(gate, state_t=0.0, now_t=0.0)
    for _ in range(2):   # 1 s declared, 16 periods old: 5 + 10 counted, stale
        assert gate.offer(names=NAMES, k=[2.0, 2.0], mode="receding", state_t=1.0 - 0.016,
                          now_t=1.0, planned_delay_s=1.0).kind == "stale"
    assert gate.offer(names=NAMES, k=[2.0, 2.0], mode="receding", state_t=1.0 - 0.015,
                      now_t=1.0, planned_delay_s=1.0).kind == "valid"
    assert gate.counts["planned_delay_capped"] == 3
    assert sum("more than max_planned_delay_s" in s for s in said) == 1
    off, _ = _gate(max_command_age_periods=5.0)   # the bound 0: declarations ignored
    _offer(off, state_t=0.0, now_t=0.0)
    assert off.offer(names=NAMES, k=[2.0, 2.0], mode="receding", state_t=1.0 - 0.006,
                     now_t=1.0, planned_delay_s=0.005).kind == "stale"


@pytest.mark.parametrize("delay", [-1e-3, float("nan"), float("inf")])
def test_a_planned_delay_that_is_not_a_delay_makes_the_command_invalid(delay):
    gate, said = _gate(max_planned_delay_s=0.010)
    _offer(gate, k=(1.0, 1.0), state_t=0.0, now_t=0.0)
    v = gate.offer(names=NAMES, k=[2.0, 2.0], mode="receding", state_t=0.001, now_t=0.001,
                   planned_delay_s=delay)
    assert v.kind == "rejected" and "planned_delay_s" in v.reason
    assert gate.k_in_effect(0.001).tolist() == [1.0, 1.0]


def test_widening_is_bounded_and_off_when_the_bound_is_the_base():
    gate, _ = _gate(max_command_age_periods=5.0, widen_age_to_periods=12.0)
    for age in (6.0, 11.0, 12.0):
        assert _offer(gate, state_t=1.0 - age * PERIOD, now_t=1.0).kind == "valid"
    assert gate.age_limit == 12.0 and gate.age_limit_max == 12.0
    fixed, _ = _gate(max_command_age_periods=5.0, widen_age_to_periods=5.0)
    assert _offer(fixed, state_t=1.0 - 6 * PERIOD, now_t=1.0).kind == "stale"
    assert not fixed.degraded and fixed.counts["age_limit_widened"] == 0


def test_no_valid_command_for_the_timeout_trips_the_fail_safe_and_the_next_releases_it():
    gate, said = _gate(command_timeout_s=0.05)
    _offer(gate, k=(1.0, 1.0), state_t=0.1, now_t=0.1)
    assert gate.k_in_effect(0.15).tolist() == [1.0, 1.0]    # exactly the timeout: not yet
    assert gate.k_in_effect(0.151).tolist() == K_MIN.tolist()
    assert gate.failsafe and gate.counts["failsafe_trips"] == 1
    gate.k_in_effect(0.3)
    assert gate.counts["failsafe_trips"] == 1               # one trip, not one per period
    _offer(gate, k=(2.0, 2.0), state_t=0.3, now_t=0.3)
    assert not gate.failsafe and gate.k_in_effect(0.3).tolist() == [2.0, 2.0]
    assert any("fail-safe released" in s for s in said)


def _late_controller(gate, *, until_t, lag_s=0.03, every_s=0.01):
    """A controller that is alive but late: from t = 0.1 s on, one command
    every ``every_s`` answering the state ``lag_s`` before (stale beyond the
    fixed age limit of 5 periods), until ``until_t``; the gate's k in effect
    read every period.  Returns the device time of the trip (None: none)."""
    _offer(gate, k=(1.0, 1.0), state_t=0.1, now_t=0.1)
    t, next_cmd, steps = 0.1, 0.1 + every_s, round((until_t - 0.1) / PERIOD)
    for i in range(1, steps + 1):
        t = 0.1 + i * PERIOD
        if t >= next_cmd - 1e-12:
            assert _offer(gate, k=(3.0, 3.0), state_t=t - lag_s, now_t=t).kind == "stale"
            next_cmd += every_s
        if gate.k_in_effect(t).tolist() == K_MIN.tolist():
            return t
    return None


def test_a_late_controller_holds_the_last_k_until_the_slow_timeout_then_trips():
    gate, said = _gate(command_timeout_s=0.05, slow_command_timeout_s=0.5)
    trip = _late_controller(gate, until_t=1.0)
    # held past command_timeout_s while stale commands kept coming, tripped after the
    # slow time-out: 0.5 s without a valid command (within one period)
    assert 0.1 + 0.5 - 1e-9 <= trip <= 0.1 + 0.5 + PERIOD + 1e-9
    assert gate.counts["slow_holds"] == 1 and gate.counts["failsafe_trips"] == 1
    assert gate.counts["valid"] == 1, "a stale command is never applied"
    assert any("late, not silent" in s for s in said)
    assert any("slow_command_timeout_s" in s and "fail-safe" in s for s in said)


def test_a_late_controller_is_reported_degraded_while_held():
    gate, _ = _gate(command_timeout_s=0.05, slow_command_timeout_s=0.5)
    assert _late_controller(gate, until_t=0.3) is None
    assert gate.holding and gate.degraded and not gate.failsafe
    assert gate.k_in_effect(0.3).tolist() == [1.0, 1.0], "the last valid k is held"
    _offer(gate, k=(2.0, 2.0), state_t=0.3, now_t=0.3)
    assert not gate.holding and not gate.degraded


def test_a_silent_controller_trips_after_the_command_timeout_whatever_the_slow_timeout():
    gate, said = _gate(command_timeout_s=0.05, slow_command_timeout_s=0.5)
    _offer(gate, k=(1.0, 1.0), state_t=0.1, now_t=0.1)
    _offer(gate, k=(1.0, 1.0), state_t=0.1, now_t=0.13)   # one stale command, then nothing
    assert gate.k_in_effect(0.18).tolist() == [1.0, 1.0]  # 50 ms after the last one heard
    assert gate.k_in_effect(0.181).tolist() == K_MIN.tolist()
    assert gate.counts["failsafe_trips"] == 1
    assert any("no command at all" in s for s in said)


def test_without_a_slow_timeout_a_late_controller_trips_at_the_command_timeout():
    gate, _ = _gate(command_timeout_s=0.05)                    # default 0: off
    trip = _late_controller(gate, until_t=1.0)
    assert 0.1 + 0.05 - 1e-9 <= trip <= 0.1 + 0.05 + PERIOD + 1e-9
    assert gate.counts["slow_holds"] == 0


def _controller_then_silence(gate, *, every: int, until_t: float = 0.3,
                             end_t: float = 2.0):
    """Fresh valid commands answering every ``every``-th state from t = 0.1
    s to ``until_t``, then nothing; the k in effect read every period.
    Returns the device time of the trip (None: none before ``end_t``)."""
    for i in range(round((end_t - 0.1) / PERIOD) + 1):
        t = 0.1 + i * PERIOD
        if t <= until_t + 1e-12 and i % every == 0:
            assert _offer(gate, k=(1.0, 1.0), state_t=t, now_t=t).kind == "valid"
        if gate.k_in_effect(t).tolist() == K_MIN.tolist():
            return t
    return None


def test_a_lowered_command_rate_scales_the_silence_timeout_bounded_by_the_slow_one():
    """One command per 10 periods: 50 ms are five commands, not 50; the
    silence time-out scales to 10 x 50 ms, capped at slow_command_timeout_s
    (0.3 s here): a silence of 60 ms is held (counted, degraded), a silent
    controller still trips, after the scaled limit (within one period)."""
    gate, said = _gate(command_timeout_s=0.05, slow_command_timeout_s=0.3,
                       scale_command_timeout=True)
    trip = _controller_then_silence(gate, every=10)
    last = 0.1 + 20 * 10 * PERIOD                     # the last command answered t = 0.3 s
    assert gate.command_interval_periods == pytest.approx(10.0)
    assert gate.silence_timeout_s == pytest.approx(0.3)
    assert last + 0.3 - 1e-9 <= trip <= last + 0.3 + PERIOD + 1e-9
    assert gate.counts["scaled_holds"] == 1 and gate.counts["failsafe_trips"] == 1
    assert any("scaled" in s for s in said) and any("no command at all" in s for s in said)


def test_the_scaled_silence_timeout_is_the_command_timeout_at_the_full_rate():
    for kw in ({"scale_command_timeout": True},
               {"scale_command_timeout": False}):
        gate, _ = _gate(command_timeout_s=0.05, slow_command_timeout_s=0.5, **kw)
        trip = _controller_then_silence(gate, every=1)
        assert 0.3 + 0.05 - 1e-9 <= trip <= 0.3 + 0.05 + PERIOD + 1e-9, kw
        assert gate.counts["scaled_holds"] == 0
    gate, _ = _gate(command_timeout_s=0.05, slow_command_timeout_s=0.5)   # off: not scaled
    assert _controller_then_silence(gate, every=10) <= 0.3 + 0.05 + PERIOD + 1e-9
    gate, _ = _gate(command_timeout_s=0.05, scale_command_timeout=True)   # no slow bound
    assert _controller_then_silence(gate, every=10) <= 0.3 + 0.05 + PERIOD + 1e-9


def test_a_scaled_silence_timeout_is_degraded_and_says_so():
    gate, _ = _gate(command_timeout_s=0.05, slow_command_timeout_s=0.5,
                    scale_command_timeout=True)
    assert not gate.degraded
    assert _controller_then_silence(gate, every=10, end_t=0.3) is None
    assert gate.degraded and not gate.failsafe


def test_a_stall_of_the_device_itself_is_excused():
    gate, _ = _gate(command_timeout_s=0.05)
    _offer(gate, now_t=0.0)
    gate.excuse(0.1)
    assert gate.k_in_effect(0.12).tolist() == [1.0, 2.0]


def test_a_rejection_is_logged_once_per_cause():
    gate, said = _gate()
    for _ in range(5):
        _offer(gate, k=(np.nan, 1.0))
        _offer(gate, mode="turbo")
    assert gate.counts["rejected"] == 10
    assert sum("rejected" in s for s in said) == 2


# -- the pacers ------------------------------------------------------------------------
def test_lockstep_waits_for_the_answer_to_every_nth_state():
    clock = FakeClock()
    pacer = LockstepPacer(command_every=3, clock=clock)
    pacer.published(0, 0)
    assert pacer.pending_ns == 0 and pacer.answers(0) and not pacer.answers(5)
    pacer.published(1, 1_000_000)
    assert pacer.pending_ns is None and not pacer.answers(1_000_000)
    pacer.published(3, 3_000_000)
    assert pacer.answers(3_000_000)


def test_lockstep_resends_once_then_gives_up_after_the_timeout():
    clock = FakeClock()
    pacer = LockstepPacer(timeout_s=2.0, resend_s=1.0, clock=clock)
    pacer.published(0, 0)
    clock.now += 0.5
    assert pacer.watch()[:2] == (False, False)
    clock.now += 0.6
    assert pacer.watch()[:2] == (True, False)
    assert pacer.watch()[:2] == (False, False)               # once per state
    clock.now += 1.0
    assert pacer.watch()[:2] == (False, True)


def test_a_lockstep_pause_is_no_timeout():
    clock = FakeClock()
    pacer = LockstepPacer(timeout_s=2.0, resend_s=1.0, clock=clock)
    pacer.published(0, 0)
    clock.now += 30.0      # held (deactivated)
    pacer.resume()
    assert pacer.watch()[:2] == (False, False)


def test_realtime_keeps_the_period_and_splits_a_stall_into_late_and_skipped_states():
    clock = FakeClock()
    pacer = RealtimePacer(period_s=PERIOD, catch_up_states=5, clock=clock)
    pacer.start(0)
    assert pacer.tick(0) is None                             # nothing due yet
    clock.now += 1.2 * PERIOD
    tick = pacer.tick(0)
    assert (tick.due, tick.skip, tick.publish) == (1, 0, 1)
    assert tick.late == pytest.approx(0.2 * PERIOD)
    clock.now += 12 * PERIOD                                 # a stall of 12 periods
    tick = pacer.tick(1)
    assert (tick.due, tick.skip, tick.publish) == (12, 7, 5)
    tick = pacer.tick(13, steps_left=3)                      # the run ends in 3 states
    assert tick is None or tick.due <= 3


def test_realtime_resumes_from_the_held_step():
    clock = FakeClock()
    pacer = RealtimePacer(period_s=PERIOD, clock=clock)
    clock.now += 50.0
    pacer.start(40)           # resume at step 40: nothing of the pause is due
    assert pacer.tick(40) is None
    clock.now += 1.01 * PERIOD
    assert pacer.tick(40).due == 1


# -- a backend and the loop --------------------------------------------------------------
SCHEMA = Schema(("motor", "tool"), NAMES, ())


class ToyBackend:
    """A device for the tests: speed = the sum of the k applied so far."""

    def __init__(self, fail_at: int | None = None):
        self.fail_at = fail_at
        self.written, self.n, self.stopped, self.off = [], 0, 0, 0

    def start(self):
        return DeviceInfo(rig_name="toy", schema=SCHEMA, damper_names=NAMES, k_min=K_MIN,
                          k_max=K_MAX, period_s=PERIOD, simulated=True)

    def read(self):
        if self.fail_at is not None and self.n >= self.fail_at:
            raise DeviceError("link lost")
        row = np.full(SCHEMA.n_columns, np.nan)
        row[0] = self.n * PERIOD
        row[SCHEMA.columns("sensor_speeds")] = sum(float(k.sum()) for k in self.written)
        self.n += 1
        return Sample(SCHEMA, row)

    def write(self, k):
        self.written.append(np.array(k))

    def fail_safe(self):
        self.off += 1

    def stop(self):
        self.stopped += 1


def _loop(backend, lockstep=True, clock=None, **kw):
    info = backend.start()
    gate = CommandGate(names=NAMES, k_min=K_MIN, k_max=K_MAX, period_s=PERIOD)
    out = {"states": [], "resent": 0, "done": 0, "stats": []}

    def publish(sample, step):
        out["states"].append((step, sample.t))
        return int(round(sample.t * 1e9))

    loop = DeviceLoop(backend=backend, info=info, gate=gate, lockstep=lockstep,
                      publish=publish, resend=lambda: out.__setitem__("resent", out["resent"] + 1),
                      on_done=lambda: out.__setitem__("done", out["done"] + 1),
                      log_info=lambda s: None, log_warn=lambda s: None,
                      log_statistics=lambda what, st: out["stats"].append(what),
                      clock=clock or FakeClock(), **kw)
    return loop, out


def test_the_toy_backend_meets_the_protocol():
    assert isinstance(ToyBackend(), RigBackend)
    check_info(ToyBackend().start())


def test_lockstep_loop_advances_on_each_answer_and_stops_at_the_duration():
    backend = ToyBackend()
    loop, out = _loop(backend, duration_s=3 * PERIOD)
    loop.motor_on()
    assert out["states"] == [(0, 0.0)]
    for i in range(3):
        loop.on_command(names=NAMES, k=[1.0, 1.0], mode="passive",
                        state_ns=int(round(i * PERIOD * 1e9)), active=True)
    assert [s for s, _ in out["states"]] == [0, 1, 2, 3]
    assert loop.done and out["done"] == 1 and out["stats"] == ["plant (duration reached)"]
    # before each read the k in effect: fail-safe? no: the answer came first
    assert [k.tolist() for k in backend.written] == [[1.0, 1.0]] * 3
    assert loop.statistics()["latency_n"] == 3


def test_lockstep_loop_ignores_commands_while_inactive_and_a_wrong_stamp():
    loop, out = _loop(ToyBackend())
    loop.motor_on()
    loop.on_command(names=NAMES, k=[1.0, 1.0], mode="passive", state_ns=0, active=False)
    loop.on_command(names=NAMES, k=[1.0, 1.0], mode="passive", state_ns=7, active=True)
    assert loop.counts["ignored_inactive"] == 1 and len(out["states"]) == 1


def test_lockstep_watchdog_resends_then_advances_with_the_fail_safe_k():
    clock = FakeClock()
    backend = ToyBackend()
    loop, out = _loop(backend, clock=clock, lockstep_timeout_s=2.0, lockstep_resend_s=1.0)
    loop.motor_on()
    clock.now += 1.5
    loop.watchdog()
    assert out["resent"] == 1 and loop.counts["resends"] == 1
    clock.now += 1.0
    loop.watchdog()
    assert loop.counts["lockstep_timeouts"] == 1 and len(out["states"]) == 2
    assert backend.written[0].tolist() == K_MIN.tolist()


def test_realtime_loop_publishes_late_states_and_skips_the_oldest():
    clock = FakeClock()
    backend = ToyBackend()
    loop, out = _loop(backend, lockstep=False, clock=clock, catch_up_states=4)
    loop.motor_on()
    loop.resume()
    clock.now += 10.5 * PERIOD
    loop.realtime_tick()
    assert loop.counts["overruns"] == 6 and loop.counts["late_states"] == 3
    assert [s for s, _ in out["states"]] == [0, 7, 8, 9, 10]
    assert backend.n == 11                     # every period read, the skipped ones too
    assert loop.statistics()["skipped_fraction"] == pytest.approx(6 / 11)


class SlowBackend(ToyBackend):
    """A simulated device slower than its period: each read costs ``cost``
    periods of the (fake) wall clock."""

    def __init__(self, clock, cost: float):
        super().__init__()
        self.clock, self.cost = clock, cost

    def read(self):
        self.clock.now += self.cost * PERIOD
        return super().read()


def test_a_device_slower_than_its_period_cannot_spiral_the_catch_up_is_capped():
    """Each read costs 3 periods: without a cap each tick would find three
    times the periods of the last one due and read them all (a tick of
    3**n periods).  With ``tick_budget_s`` a tick stops reading once the
    budget is spent, publishes at least one state, and drops the periods
    still due (not read, counted skipped and dropped), so no tick lasts
    longer than the budget plus two reads (the one that crossed it and the
    state always published), and every due period is either
    published or counted skipped."""
    clock = FakeClock()
    backend = SlowBackend(clock, cost=3.0)
    budget = 20 * PERIOD
    loop, out = _loop(backend, lockstep=False, clock=clock, catch_up_states=4,
                      tick_budget_s=budget)
    loop.motor_on()
    loop.resume()
    for _ in range(200):
        clock.now += PERIOD
        before, reads = clock.now, backend.n
        loop.realtime_tick()
        assert clock.now - before <= budget + 2 * 3.0 * PERIOD + 1e-12
        assert backend.n - reads >= 1       # every tick that found a period due publishes
    c = loop.counts
    assert c["dropped_periods"] > 0 and c["budget_ticks"] > 0
    # the reads are the device's periods: published or skipped after a read
    assert backend.n == 1 + c["published"] - 1 + (c["overruns"] - c["dropped_periods"])
    assert loop.step == backend.n - 1 and loop.statistics()["degraded"]
    # device time is behind the wall clock by at least the dropped periods
    assert loop.t <= (clock.now - 100.0) - c["dropped_periods"] * PERIOD + 1e-9
    stamps = [t for _, t in out["states"]]
    assert stamps == sorted(set(stamps))    # in order, none twice
    level, message, values = loop.health(active=True)
    assert level != "ok" and "dropped" in message   # (error: no command came, fail-safe)
    assert values["dropped periods (catch-up budget) total"] == c["dropped_periods"]


def test_within_the_budget_a_stall_is_caught_up_as_before():
    """A device as fast as its period: a stall of 10.5 periods is read whole
    (the budget is not reached), nothing dropped."""
    clock = FakeClock()
    loop, out = _loop(ToyBackend(), lockstep=False, clock=clock, catch_up_states=4,
                      tick_budget_s=1.0)
    loop.motor_on()
    loop.resume()
    clock.now += 10.5 * PERIOD
    loop.realtime_tick()
    assert loop.counts["dropped_periods"] == 0 and loop.counts["overruns"] == 6
    assert [s for s, _ in out["states"]] == [0, 7, 8, 9, 10]


def test_a_device_error_reaches_the_caller():
    loop, _ = _loop(ToyBackend(fail_at=1))
    loop.motor_on()
    with pytest.raises(DeviceError, match="link lost"):
        loop.on_command(names=NAMES, k=[1.0, 1.0], mode="passive", state_ns=0, active=True)


def test_health_reports_the_fail_safe_and_the_rejections():
    """Stuck in fail-safe (no valid command over a whole period) is an error;
    a valid command in the period makes it ok again (issue 24: health that
    tells the truth)."""
    loop, _ = _loop(ToyBackend())
    loop.motor_on()
    loop.on_command(names=NAMES, k=[1.0, 1.0], mode="turbo", state_ns=0, active=True)
    level, message, values = loop.health(active=True)
    assert values["rejected commands (invalid) total"] == 1
    assert values["fail-safe active"] is True
    assert level == "error" and "fail-safe" in message
    loop.on_command(names=NAMES, k=[1.0, 1.0], mode="passive", state_ns=0, active=True)
    level, message, values = loop.health(active=True)
    assert values["fail-safe active"] is False and level == "ok", message


def test_health_of_a_deactivated_loop_is_not_ok():
    loop, _ = _loop(ToyBackend())
    assert loop.health(active=False)[0] == "warn"          # configured, never started
    loop.motor_on()
    loop.on_command(names=NAMES, k=[1.0, 1.0], mode="passive", state_ns=0, active=True)
    level, message, _ = loop.health(active=False)           # held by a deactivate
    assert level == "warn" and "inactive" in message


# -- resolving a backend -------------------------------------------------------------
def test_backend_specs_resolve_or_say_why():
    assert backend_class("tests.core.test_driver_device:ToyBackend") is ToyBackend
    for bad, why in (("nonsense", "expected"), ("no_such_pkg.mod:Cls", "cannot import"),
                     ("tests.core.test_driver_device:Nope", "has no")):
        with pytest.raises(ValueError, match=why):
            backend_class(bad)
    with pytest.raises(ValueError, match="unexpected keyword"):
        make_backend("tests.core.test_driver_device:ToyBackend", {"port": 1})


def test_inconsistent_device_info_is_a_device_error():
    good = ToyBackend().start()
    for change in ({"k_min": np.array([1.0])}, {"period_s": 0.0}, {"rig_name": ""},
                   {"damper_names": ("a", "b")}, {"k_min": np.array([20.0, 20.0])}):
        with pytest.raises(DeviceError):
            check_info(DeviceInfo(**{**good.__dict__, **change}))
