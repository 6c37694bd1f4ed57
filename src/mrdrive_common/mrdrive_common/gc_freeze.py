"""The garbage collector after start-up: the start-up objects frozen into the
permanent generation, opt-in (MRDRIVE_GC_FREEZE=1)."""
from __future__ import annotations

import gc
import os

#: environment variable: "1" freezes the start-up objects (settle_garbage_collector);
#: default "0", the collector as CPython sets it (docs/performance.md: the
#: freeze saved ~10 % CPU in lockstep but did not reduce realtime skips)
GC_ENV = "MRDRIVE_GC_FREEZE"


def settle_garbage_collector() -> None:
    """After start-up: collect once, then freeze what survived (the rig, the
    FRF tables, the compiled kernels, rclpy's entities) into the permanent
    generation, so that the collector's passes while the loop runs do not
    traverse it again.  The young generation keeps CPython's threshold:
    collecting it less often (20 000) made each collection long enough to
    skip realtime states (docs/performance.md)."""
    if os.environ.get(GC_ENV, "0") != "1":
        return
    gc.collect()
    gc.freeze()
