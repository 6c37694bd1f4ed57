"""The on-disk cache of start-up products (never committed, never required).

Where: ``$MRDRIVE_CACHE`` if set, else ``~/.cache/mrdrive``; ``MRDRIVE_CACHE=off``
disables it (everything is recomputed).  What: pickles keyed by a hash of
their inputs and of the code version (``code_version``: the ``.py`` files of
the ``mrdrive_core`` stages they depend on, Python, numpy and numba
versions), so a change of the rig data or of the code misses; each kind
keeps its ``MAX_ENTRIES`` most recently used entries.  A miss, an
unreadable or a corrupt file recomputes and rewrites; a cache that cannot
be written is skipped silently.
"""
from __future__ import annotations

import hashlib
import os
import pickle
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

#: the environment variable naming the cache directory ("off" disables it)
ENV = "MRDRIVE_CACHE"
_PACKAGE = Path(__file__).resolve().parents[1]


def cache_root() -> Path | None:
    """The cache directory, or None when disabled."""
    v = os.environ.get(ENV)
    if v is not None and v.strip().lower() in ("off", "0", "no", "none"):
        return None
    return Path(v).expanduser() if v else Path.home() / ".cache" / "mrdrive"


def unusable(root: Path) -> str | None:
    """Why the cache folder ``root`` cannot be used, or None: it (or the
    nearest existing folder above it) is a file, or not writable by this
    user.  Creates nothing."""
    d = Path(root).absolute()
    try:
        while not d.exists():
            if d.parent == d:
                return "no existing folder above it"
            d = d.parent
        if not d.is_dir():
            return f"{d} is a file, not a folder"
        with tempfile.TemporaryFile(dir=d):
            pass
    except OSError as exc:
        return f"cannot write in {d} ({exc.strerror or exc})"
    return None


@lru_cache(maxsize=None)
def code_version(stages: tuple[str, ...] = ()) -> str:
    """sha256 over the source of the modules of ``mrdrive_core`` (of the
    given stage sub-packages, all when empty; by relative path), the
    Python, numpy and numba versions."""
    import numpy
    h = hashlib.sha256()
    h.update(sys.version.encode())
    h.update(numpy.__version__.encode())
    try:
        from importlib.metadata import version
        h.update(version("numba").encode())
    except Exception:  # pragma: no cover - numba is pinned
        pass
    roots = [_PACKAGE / s for s in stages] if stages else [_PACKAGE]
    for f in sorted(f for r in roots for f in r.rglob("*.py")):
        h.update(str(f.relative_to(_PACKAGE)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def key_of(stages: tuple[str, ...], *parts) -> str:
    """sha256 of the code version of ``stages`` and ``parts`` (their repr)."""
    h = hashlib.sha256(code_version(tuple(stages)).encode())
    for p in parts:
        h.update(repr(p).encode())
    return h.hexdigest()


def rig_fingerprint(rig) -> str:
    """Text identifying a rig's content: its repr without the file's path
    and raw text (floats in repr round-trip exactly), so the same rig read
    from another place gives the same key."""
    from dataclasses import replace

    try:
        rig = replace(rig, source="", text="")
    except TypeError:  # not the model's Rig dataclass: use it as it is
        pass
    return repr(rig)


def path_of(kind: str, key: str) -> Path | None:
    """File of entry ``key`` of ``kind`` (None when the cache is off)."""
    root = cache_root()
    return None if root is None else root / kind / f"{key}.pkl"


def load(kind: str, key: str):
    """The cached object, or None (off, missing, unreadable or corrupt)."""
    p = path_of(kind, key)
    if p is None or not p.is_file():
        return None
    try:
        with open(p, "rb") as fh:
            tag, obj = pickle.load(fh)
    except Exception:  # corrupt or foreign: recompute
        return None
    if tag != key:
        return None
    try:
        os.utime(p)   # most recently used: the last to be pruned
    except OSError:
        pass
    return obj


#: entries kept per kind: a sweep over rig variants (``predict``, ``sweep``)
#: must not fill the disk; the least recently used (modification time,
#: refreshed by ``load``) go first
MAX_ENTRIES = 16


def save(kind: str, key: str, obj) -> bool:
    """Write atomically (temporary file + rename), then keep the newest
    ``MAX_ENTRIES`` of the kind; False if not writable."""
    p = path_of(kind, key)
    if p is None:
        return False
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".tmp-")
        with os.fdopen(fd, "wb") as fh:
            pickle.dump((key, obj), fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, p)
    except OSError:
        return False
    _prune(p.parent)
    return True


def _prune(folder: Path, keep: int | None = None) -> None:
    """Delete all but the ``keep`` (default ``MAX_ENTRIES``) most recently
    used entries of a kind's folder."""
    keep = MAX_ENTRIES if keep is None else keep
    try:
        entries = sorted(folder.glob("*.pkl"), key=lambda f: f.stat().st_mtime, reverse=True)
        for f in entries[keep:]:
            f.unlink(missing_ok=True)
    except OSError:   # another process pruned first: nothing to do
        pass


def load_or_build(kind: str, key: str, build):
    """The cached object of ``key``, else ``build()`` (saved for next time)."""
    obj = load(kind, key)
    if obj is None:
        obj = build()
        save(kind, key, obj)
    return obj
