"""How much of its run a recording holds (io.coverage): truncated and short files."""
from __future__ import annotations

import pytest
from mcap_ros2._dynamic import generate_dynamic

from mrdrive_core.io import coverage as cv
from mrdrive_core.io import mcaplog
from mrdrive_core.io.runlog import read_run
from tests.core.recordings import DRIVE_STATE, write_states


def test_whole_run_has_no_warning(tmp_path):
    f = write_states(tmp_path / "whole.mcap", 501, declared_s=0.5, resend_every=7)
    c = cv.coverage(f)
    assert c.complete and c.n_states == 501 and c.expected_states == 501
    assert c.held_s == pytest.approx(0.5) and not c.short and c.warning() is None
    assert c.n_messages == 501 + len(range(7, 501, 7))   # resends counted once as states


def test_a_resent_first_state_is_one_state_and_one_row(tmp_path):
    """The state at t = 0 published twice (the plant's lockstep resend of its
    first state, stamp 0) is one state of the coverage and one row of the
    run, as a resend at any later time is."""
    f = write_states(tmp_path / "first.mcap", 301, declared_s=0.3, resend=(0, 150))
    c = cv.coverage(f)
    assert c.n_messages == 303 and c.n_states == 301 and c.expected_states == 301
    log = read_run(f)
    assert len(log.t) == 301 and len(set(log.t)) == 301
    assert log.t[0] == 0.0


def test_short_complete_run_is_reported_against_its_declared_duration(tmp_path):
    f = write_states(tmp_path / "short.mcap", 201, declared_s=0.5)
    w = cv.coverage(f).warning()
    assert w == "short.mcap holds 0.200 s of the 0.5 s its run declared (201 of 501 states)"


def test_cut_file_is_truncated_and_short(tmp_path):
    f = write_states(tmp_path / "cut.mcap", 1001, declared_s=1.0, cut_fraction=0.6)
    assert not mcaplog.is_complete(f)
    c = cv.coverage(f)
    got = [m for m in mcaplog.read_messages(f)]
    assert 0 < c.n_states == len(got) < 1001 and c.short
    w = c.warning()
    assert w.startswith("cut.mcap is truncated (no MCAP footer") and "recover cut.mcap" in w
    assert f"({c.n_states} of 1001 states)" in w
    # the decoded run agrees (the report's path)
    r = cv.coverage_of_run(read_run(f))
    assert (r.n_states, r.held_s, r.complete, r.declared_s) == (
        c.n_states, pytest.approx(c.held_s), False, 1.0)


def test_undeclared_run_is_only_checked_for_its_footer(tmp_path):
    f = write_states(tmp_path / "rig_log.mcap", 50, declared_s=None)
    assert cv.coverage(f).warning() is None
    f = write_states(tmp_path / "rig_cut.mcap", 1000, declared_s=None, cut_fraction=0.5)
    assert cv.coverage(f).warning().startswith("rig_cut.mcap is truncated")


def test_header_stamp_from_cdr_matches_the_decoder(tmp_path):
    f = write_states(tmp_path / "s.mcap", 3, period_s=0.7, declared_s=None)
    dec = generate_dynamic(DRIVE_STATE, mcaplog.message_definition(DRIVE_STATE))[DRIVE_STATE]
    for _, _, _, data in mcaplog.read_messages(f):
        st = dec(data).header.stamp
        assert cv.header_stamp_ns(data) == st.sec * 10**9 + st.nanosec


@pytest.mark.parametrize("content,reason", [
    (b"", "empty file"), (b"hello, not mcap", "not an MCAP file")])
def test_not_a_recording(tmp_path, content, reason):
    f = tmp_path / "x.mcap"
    f.write_bytes(content)
    with pytest.raises(cv.NotARecording, match=reason):
        cv.coverage(f)
    with mcaplog.McapLog(tmp_path / "none.mcap", {}) as _:
        pass
    with pytest.raises(cv.NotARecording, match="holds no messages"):
        cv.coverage(tmp_path / "none.mcap")


@pytest.mark.parametrize("time_mode, why", [
    ("lockstep", "lost on the way to the recorder"),
    ("realtime", "skipped by the realtime plant when it fell behind, or lost on the way to "
                 "the recorder; the plant's /diagnostics count its skips"),
    (None, "not published (skipped by the realtime plant when it fell behind) or lost on the "
           "way to the recorder; the plant's /diagnostics count its skips"),
])
def test_states_lost_inside_the_run_are_reported(tmp_path, time_mode, why):
    """A complete file of the whole span with states missing in between (a
    state the realtime plant skipped, or a best-effort state the recorder
    never got) is not a whole recording; the run's time mode says which."""
    meta = {} if time_mode is None else {"time_mode": time_mode}
    f = write_states(tmp_path / "gap.mcap", 501, declared_s=0.5, drop=range(100, 154),
                     meta=meta)
    c = cv.coverage(f)
    assert c.complete and not c.short and c.missing_states == 54
    assert c.time_mode == time_mode
    assert c.warning() == ("gap.mcap misses 54 of the 501 states between t = 0.000 and "
                           f"0.500 s ({why})")
    run = cv.coverage_of_run(read_run(f))                # the report's path
    assert run.missing_states == 54 and run.warning() == c.warning()
