"""Start-up products of the controllers kept on disk (``io.diskcache``).

``control_setup`` (FRF tables, the eq. 10 passive optimum, the eq. 9 law)
costs a node or a batch run its start-up every time, for the same rig.  It
is stored under ``<cache>/control-setup/<key>.pkl``, the key a hash of the
rig's data (every parsed field but the file's path and raw text: the same
rig read from another place hits) and of the code of the ``model``,
``control`` and ``io`` stages.  A miss, a corrupt or a foreign file rebuilds;
the stored object is the one ``build`` returned, so a hit is bit-identical.
"""
from __future__ import annotations

from ..io import diskcache

KIND = "control-setup"
STAGES = ("model", "control", "io")


def setup_key(rig) -> str:
    """Cache key of a rig's ControlSetup."""
    return diskcache.key_of(STAGES, KIND, diskcache.rig_fingerprint(rig))


def cached_setup(rig, build):
    """``build(rig)`` through the cache (loaded if present, else built and
    stored)."""
    return diskcache.load_or_build(KIND, setup_key(rig), lambda: build(rig))
