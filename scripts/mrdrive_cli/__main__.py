"""Dispatch `mrdrive <subcommand>` to the ``cmd_*`` modules of this package."""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

import mrdrive_cli
from mrdrive_cli import progress
from mrdrive_cli.checks import EXIT_USAGE, Parser, UsageError, cache_setting


def _subcommands() -> dict[str, object]:
    found = {}
    for info in pkgutil.iter_modules(mrdrive_cli.__path__):
        if info.name.startswith("cmd_"):
            found[info.name[4:].replace("_", "-")] = f"mrdrive_cli.{info.name}"
    return dict(sorted(found.items()))


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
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
    """Parse, run the subcommand; bad input is one line on stderr and exit
    code 2 (``checks``), Ctrl-C one line and 130."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("MPLBACKEND", "Agg")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv          # recorded by the reports (mrdrive_cli.provenance)
    # a job of the subcommand (mrdrive_cli.jobs) is named in its messages
    prog = " ".join(["mrdrive", args.command] + ([args.job] if getattr(args, "job", None) else []))
    try:
        cache_setting()
        with progress.bars(args):
            return int(args._run(args) or 0)
    except UsageError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        rig = sys.modules.get("mrdrive_core.model.rig")  # a RigError from a library call
        if rig is not None and isinstance(exc, rig.RigError):
            print(f"{prog}: {exc.one_line()}", file=sys.stderr)
            return EXIT_USAGE
        sweep = sys.modules.get("mrdrive_core.experiments.sweep")   # --scheduler's errors
        if sweep is not None and isinstance(exc, sweep.SchedulerError):
            print(f"{prog}: {exc}", file=sys.stderr)
            return EXIT_USAGE
        raise


if __name__ == "__main__":
    sys.exit(main())
