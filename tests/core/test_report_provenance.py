"""What report.md states besides the figures (issue 24): a warning when the
recordings of a rig last differently, and where the report came from (the
caller's command line and commit, the recordings' ROS domain, each rig
file's hash, the numpy and rclpy versions)."""
from __future__ import annotations

import hashlib
from importlib.metadata import version
from types import SimpleNamespace

import numpy as np

from mrdrive_core.experiments import report
from mrdrive_core.model.rig import load_rig


def _run(n_states: int, period_s: float = 1e-3):
    return SimpleNamespace(t=np.arange(n_states) * period_s)


def test_recordings_of_one_duration_get_no_warning():
    assert report._durations_warning("nominal", {"off": _run(2001), "passive": _run(2001)}) \
        is None
    # one state more or less is the same run length
    assert report._durations_warning("nominal", {"off": _run(2001), "passive": _run(2000)}) \
        is None


def test_recordings_of_different_durations_are_named_with_the_window():
    w = report._durations_warning("nominal", {"off": _run(3001), "passive": _run(501)})
    assert w is not None
    assert "off 3 s" in w and "passive 0.5 s" in w
    assert w.endswith("all of them are scored on the window 0\u20130.5 s, where passive ends")
    assert report._window_end({"off": _run(3001), "passive": _run(501)}) == 0.5
    # both longer than the measure's window (1 s): scored on it, warned all the same
    w = report._durations_warning("nominal", {"off": _run(3001), "passive": _run(2001)})
    assert w.endswith("all of them are scored on the window 0\u20131 s")


def test_provenance_rows_name_the_domain_the_rig_hash_and_the_versions():
    rig = load_rig("nominal")
    logs = [SimpleNamespace(metadata={"ros_domain_id": "57"}),
            SimpleNamespace(metadata={"ros_domain_id": "58"}), SimpleNamespace(metadata={})]
    rows = dict(report.provenance_rows(logs, {"nominal": rig},
                                       {"command line": "`scripts/mrdrive run`"}))
    assert list(rows)[0] == "command line"
    assert rows["ROS domain (from the recordings)"] == "-, 57, 58"
    assert rows["rig `nominal` file sha256"] == hashlib.sha256(rig.text.encode()).hexdigest()
    assert rows["numpy"] == np.__version__
    assert rows["rclpy"] == version("rclpy")
