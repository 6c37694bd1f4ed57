"""Jobs of a subcommand: `mrdrive limit chart F.png` next to `mrdrive limit`.

Where a subcommand's variants are different jobs (their own inputs, their
own table), each is a named job of it rather than a flag that turns the
subcommand into something else.  ``mrdrive <subcommand>`` alone still runs
its default job.  An option both share (``--rig``, ``--json`` ...) may be
given before or after the job's name: on the job's parser its default is
"not given" (:func:`default`), so it never overwrites the value parsed
before the name.
"""
from __future__ import annotations

import argparse


def default(value, job: bool):
    """An option's default: ``value`` on the subcommand, "not given" on a
    job (``job`` True)."""
    return argparse.SUPPRESS if job else value


def add_jobs(p, jobs: dict) -> None:
    """The named jobs of subcommand parser ``p``: ``{name: (help,
    add_arguments(parser), run(args))}``; ``args.job`` is the name given
    (None: the default job)."""
    sub = p.add_subparsers(dest="job", metavar="[<job>]",
                           title="jobs (without one: the default job above)")
    for name, (text, add_arguments, run) in jobs.items():
        j = sub.add_parser(name, help=text.replace("%", "%%"), description=text)
        add_arguments(j)
        j.set_defaults(_run=run)


def rig_option(p, job: bool = False) -> None:
    """``--rig`` of a subcommand (``job`` False) or of its job."""
    p.add_argument("--rig", default=default("nominal", job), help="nominal | reverse | YAML path")


def scheduler_option(p, job: bool = False, what: str = "the runs") -> None:
    """``--scheduler ADDRESS`` of a subcommand (``job`` False) or of its job:
    a study that fans out sends ``what`` to that Dask cluster instead of
    local processes (``experiments.sweep.map_parallel``, as ``sweep``)."""
    p.add_argument("--scheduler", metavar="ADDRESS", default=default(None, job),
                   help=f"Dask scheduler address (tcp://host:8786): run {what} on that "
                        "cluster instead of local processes (--workers is then ignored; "
                        "the workers need mrdrive_core and the pinned dask/distributed)")


def json_option(p, job: bool = False) -> None:
    """``--json`` of a subcommand (``job`` False) or of its job."""
    p.add_argument("--json", action="store_true", default=default(False, job),
                   help="one JSON object on stdout")
