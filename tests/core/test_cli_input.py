"""Bad input to `scripts/mrdrive`: every subcommand refuses it before computing,
with one line naming the option or the rig field and exit code 2, never a
traceback.  The cases run in-process through the CLI's ``main(argv)`` (its
output and exit code, ``SystemExit`` included); a handful run again as a
subprocess, as a user runs it, to prove the real entry point."""
from __future__ import annotations

import inspect
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.core.recordings import write_states

ROOT = Path(__file__).resolve().parents[2]


def cli(*args, cwd=None, env=None, timeout=120):
    """Run `python -m mrdrive_cli ARGS`; (exit code, stdout, stderr); ``timeout``
    on a quiet machine, scaled (tests/timing.py)."""
    from tests.timing import deadline

    e = dict(os.environ if env is None else env)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT / "scripts"), e.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-m", "mrdrive_cli", *map(str, args)], cwd=cwd,
                         env=e, capture_output=True, text=True, timeout=deadline(timeout))
    return out.returncode, out.stdout, out.stderr


#: the jobs of subcommands (mrdrive_cli.jobs): named in their messages
JOBS = {"chart", "feedback-grid", "eq10", "figures", "tuning", "candidates", "robustness",
        "measured"}


@pytest.fixture
def main_cli(capsys, monkeypatch):
    """``main(ARGS)`` of the CLI in this process, from the folder ``cwd``:
    (exit code, stdout, stderr), as `cli` gives them for the subprocess."""
    from mrdrive_cli.__main__ import main

    def run(*args, cwd=None, env=None):
        assert env is None, "the in-process CLI runs in this process's environment"
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:    # argparse's errors and --help
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        out, err = capsys.readouterr()
        return rc, out, err

    return run


def check_refused(result, args, needle: str) -> str:
    """The command exited 2 with exactly one stderr line holding ``needle``."""
    rc, _, err = result
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert rc == 2, (rc, err)
    assert len(lines) == 1, err
    prog = f"mrdrive {args[0]}" + (f" {args[1]}" if len(args) > 1 and args[1] in JOBS else "")
    assert lines[0].startswith(f"{prog}: ") and needle in lines[0], lines[0]
    return lines[0]


def refused(*args, needle: str, cwd=None, env=None):
    """The subprocess exits 2 with exactly one stderr line holding ``needle``."""
    return check_refused(cli(*args, cwd=cwd, env=env), args, needle)


@pytest.fixture(scope="module")
def files(rig_files):
    """The shared rig files (tests/conftest.py) and the other bad inputs."""
    d = rig_files
    (d / "empty.mcap").write_bytes(b"")
    (d / "text.mcap").write_text("not a recording\n")
    (d / "afile").write_text("a file, not a folder\n")
    write_states(d / "states.mcap", 101, declared_s=0.1)
    return d


RIG_CASES = [  # (subcommand + options, needle)
    (["simulate", "--rig", "no_such_rig"], "--rig no_such_rig: rig: no bundled rig"),
    (["compare", "--rig", "{d}/missing.yaml"], "no such file"),
    (["frf", "--rig", "{d}/broken.yaml"], "yaml: not valid YAML: line 4, column 1"),
    (["fatigue", "--rig", "{d}/broken.yaml"], "not valid YAML"),
    (["sweep", "--rig", "{d}/broken.yaml"], "not valid YAML"),
    (["eigen", "--rig", "{d}/typo.yaml"], "control.k_gird: unknown key"),
    (["motor", "--rig", "{d}/typo.yaml"], "control.k_gird: unknown key"),
    (["run", "--rig", "{d}/typo.yaml", "--no-build"], "control.k_gird: unknown key"),
    (["run", "--rig", "{d}/rig.txt", "--no-build"], "ending in .yaml or .yml"),
    # a rig without dampers: refused where they are needed (simulate off runs)
    (["compare", "--rig", "{d}/undamped.yaml"], "rig undamped has no MR dampers, which compare"),
    (["simulate", "--rig", "{d}/undamped.yaml", "--mode", "passive"], "no MR dampers"),
    (["frf", "--rig", "{d}/undamped.yaml"], "no MR dampers"),
    (["sweep", "--rig", "{d}/undamped.yaml"], "rig undamped has 0"),
    (["fatigue", "--rig", "{d}/undamped.yaml"], "no MR dampers"),
    (["run", "--rig", "{d}/undamped.yaml", "--no-build"], "no MR dampers"),
    (["identify", "--rig", "{d}/broken.yaml"], "not valid YAML"),
    (["identify", "--rig", "{d}/undamped.yaml"], "no MR dampers"),
    (["predict", "--rigs", "{d}/typo.yaml"], "control.k_gird: unknown key"),
]

