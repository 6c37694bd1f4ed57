"""Shared output helpers: readable tables and the single JSON object."""
from __future__ import annotations

import json
import math
import sys
from typing import Any, Iterable, Sequence


def _jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats for json.dumps."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if np is not None:
        if isinstance(obj, np.ndarray):
            return [_jsonable(v) for v in obj.tolist()]
        if isinstance(obj, np.generic):
            return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def emit_json(obj: Any, stream=None) -> None:
    """Print exactly one JSON object (numpy types converted, NaN -> null)."""
    stream = stream or sys.stdout
    stream.write(json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n")


#: a cell without a value (None, NaN): as the README's tables show it
MISSING = "–"


def _fmt(v: Any) -> str:
    if v is None:
        return MISSING
    if isinstance(v, float):
        if not math.isfinite(v):
            return MISSING
        return f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
    return str(v)


def print_table(headers: Sequence[str], rows: Iterable[Sequence[Any]],
                title: str | None = None, stream=None) -> None:
    """Print a plain-text table with aligned columns."""
    stream = stream or sys.stdout
    cells = [[_fmt(v) for v in row] for row in rows]
    widths = [len(h) for h in headers]
    for row in cells:
        widths = [max(w, len(c)) for w, c in zip(widths, row)]
    if title:
        stream.write(title + "\n")
    stream.write("  ".join(h.ljust(w) for h, w in zip(headers, widths)) + "\n")
    stream.write("  ".join("-" * w for w in widths) + "\n")
    for row in cells:
        stream.write("  ".join(c.rjust(w) for c, w in zip(row, widths)) + "\n")
