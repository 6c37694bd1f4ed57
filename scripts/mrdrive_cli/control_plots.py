"""Figure helpers shared by the control subcommands (compare, frf, sweep)."""
from __future__ import annotations

import sys
from pathlib import Path


def pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def out_dir(path) -> Path:
    """The --plot directory, created if needed."""
    d = Path(path)
    d.mkdir(parents=True, exist_ok=True)
    return d


def save(fig, path: Path) -> None:
    """Lay out, write a PNG, close the figure and say so on stderr."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    pyplot().close(fig)
    print(f"wrote {path}", file=sys.stderr)