OPTION_CASES = [
    (["simulate", "--duration", "-1"], "argument --duration: must be > 0 s, got -1"),
    (["simulate", "--duration", "0"], "must be > 0 s, got 0"),
    (["simulate", "--duration", "nan"], "got nan"),
    (["simulate", "--duration", "inf"], "got inf"),
    (["simulate", "--duration", "1e12"], "the limit of 1 GiB allows at most"),
    (["simulate", "--duration", "1e-5"], "shorter than one sample period"),
    (["simulate", "--output-rate", "0"], "argument --output-rate"),
    (["simulate", "--n-modes", "0"], "argument --n-modes: must be a whole number in [1, 200]"),
    (["simulate", "--dt", "1"], "argument --dt"),
    (["simulate", "--mode", "passive", "--control-period", "0.0013", "--output-rate", "3000"],
     "not commensurate"),
    (["simulate", "--model", "fem", "--n-elements", "3"], "fewer than the 10 shaft elements"),
    (["compare", "--duration", "0"], "argument --duration"),
    (["compare", "--duration", "1e9"], "GiB"),
    (["frf", "--k", "-1"], "argument --k: must be in [0, 1e+09] N m s/rad, got -1"),
    (["frf", "--fmax", "1000"], "--fmax 1000 Hz must be in [2, 400] Hz"),
    (["sweep", "--n", "0"], "argument --n"),
    (["sweep", "--workers", "0"], "argument --workers"),
    (["sweep", "--k1", "nan"], "argument --k1"),
    (["eigen", "--elements", "0"], "argument --elements"),
    (["eigen", "--f-max", "-5"], "argument --f-max"),
    (["motor", "--dt", "0"], "argument --dt"),
    (["motor", "--band", "1"], "argument --band"),
    (["motor", "--set", "R_s=abc"], "--set R_s=abc: 'abc' is not a number"),
    (["motor", "--set", "k_gird=2"], "unknown motor parameter 'k_gird'"),
    (["fatigue", "--upsample", "0"], "argument --upsample"),
    (["fatigue", "--starts-per-hour", "-1"], "argument --starts-per-hour"),
    (["fatigue", "--modes", "of"], "--modes: unknown mode(s) ['of']"),
    (["fatigue", "--steady-from", "5"], "not before the end of the 3 s run"),
    (["fatigue", "--duration", "1e6"], "GiB"),
    (["run", "--duration", "-1"], "argument --duration"),
    (["run", "--domain", "999"], "argument --domain"),
    (["identify", "--workers", "0"], "argument --workers"),
    (["predict", "--workers", "0"], "argument --workers"),
    (["receding", "--horizon", "10,0"], "argument --horizon: must be a whole number"),
    (["receding", "--horizon", "10,,20"], "argument --horizon: '' is not a whole number"),
    (["receding", "--source", "oracel"], "--source: unknown source(s) ['oracel']"),
    (["receding", "robustness"], "needs a causal --source"),
    (["receding", "measured", "--case", "nope"], "--case: unknown case 'nope'"),
    (["receding", "measured", "--law-params", "[1"], "--law-params: law_params: not JSON"),
    (["receding", "measured", "--duration", "0"], "argument --duration"),
    (["limit", "--lag-ms", "0"], "argument --lag-ms"),
    (["limit", "--workers", "3"], "argument --workers"),
    (["limit", "eq10", "--damping-scale", "0"], "argument --damping-scale"),
    (["replay", "x.mcap", "--rate", "0"], "argument --rate"),
    (["replay", "x.mcap", "--wait-for", "-1"], "argument --wait-for"),
]

