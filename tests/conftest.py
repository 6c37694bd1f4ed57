"""Make the ROS-free cores importable straight from the source tree."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("src/mrdrive_core", "src/mrdrive_common", "src/mrdrive_sim",
            "src/mrdrive_controller", "src/mrdrive_driver", "scripts"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

# DDS stays on loopback, always (also for tests that never touch ROS).
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")
