"""Make the ROS-free cores importable straight from the source tree; the
markers of the suite; the rig files the CLI tests share."""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for sub in ("src/mrdrive_core", "src/mrdrive_common", "src/mrdrive_sim",
            "src/mrdrive_controller", "src/mrdrive_driver", "scripts"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

# DDS stays on loopback, always (also for tests that never touch ROS).
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")
# The nodes a test starts run SCHED_OTHER, like the test's own in-process
# probes: at their default SCHED_FIFO (docs/nodes.md) a graph that needs more
# than the 2 cores leaves every SCHED_OTHER process about 5 % of a core, and a
# probe then misses what the nodes did (the loaded CI pass: a restarted
# recorder's /diagnostics never reached test_recorder_restart in 1 400 s).
# tests/ros/test_scheduling.py tests the default itself; a test may set it.
os.environ.setdefault("MRDRIVE_SCHED_FIFO", "off")
# One BLAS thread, as every node process (mrdrive_core.blas_threads) and the
# sweep's workers compute: the pool's size changes the rounding of the matrix
# products, and mode receding's run follows that rounding, so a batch run a
# test compares with a graph's bit for bit must compute alike (so must the
# processes a test starts: the variables below).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
from mrdrive_core.blas_threads import limit_blas_threads  # noqa: E402

limit_blas_threads()

ROS_TESTS = ROOT / "tests" / "ros"


def pytest_collection_modifyitems(config, items):
    """Every test under tests/ros is marked ``ros`` (pytest.ini); ``-m "not
    ros"`` leaves out those that need the built workspace."""
    for item in items:
        if ROS_TESTS in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.ros)


#: rig files of the CLI tests (tests/core/test_cli_input.py, tests/ros/test_cli_run.py)
RIG_FILES = {
    "my_rig.yaml": "extends: nominal\ncontrol: {k_grid: 8}\n",    # a valid file, own name
    "typo.yaml": "extends: nominal\ncontrol: {k_gird: 8}\n",      # an unknown key
    "broken.yaml": "name: broken\nelements: [\n  {type: shaft\n",  # not valid YAML
    "undamped.yaml": "extends: nominal\ndampers: []\n",            # no MR dampers
    "rig.txt": "extends: nominal\n",                               # not named *.yaml
}


@pytest.fixture(scope="module")
def rig_files(tmp_path_factory) -> Path:
    """A folder of this test module holding the files of ``RIG_FILES``."""
    d = tmp_path_factory.mktemp("rigs")
    for name, text in RIG_FILES.items():
        (d / name).write_text(text)
    return d
