"""`scripts/mrdrive`: every subcommand exists and prints its --help."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mrdrive_cli.__main__ import _subcommands, build_parser

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = {"eigen", "motor", "simulate", "compare", "sweep", "run", "report", "replay",
            "fatigue", "frf", "recover", "identify", "predict", "limit",
            "robustness", "gym-baselines"}


def test_all_subcommands_are_registered():
    assert EXPECTED <= set(_subcommands())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_subcommand_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([name, "--help"])
    assert exc.value.code == 0
    assert name in capsys.readouterr().out


def test_top_level_help_from_another_directory(tmp_path):
    """The entry point works from any directory (help needs no ROS)."""
    out = subprocess.run([sys.executable, "-m", "mrdrive_cli", "--help"], cwd=tmp_path,
                         env={"PYTHONPATH": str(ROOT / "scripts"), "PATH": "/usr/bin:/bin"},
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for name in EXPECTED:
        assert name in out.stdout


def test_run_help_states_the_domain_range_of_the_launch_library():
    from mrdrive_cli import cmd_run
    from mrdrive_launch.domains import MAX_DOMAIN_ID

    assert cmd_run.MAX_DOMAIN_ID == MAX_DOMAIN_ID


JOBS = {"limit": ("chart", "feedback-grid", "eq10", "figures"),
        "robustness": ("tuning", "candidates"), "receding": ("robustness", "measured")}


@pytest.mark.parametrize("name,job", [(n, j) for n, js in sorted(JOBS.items()) for j in js])
def test_job_help(name, job, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([name, job, "--help"])
    assert exc.value.code == 0
    assert f"mrdrive {name} {job}" in capsys.readouterr().out


def test_a_subcommand_alone_runs_its_default_job():
    from mrdrive_cli import cmd_limit

    args = build_parser().parse_args(["limit", "--rig", "reverse"])
    assert args.job is None and args._run is cmd_limit.run and args.rig == "reverse"


@pytest.mark.parametrize("argv", [["limit", "--rig", "reverse", "--json", "eq10"],
                                  ["limit", "eq10", "--rig", "reverse", "--json"],
                                  ["limit", "--json", "eq10", "--rig", "reverse"]])
def test_options_shared_with_a_job_count_before_and_after_its_name(argv):
    from mrdrive_cli import cmd_limit

    args = build_parser().parse_args(argv)
    assert args.job == "eq10" and args._run is cmd_limit._eq10_job
    assert args.rig == "reverse" and args.json is True and args.damping_scale is None


def test_a_job_keeps_the_defaults_of_its_subcommand():
    args = build_parser().parse_args(["receding", "robustness", "--source", "model"])
    assert args.horizon == (10, 20, 40) and args.max_iter == 5 and args.rig == "nominal"
    assert args.source == "model" and args.known_delay is False


def _parsers(parser, path=()):
    """(path of subcommand names, parser) of ``parser`` and every sub-parser below it."""
    import argparse

    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, path + (name,))


def test_every_checked_option_states_its_range_in_help():
    """An option whose value is checked against a range (checks.number,
    integer, integer_list: their ``text``) says that range in --help, in
    every subcommand and job."""
    missing = []
    for path, parser in _parsers(build_parser()):
        for action in parser._actions:
            text = getattr(action.type, "text", None)
            if text and text.replace("%", "%%") not in (action.help or ""):
                missing.append((" ".join(path), action.option_strings, text))
    assert not missing, missing


@pytest.mark.parametrize("argv,needle", [
    (["limit"], "a whole number in [1, 5000]"),
    (["limit"], "in [0, 10]"),
    (["limit", "eq10"], "in (0, 10]"),
    (["robustness"], "a whole number in [16, 16777216]"),
    (["receding"], "a whole number in [1, 1000]"),
])
def test_help_names_the_ranges_issue_24_found_missing(argv, needle, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(argv + ["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert " ".join(needle.split()) in out


def test_run_help_states_the_range_of_jobs(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "(default 2; 1 with --domain); a whole number in [1, 8]" in out


def test_a_table_cell_without_a_value_is_a_dash():
    import io

    from mrdrive_cli.output import MISSING, print_table

    buf = io.StringIO()
    print_table(["a", "b", "c"], [[None, float("nan"), 1.5]], stream=buf)
    last = buf.getvalue().splitlines()[-1].split()
    assert last == [MISSING, MISSING, "1.5"] and MISSING == "\u2013"


@pytest.mark.parametrize("windows,text", [
    ({"nominal": [0.0, 1.0], "reverse": [0.0, 1.0]}, ", window 0-1 s"),
    ({"nominal": [0.0, 0.5]}, ", window 0-0.5 s"),
    ({"nominal": [0.0, 1.0], "reverse": [0.0, 0.5]},
     ", window 0-1 s (nominal), 0-0.5 s (reverse)"),
    (None, ""),
])
def test_run_table_names_the_window_the_report_used(windows, text):
    from mrdrive_cli import cmd_run

    assert cmd_run._window_text(windows) == text
