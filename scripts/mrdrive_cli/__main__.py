"""Dispatch `mrdrive <subcommand>` to the ``cmd_*`` modules of this package."""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

import mrdrive_cli


def _subcommands() -> dict[str, object]:
    found = {}
    for info in pkgutil.iter_modules(mrdrive_cli.__path__):
        if info.name.startswith("cmd_"):
            found[info.name[4:]] = f"mrdrive_cli.{info.name}"
    return dict(sorted(found.items()))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mrdrive",
        description="mrdrive: emulated drive-train test rig with MR rotary "
        "dampers (analysis, simulation, the node graph and its reports).",
    )
    sub = parser.add_subparsers(dest="command", metavar="<subcommand>")
    sub.required = True
    for name, modname in _subcommands().items():
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP.replace("%", "%%"), description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    return int(args._run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
