"""`mrdrive report FILE.mcap...`: the main job's report from existing recordings."""
from __future__ import annotations

from pathlib import Path

from mrdrive_cli import checks

HELP = ("build the Markdown report (tables and Fig. 3-9-like figures) from MCAP "
        "recordings: a main-job run, a replayed log or a real-rig log")


def add_arguments(p) -> None:
    p.add_argument("mcap", nargs="+", help="recordings (one per rig and mode)")
    p.add_argument("--out", default=None,
                   help="output folder (default: the folder of the first recording)")


def check(args) -> tuple[list[Path], Path]:
    """Every file an MCAP recording with DriveState messages; the output
    folder writable (UsageError otherwise, before anything is computed)."""
    from mrdrive_core.io import mcaplog
    from mrdrive_core.io.coverage import DRIVE_STATE

    files = [checks.recording(f) for f in args.mcap]
    seen: dict[Path, Path] = {}
    for f in files:
        first = seen.setdefault(f.resolve(), f)
        if first is not f:
            same = "" if str(first) == str(f) else f" (as {first})"
            raise checks.UsageError(f"{f}: given twice{same}; each recording counts once")
    for f in files:
        if not any(ty == DRIVE_STATE for ty, _ in mcaplog.read_schemas(f).values()):
            raise checks.UsageError(f"{f}: no {DRIVE_STATE} topic in the recording")
    out = Path(args.out) if args.out else files[0].resolve().parent
    checks.writable_dir(out, "--out" if args.out else "the report folder")
    return files, out


def run(args) -> int:
    from mrdrive_cli.provenance import of_command
    from mrdrive_core.experiments.report import DuplicateRun, build_report
    from mrdrive_core.model.rig import NoRig

    files, out = check(args)
    try:
        rep = build_report(files, out, provenance=of_command(args))
    except DuplicateRun as exc:      # found once the recordings are read
        raise checks.UsageError(f"{exc}; give one recording per rig and mode") from None
    except NoRig as exc:
        raise checks.UsageError(str(exc)) from None
    print(rep.path)
    return 0
