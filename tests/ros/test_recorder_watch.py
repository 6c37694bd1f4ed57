"""The recorder's data watch (issue 24): a recorder that sees publishers of
drive_state but receives none of its messages for ``resubscribe_after_s``
re-creates its subscriptions (counted), and says so at ERROR on
/diagnostics when that did not help after a second period
(docs/recording.md, "The data watch").

The receive path is broken in the test by replacing the callbacks of the
recorder's subscriptions with ones that deliver nothing: the publisher
stays matched and keeps publishing, as in the soak's starved recorder."""
from __future__ import annotations

from tests.ros.conftest import wait_for

AFTER_S = 1.0


def _nothing(_data) -> None:
    """A receive path that delivers nothing."""


def _graph_with_a_recorder(graph, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    from mrdrive_common import contract
    from mrdrive_common.contract import DIAGNOSTICS, DIAGNOSTICS_QOS
    from mrdrive_common.recorder_node import RecorderNode
    from mrdrive_msgs.msg import DriveState
    from tests.ros.test_shutdown import _state

    rec = graph.add(RecorderNode, output=str(tmp_path / "r.mcap"), topics=["drive_state"],
                    resubscribe_after_s=AFTER_S)
    probe = graph.probe()
    pub = probe.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    sent = [0]

    def publish():
        sent[0] += 1
        pub.publish(_state(sent[0]))

    probe.create_timer(0.02, publish)
    reports = []

    def on_diag(arr):
        reports.extend(st for st in arr.status if st.name == "recorder: recording")

    probe.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diag, DIAGNOSTICS_QOS)
    graph.start()
    wait_for(lambda: rec.counts.get("drive_state", 0) > 0, 60, "the first recorded state")
    return rec, reports


def _value(status, key):
    return next((kv.value for kv in status.values if kv.key == key), None)


def _break_receiving(rec) -> None:
    for sub in rec._subs:
        sub.callback = _nothing


def test_a_recorder_that_receives_nothing_resubscribes_and_records_again(graph, tmp_path):
    rec, reports = _graph_with_a_recorder(graph, tmp_path)
    assert rec.watch.total == 0
    _break_receiving(rec)      # the current subscriptions deliver nothing from now on
    held = rec.counts["drive_state"]
    wait_for(lambda: rec.watch.total >= 1, 60, "a re-subscription")
    wait_for(lambda: rec.counts["drive_state"] > held, 60, "states recorded again")
    assert not rec.watch.failed
    wait_for(lambda: any(int(_value(st, "resubscriptions") or 0) >= 1 for st in reports), 60,
             "the re-subscription counted on /diagnostics")


def test_when_resubscribing_does_not_help_the_recorder_reports_error(graph, tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    rec, reports = _graph_with_a_recorder(graph, tmp_path)
    working = rec._callback
    rec._callback = lambda topic: _nothing     # every new subscription delivers nothing too
    _break_receiving(rec)
    wait_for(lambda: any(st.level == DiagnosticStatus.ERROR and "re-subscribing" in st.message
                         for st in reports), 60, "ERROR on /diagnostics")
    assert rec.watch.failed and rec.watch.total >= 2
    held = rec.counts["drive_state"]
    rec._callback = working                    # the cause goes away: it keeps re-subscribing
    wait_for(lambda: rec.counts["drive_state"] > held, 60, "states recorded again")
    assert not rec.watch.failed
    n = len(reports)
    wait_for(lambda: len(reports) > n + 1, 60, "two more reports")
    assert reports[-1].level != DiagnosticStatus.ERROR, reports[-1]


def test_the_watch_resubscribes_only_with_publishers_and_errs_on_the_second_period():
    from mrdrive_common.recorder_node import DataWatch

    w = DataWatch(after_s=2.0)
    w.start(0.0)
    assert w.check(5.0, publishers=0) is None            # nobody publishes: nothing missed
    assert w.check(1.9, publishers=1) is None
    w.received(1.0)
    assert w.check(2.9, publishers=1) is None            # within after_s of the last message
    assert w.check(3.1, publishers=1) == "resubscribe" and w.total == 1
    assert w.check(4.0, publishers=1) is None            # a period from the re-subscription
    assert w.check(5.2, publishers=1) == "error" and w.failed
    assert abs(w.silent_s(5.2) - 4.2) < 1e-9
    assert w.check(7.3, publishers=1) == "resubscribe" and w.total == 3   # it keeps trying
    w.received(7.5)
    assert not w.failed and w.episode == 0
    assert DataWatch(after_s=0.0).check(100.0, publishers=3) is None      # off


def test_a_starved_recorder_is_error_whatever_else_holds():
    from diagnostic_msgs.msg import DiagnosticStatus as S

    from mrdrive_common.recorder_node import recorder_health

    ok = dict(state="active", failure=None, got=10, missed=0, free_bytes=10**10,
              low_bytes=10**8)
    assert recorder_health(**ok)[0] == S.OK
    level, message = recorder_health(**ok, starved=True, starved_s=12.5)
    assert level == S.ERROR and "12.5 s" in message
