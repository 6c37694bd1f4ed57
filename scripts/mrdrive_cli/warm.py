"""``python -m mrdrive_cli.warm RIG... [--model M]``: fill the caches the
nodes of these rigs start from (``mrdrive_core.experiments.warm``), in a
fresh process; ``mrdrive run`` calls it once before the matrix."""
from __future__ import annotations

import argparse
import sys

from mrdrive_cli import checks


def main(argv=None) -> int:
    from mrdrive_core.experiments.warm import warm

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rigs", nargs="+", help="bundled rig names or rig files")
    ap.add_argument("--model", default="hybrid", choices=("hybrid", "fem"))
    a = ap.parse_args(argv)
    for ref in a.rigs:
        print(f"warm: {ref} ({a.model}) {warm(checks.load_rig(ref), a.model):.1f} s",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