FILE_CASES = [
    (["replay", "{d}/empty.mcap"], "empty file (0 bytes)"),
    (["replay", "{d}/text.mcap"], "not an MCAP file"),
    (["replay", "{d}/none.mcap"], "no such file"),
    (["replay", "{d}/states.mcap", "--topics", "/clock"], "--topics: ['/clock'] not in"),
    (["report", "{d}/empty.mcap"], "empty file"),
    (["report", "{d}/text.mcap"], "not an MCAP file"),
    (["report", "{d}"], "{d}: is a folder, not a recording"),
    (["replay", "{d}"], "is a folder, not a recording"),
    (["compare", "--rig", "{d}"], "rig: is a folder, not a rig file"),
    (["compare", "--limit-phases", "--no-limit"], "--limit-phases: given with --no-limit"),
    (["compare", "--limit-phases", "--no-phases"], "--limit-phases: given with --no-phases"),
    (["report", "{d}/states.mcap", "{d}/states.mcap"], "{d}/states.mcap: given twice"),
    (["recover", "{d}/text.mcap"], "not an MCAP file"),
    (["fatigue", "--mcap", "{d}/empty.mcap"], "--mcap"),
    # unwritable outputs, before any computation
    (["simulate", "--plot", "{d}/afile/figs"], "--plot {d}/afile/figs: {d}/afile is not a folder"),
    (["compare", "--plot", "{d}/afile"], "is not a folder"),
    (["frf", "--plot", "{d}/afile/x"], "is not a folder"),
    (["sweep", "--plot", "{d}/afile/x"], "is not a folder"),
    (["fatigue", "--plot", "{d}/afile/x"], "is not a folder"),
    (["eigen", "--plot", "{d}"], "is a folder, not a file"),
    (["motor", "--plot", "{d}/afile/m.png"], "is not a folder"),
    (["report", "{d}/states.mcap", "--out", "{d}/afile/rep"], "--out"),
    (["recover", "{d}/states.mcap", "-o", "{d}/afile/x.mcap"], "-o"),
    (["run", "--no-build", "--out", "{d}/afile/run"], "--out {d}/afile/run"),
    (["run", "--no-build", "--out", "{d}"], "already holds a run"),
    (["run", "--no-build", "--out", "{d}/" + "x" * 300],
     "a path component of 300 bytes (xxx"),
    (["simulate", "--plot", "{d}/" + "y" * 300 + "/figs"], "a path component of 300 bytes"),
    (["eigen", "--plot", "{d}/" + "z" * 256 + ".png"], "a path component of 260 bytes"),
    (["identify", "--plot", "{d}/afile/x"], "is not a folder"),
    (["predict", "--chart", "{d}/afile/c.png"], "--chart"),
    (["predict", "--tornado", "{d}"], "is a folder, not a file"),
    (["limit", "chart", "{d}"], "is a folder, not a file"),
    (["limit", "figures", "{d}/afile/x"], "is not a folder"),
]


CASES = RIG_CASES + OPTION_CASES + FILE_CASES

#: run again as subprocesses: an argparse error, a check of the command, a
#: rig file's error (RigError), an unusable recording and an output folder
SUBPROCESS_CASES = [CASES[i] for i in (
    CASES.index((["simulate", "--duration", "-1"], "argument --duration: must be > 0 s, got -1")),
    CASES.index((["frf", "--fmax", "1000"], "--fmax 1000 Hz must be in [2, 400] Hz")),
    CASES.index((["eigen", "--rig", "{d}/typo.yaml"], "control.k_gird: unknown key")),
    CASES.index((["replay", "{d}/text.mcap"], "not an MCAP file")),
    CASES.index((["run", "--no-build", "--out", "{d}/afile/run"], "--out {d}/afile/run")),
    CASES.index((["report", "{d}/states.mcap", "{d}/states.mcap"],
                 "{d}/states.mcap: given twice")),
    CASES.index((["run", "--no-build", "--out", "{d}/" + "x" * 300],
                 "a path component of 300 bytes (xxx")),
)]


