"""Timed commands (control.timing): a command planned for later than it
arrives acts at its planned time, in the device's gate and in the batch
core alike; one arriving late acts at once; a newer plan supersedes."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.control.timing import (TIME_EPS_S, TimedApply, TimedCommands, TimedDevice,
                                         planned_delay)
from mrdrive_driver.device.gate import CommandGate

NAMES = ("d1", "d2")
K_MIN = np.array([0.02, 0.02])
K_MAX = np.array([10.0, 8.0])
T = 1e-3


def test_a_command_planned_for_later_waits_for_its_time_and_a_late_one_acts_at_once():
    tc = TimedCommands()
    assert not tc.offer("a", 0.004, now_t=0.001) and not tc.has_value
    for now in (0.001, 0.002, 0.003):
        assert not tc.advance(now) and not tc.has_value
    assert tc.advance(0.004) and tc.value == "a"
    assert tc.offer("b", 0.005, now_t=0.007) and tc.value == "b"   # late: at once
    assert tc.held == 1


def test_a_newer_plan_supersedes_the_held_ones_for_its_time_and_later_only():
    tc = TimedCommands()
    tc.offer("a", 0.004, now_t=0.0)
    tc.offer("b", 0.009, now_t=0.0)
    tc.offer("c", 0.006, now_t=0.001)       # supersedes b (0.009 >= 0.006), keeps a
    assert [v for _, v in tc.pending] == ["a", "c"]
    tc.offer("d", 0.001 + TIME_EPS_S / 2, now_t=0.001)   # its time within the tolerance
    assert tc.value == "d" and not tc.pending             # acts now; every later plan gone
    tc.advance(0.02)
    assert tc.value == "d"


def test_the_last_of_several_due_commands_takes_effect():
    tc = TimedCommands()
    tc.offer(1, 0.002, now_t=0.0)
    tc.offer(2, 0.003, now_t=0.0)
    assert tc.advance(0.010) and tc.value == 2 and not tc.pending


def _gate(**kw):
    said = []
    gate = CommandGate(names=NAMES, k_min=K_MIN, k_max=K_MAX, period_s=T,
                       max_planned_delay_s=0.010, warn=said.append, info=said.append, **kw)
    return gate, said


def _offer(gate, k, state_t, now_t, delay):
    return gate.offer(names=NAMES, k=list(k), mode="receding", state_t=state_t, now_t=now_t,
                      planned_delay_s=delay)


def test_the_gate_holds_a_timed_command_until_its_planned_time():
    gate, said = _gate(timed_commands=True)
    assert _offer(gate, (1.0, 1.0), 0.0, 0.0, 0.0).kind == "valid"
    assert gate.k_in_effect(0.0).tolist() == [1.0, 1.0]
    # planned for 0.001 + 0.003 = 0.004, arriving at 0.002
    assert _offer(gate, (2.0, 3.0), 0.001, 0.002, 0.003).kind == "valid"
    assert gate.counts["timed_holds"] == 1
    assert gate.k_in_effect(0.002).tolist() == [1.0, 1.0]
    assert gate.k_in_effect(0.003).tolist() == [1.0, 1.0]
    assert gate.k_in_effect(0.004).tolist() == [2.0, 3.0]
    # the same declaration arriving after its time acts at once
    assert _offer(gate, (4.0, 4.0), 0.005, 0.010, 0.003).kind == "valid"
    assert gate.k_in_effect(0.010).tolist() == [4.0, 4.0]
    assert gate.counts["timed_holds"] == 1


def test_without_timed_commands_a_planned_command_acts_on_arrival():
    gate, _ = _gate(timed_commands=False)
    _offer(gate, (2.0, 3.0), 0.001, 0.002, 0.003)
    assert gate.k_in_effect(0.002).tolist() == [2.0, 3.0]
    assert gate.counts["timed_holds"] == 0


def test_a_held_first_command_keeps_the_fail_safe_until_it_acts():
    """Before the first command acts the device is in its fail-safe (k_min),
    not in mode off (k = 0); it is released when that command acts, and the
    declaration counts only up to max_planned_delay_s."""
    gate, said = _gate(timed_commands=True)
    _offer(gate, (2.0, 2.0), 0.0, 0.0, 0.004)
    assert gate.failsafe and gate.k_in_effect(0.001).tolist() == K_MIN.tolist()
    assert gate.k_in_effect(0.004).tolist() == [2.0, 2.0] and not gate.failsafe
    assert not any("again" in s for s in said)
    _offer(gate, (3.0, 3.0), 0.005, 0.005, 1.0)      # 1 s declared: held 10 ms only
    assert gate.k_in_effect(0.0149).tolist() == [2.0, 2.0]
    assert gate.k_in_effect(0.015).tolist() == [3.0, 3.0]


def test_a_reset_drops_the_held_commands():
    gate, _ = _gate(timed_commands=True)
    _offer(gate, (2.0, 2.0), 0.0, 0.0, 0.004)
    gate.reset()
    assert gate.k_in_effect(0.010).tolist() == K_MIN.tolist()


class _Law:
    """A law declaring a planned delay, with a k per call."""

    def __init__(self, ks, delays):
        self.ks, self.delays, self.i = ks, delays, -1

    @property
    def planned_delay_s(self):
        return self.delays[self.i]

    def __call__(self, sample):
        self.i += 1
        return np.array(self.ks[self.i], float)


class _S:
    def __init__(self, t):
        self.t = t


@pytest.mark.parametrize("transport", [0, 1, 2, 5])
def test_the_batch_device_applies_what_the_gate_applies(transport):
    """TimedDevice (the batch core) against the gate behind the same
    transport delay of whole periods: the same k over every period."""
    rng = np.random.default_rng(transport)
    n = 60
    ks = rng.uniform(0.1, 5.0, size=(n, 2))
    delays = rng.choice([0.0, 0.002, 0.003, 0.004, 0.02], size=n)
    law = _Law(ks, delays)
    dev = TimedDevice(law, law, K_MIN, transport)
    gate, _ = _gate(timed_commands=True, max_command_age_periods=1e6)
    sent = []
    for i in range(n):
        t = i * T
        got = dev(_S(t))
        sent.append((t, ks[i], delays[i]))
        if i >= transport:
            st, k, d = sent[i - transport]
            _offer(gate, k, st, t, d)
        assert np.array_equal(got, gate.k_in_effect(t)), i


def test_planned_delay_reads_only_finite_non_negative_declarations():
    class L:
        planned_delay_s = float("nan")
    assert planned_delay(L()) == 0.0 and planned_delay(object()) == 0.0
    L.planned_delay_s = 0.003
    assert planned_delay(L()) == 0.003


def test_timed_apply_gives_k0_before_the_first_command_acts():
    a = TimedApply(K_MIN)
    a.offer(0.0, [1.0, 1.0], 0.002, 0.0)
    assert a.in_effect(0.001).tolist() == K_MIN.tolist()
    assert a.in_effect(0.002).tolist() == [1.0, 1.0]
    with pytest.raises(ValueError):
        TimedDevice(None, None, K_MIN, -1)