def _case_id(v):
    return " ".join(v) if isinstance(v, list) else None


@pytest.mark.parametrize("args,needle", CASES, ids=_case_id)
def test_bad_input_is_one_line_and_exit_2(files, tmp_path, main_cli, args, needle):
    args = [a.format(d=files) for a in args]
    check_refused(main_cli(*args, cwd=tmp_path), args, needle.format(d=files))


@pytest.mark.parametrize("args,needle", SUBPROCESS_CASES, ids=_case_id)
def test_bad_input_through_the_real_entry_point(files, tmp_path, args, needle):
    args = [a.format(d=files) for a in args]
    refused(*args, needle=needle.format(d=files), cwd=tmp_path)


@pytest.mark.parametrize("duration", ["0", "-1", "1e12"])
def test_run_refuses_bad_durations_before_starting_anything(tmp_path, main_cli, duration):
    """`run --duration 0` would reach the plant as "unbounded": refused, and
    neither a run folder nor a node is started."""
    out = tmp_path / "runs" / "r"
    args = ("run", "--duration", duration, "--out", out, "--no-build")
    check_refused(main_cli(*args, cwd=tmp_path), args, "--duration")
    assert not (tmp_path / "runs").exists()


def test_report_refuses_two_recordings_of_one_rig_and_mode(files, tmp_path, main_cli):
    """Two different files of the same rig and mode: found once they are read,
    still one line and exit 2; so is a recording that names no rig."""
    a, b = (write_states(tmp_path / f"{n}.mcap", 101, declared_s=0.1,
                         meta={"rig_name": "nominal"}) for n in "ab")
    args = ("report", a, b, "--out", tmp_path / "rep")
    check_refused(main_cli(*args, cwd=tmp_path), args, "two recordings of rig nominal, mode off")
    args = ("report", files / "states.mcap", "--out", tmp_path / "rep")
    check_refused(main_cli(*args, cwd=tmp_path), args, "no rig in the recording's metadata")


def _read_only_folder(tmp_path) -> Path:
    """A folder in which this user cannot create a file (root may write in any
    folder of a writable file system: then /proc, where nobody can)."""
    if os.geteuid() == 0:
        return Path("/proc")
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    return d


@pytest.mark.parametrize("where", ["file", "file/below", "read-only", "read-only/below"])
def test_an_unusable_cache_setting_is_one_line(files, tmp_path, main_cli, monkeypatch, where):
    """MRDRIVE_CACHE naming a file (or a place below one) or a read-only
    folder: every subcommand refuses it in one line, before computing."""
    base = {"file": files / "afile", "read-only": _read_only_folder(tmp_path)}
    head, _, below = where.partition("/")
    value = base[head] / below if below else base[head]
    monkeypatch.setenv("MRDRIVE_CACHE", str(value))
    args = ("eigen",)
    line = check_refused(main_cli(*args, cwd=tmp_path), args, f"MRDRIVE_CACHE={value}: ")
    assert ("is a file, not a folder" if head == "file" else "cannot write in") in line, line


def test_an_unusable_cache_setting_through_the_real_entry_point(files, tmp_path):
    env = dict(os.environ, MRDRIVE_CACHE=str(files / "afile"))
    line = refused("simulate", "--duration", "0.01", needle="MRDRIVE_CACHE=", cwd=tmp_path,
                   env=env)
    assert "is a file, not a folder" in line and "MRDRIVE_CACHE=off" in line


@pytest.mark.parametrize("value,needle", [
    ("60-59", "MRDRIVE_RUN_DOMAINS=60-59: the first id must not exceed the last"),
    ("200-300", "MRDRIVE_RUN_DOMAINS=200-300: outside [0, 232]"),
    ("sixty", "MRDRIVE_RUN_DOMAINS must be 'lo-hi', not 'sixty'"),
])
def test_a_bad_run_domain_range_is_one_line(files, tmp_path, main_cli, monkeypatch, value,
                                            needle):
    monkeypatch.setenv("MRDRIVE_RUN_DOMAINS", value)
    args = ("run", "--rig", "nominal", "--no-build", "--out", tmp_path / "r")
    check_refused(main_cli(*args, cwd=tmp_path), args, needle)
    assert not (tmp_path / "r").exists()


def test_run_refuses_a_domain_another_mrdrive_process_holds(tmp_path):
    from mrdrive_launch.domains import claim_domain, test_range

    with claim_domain(*test_range()) as held:
        refused("run", "--domain", held.domain_id, "--no-build", "--out", tmp_path / "r",
                needle=f"--domain {held.domain_id}: another mrdrive process", cwd=tmp_path)
    assert not (tmp_path / "r").exists()


def test_an_undamped_rig_runs_in_mode_off(files):
    """`simulate --mode off` accepts a rig without dampers, and the plant runs it
    (in-process: a subprocess would compile the kernels again)."""
    from mrdrive_cli import cmd_simulate
    from mrdrive_cli.__main__ import build_parser
    from mrdrive_core.plant import plant

    args = build_parser().parse_args(["simulate", "--rig", str(files / "undamped.yaml"),
                                      "--duration", "0.05"])
    rig = cmd_simulate.check(args)
    res = plant.simulate(rig, duration_s=args.duration)
    assert rig.dampers == () and res.ring_speeds.shape == (101, 0)
    assert res.segment_torques.shape == (101, len(rig.segments))


def test_help_states_the_ranges(main_cli):
    rc, out, _ = main_cli("simulate", "--help")
    assert rc == 0
    assert "in [1, 200]" in out and "> 0" in out and "1 GiB" in out
    rc, out, _ = main_cli("frf", "--help")
    assert "in [0, 1e+09] N m s/rad" in out


def test_simulation_rate_is_the_plants_default():
    from mrdrive_cli import checks
    from mrdrive_core.plant import plant

    default = inspect.signature(plant.simulate).parameters["output_rate_hz"].default
    assert checks.SIMULATION_RATE_HZ == default


@pytest.mark.slow
def test_recover_a_recording_cut_by_sigkill(tmp_path, main_cli):
    """A child writing an MCAP is SIGKILLed; `mrdrive recover` makes the file
    one that rosbags (which refuses the cut file) opens, with every message
    mrdrive's reader finds in the cut file."""
    from rosbags.highlevel import AnyReader

    from mrdrive_core.io import mcaplog
    from tests.core.test_mcaplog import _run_child

    cut = tmp_path / "killed.mcap"
    rc, _ = _run_child(cut, signal.SIGKILL, run_s=0.6)
    assert rc == -signal.SIGKILL and not mcaplog.is_complete(cut)
    with pytest.raises(Exception):
        with AnyReader([cut]) as reader:
            list(reader.messages())
    n = len(list(mcaplog.read_messages(cut)))
    rc, out, err = cli("recover", cut, cwd=tmp_path)
    fixed = tmp_path / "killed.recovered.mcap"
    assert rc == 0 and out.strip() == str(fixed), err
    assert f"{n} messages up to the last complete chunk" in err
    with AnyReader([fixed]) as reader:
        assert sum(1 for _ in reader.messages()) == n
    # a complete file: nothing to do; in place (-o FILE): atomically replaced
    rc, _, err = main_cli("recover", fixed, cwd=tmp_path)
    assert rc == 0 and "nothing to recover" in err
    rc, _, err = main_cli("recover", cut, "-o", cut, cwd=tmp_path)
    assert rc == 0 and mcaplog.is_complete(cut) and len(list(mcaplog.read_messages(cut))) == n
    assert not list(tmp_path.glob(".*.tmp"))


def test_recover_reports_what_the_run_declared(tmp_path, main_cli):
    f = write_states(tmp_path / "cut.mcap", 1001, declared_s=1.0, cut_fraction=0.5)
    rc, _, err = main_cli("recover", f, "-o", tmp_path / "ok.mcap", cwd=tmp_path)
    assert rc == 0 and "s of states of the 1 s its run declared" in err
