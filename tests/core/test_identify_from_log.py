"""`identify --from`: model updating from a rig's recording (issue 21, items 5
and 6 "Identification").

A HIDDEN perturbed rig (stiffnesses +-10 %, line damping x2.5, ring inertia
-25 %) runs a passive start-up (both dampers held at one k) in the batch
core with its full line (every mode to 1500 Hz) at 10 kHz.  What a rig
records is written as the recorder does (``recordings.write_rig_run``):
2048-line encoders (angle quantised to 2 pi / 8192, speed = count
difference over the 1 ms control period) at the motor and the brake, two
torque meters (the multi-disk couplings) with Gaussian noise, the commands;
every model-only field NaN.  The fit starts from the unperturbed model rig
and must recover f1-f3 within 1 %, zeta1 within 20 % and the ring inertia
within 10 %, and the updated rig must predict the semi-active and feedback
reductions (``closed_loop.compare``) of the hidden rig within 2 points.
The true values come from the hidden rig itself (eigenvalues), not from our
output.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mrdrive_core.experiments.identification import from_log
from mrdrive_core.experiments.identification import unknowns
from mrdrive_core.io import runlog
from mrdrive_core.model import sensing
from mrdrive_core.model.rig import load_rig

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:          # run as a script (the docs' reproduction)
    sys.path.insert(0, str(ROOT))
from tests.core.recordings import write_rig_run  # noqa: E402

#: the lab's model rig file: the bundled nominal rig with a segment at each
#: torque meter (coupling 1's meter on the damper side of coupling 1; coupling
#: 2's is the brake-input segment next to coupling 2)
MODEL_RIG = """\
extends: nominal
segments:
  - {name: between_dampers, at: shaft_between_dampers, fraction: 0.5, stress_concentration: 1.4}
  - {name: overload_coupling, at: shaft_b, fraction: 0.9, stress_concentration: 1.8}
  - {name: brake_input, at: brake_input_shaft, fraction: 0.5, stress_concentration: 1.6}
  - {name: coupling_1_meter, at: shaft_a1, fraction: 0.1, stress_concentration: 1.0}
"""
METERS = ("coupling_1_meter", "brake_input")
ENCODERS = ("motor", "tool")
#: the hidden rig's factors on the model's values
HIDDEN = {"k_shafts": 1.08, "k_overload": 0.92, "k_couplings": 1.06,
          "d_overload": 2.5, "d_couplings": 2.5, "ring_inertia": 0.75}
HELD_K = (3.0, 3.0)          # passive start-up: both coils at one constant current
ENCODER_LINES = 2048
METER_NOISE_NM = 0.5         # torque meter noise, 1 sigma [N m] (2.3 % of Mn)
PERIOD_S = 1e-3
FINE_HZ = 10000.0
DURATION_S = 1.0


def cli(*args, timeout=600):
    """`python -m mrdrive_cli ARGS` (the source tree's CLI and core first);
    the CompletedProcess.  ``timeout`` on a quiet machine, scaled
    (tests/timing.py)."""
    import os
    from tests.timing import deadline

    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT / "scripts"), str(ROOT / "src" / "mrdrive_core"),
                                       e.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "mrdrive_cli", *map(str, args)], env=e,
                          capture_output=True, text=True, timeout=deadline(timeout))


def encoder_speeds(t_fine, w_fine, period_s, lines=ENCODER_LINES):
    """Speeds [rad/s] an incremental encoder of ``lines`` lines (x4 decoding)
    gives every ``period_s``: the angle (trapezoid of the fine speeds) as
    counts (``model.sensing.encoder_count``), speed = count difference over
    the period (``model.sensing.count_speed``; 0 at t = 0)."""
    dt = t_fine[1] - t_fine[0]
    theta = np.concatenate([np.zeros((1, w_fine.shape[1])),
                            np.cumsum(0.5 * (w_fine[1:] + w_fine[:-1]) * dt, axis=0)])
    step = int(round(period_s / dt))
    counts = sensing.encoder_count(theta[::step], lines)
    speed = np.zeros(counts.shape)
    speed[1:] = sensing.count_speed(counts[1:], counts[:-1], lines, period_s)
    return speed


def meter_torques(T, sigma_nm, seed, period_s=PERIOD_S, bandwidth_hz=math.inf):
    """Torque-meter readings [N m] of the torques T (n, n_m), one row per
    period: ``model.sensing.TorqueMeters`` (its first-order low-pass of
    ``bandwidth_hz``, none by default, plus Gaussian noise of ``sigma_nm``)."""
    meters = sensing.TorqueMeters(T.shape[1], bandwidth_hz, sigma_nm, seed, period_s)
    return np.array([meters.update(row) for row in T])


def hidden_rig(model):
    groups = [g for g in from_log.GROUPS if g.name in HIDDEN]
    return from_log.apply_values(model, from_log.scaled_values(
        model, groups, [HIDDEN[g.name] for g in groups]))


def write_hidden_recording(directory: Path, seed: int = 21) -> tuple[list, object, object]:
    """The model rig file and two recordings of the hidden rig, an off
    (k = 0) and a passive start-up (k = HELD_K); returns ([off mcap,
    passive mcap], model rig, hidden rig)."""
    directory.mkdir(parents=True, exist_ok=True)
    rig_file = directory / "lab_model.yaml"
    rig_file.write_text(MODEL_RIG)
    model = load_rig(rig_file)
    hidden = hidden_rig(model)
    paths = [write_start_up(directory / "hidden_off.mcap", hidden, model, rig_file, (0.0, 0.0),
                            "off", seed),
             write_start_up(directory / "hidden_passive.mcap", hidden, model, rig_file,
                            HELD_K, "passive", seed + 1)]
    return paths, model, hidden


def write_start_up(path, hidden, model, rig_file, k, mode, seed):
    """One start-up of the hidden rig with the dampers held at k, recorded
    through the encoder and meter models."""
    tr = unknowns.held_k_run(hidden, k, DURATION_S, output_rate_hz=FINE_HZ)
    step = int(round(PERIOD_S * FINE_HZ))
    sens = list(tr.sensor_names)
    segs = list(tr.segment_names)
    w_fine = np.asarray(tr.sensor_speeds)[:, [sens.index(s) for s in ENCODERS]]
    speeds = encoder_speeds(np.asarray(tr.t), w_fine, PERIOD_S)
    T = np.asarray(tr.segment_torques)[::step][:, [segs.index(m) for m in METERS]]
    torques = meter_torques(T, METER_NOISE_NM, seed)
    t = np.asarray(tr.t)[::step]
    return write_rig_run(path, t=t, sensor_names=ENCODERS,
                         sensor_speeds=speeds, segment_names=METERS, segment_torques=torques,
                         damper_names=[d.name for d in model.dampers], k_held=k, mode=mode,
                         meta={"rig_name": "lab_model", "rig_file": str(rig_file),
                               "rig_yaml": MODEL_RIG})


def test_encoder_function_against_closed_form():
    """A constant speed reads as the count-quantised speed: within one count
    per period of the truth, and exact on average."""
    t = np.arange(0, 0.1 + 1e-12, 1e-4)
    w = np.full((len(t), 1), 100.0)
    s = encoder_speeds(t, w, 1e-3)[1:, 0]
    res = 2 * math.pi / (4 * ENCODER_LINES) / 1e-3
    assert np.all(np.abs(s - 100.0) <= res + 1e-9)
    assert abs(np.mean(s) - 100.0) < res / 10 * 100 / len(s) + res / len(s) * 2


def test_bad_recording_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "not.mcap"
    bad.write_bytes(b"not an mcap file")
    out = cli("identify", "--from", bad, "--json")
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "--from" in out.stderr
    out = cli("identify", "--from", bad, "--write")
    assert out.returncode == 2 and "--write" in out.stderr


def test_record_reads_only_what_a_rig_measures(tmp_path):
    """The model-only fields are NaN in the file; the record holds the
    meters, the encoders and the held k only, all finite."""
    rig_file = tmp_path / "lab_model.yaml"
    rig_file.write_text(MODEL_RIG)
    model = load_rig(rig_file)
    n = 60
    t = np.arange(n) * PERIOD_S
    path = write_rig_run(tmp_path / "r.mcap", t=t, sensor_names=ENCODERS,
                         sensor_speeds=np.ones((n, 2)), segment_names=METERS,
                         segment_torques=np.ones((n, 2)),
                         damper_names=[d.name for d in model.dampers], k_held=HELD_K,
                         mode="passive", meta={"rig_file": str(rig_file)})
    log = runlog.read_run(path)
    assert np.all(np.isnan(log.damper_torques)) and np.isnan(log.motor_torque).all()
    rec = from_log.record_from_log(log, model)
    assert rec.meter_names == METERS and rec.sensor_names == ENCODERS
    assert rec.mode == "passive" and np.allclose(rec.k_held, HELD_K)
    assert np.isfinite(rec.torques).all() and np.isfinite(rec.speeds).all()


@pytest.mark.slow
def test_identify_from_recording_of_hidden_rig(tmp_path):
    paths, model, hidden = write_hidden_recording(tmp_path)
    identify_and_check(paths, tmp_path / "updated.yaml", model, hidden)


def identify_and_check(paths, new: Path, model, hidden, timeout: float = 3000) -> None:
    """`identify --from P1 --from P2 --write NEW --json`, then
    ``assert_identified`` on its answer."""
    args = [a for p in paths for a in ("--from", p)]
    out = cli("identify", *args, "--write", new, "--json", timeout=timeout)
    assert out.returncode == 0, out.stderr
    assert "updated from the recording" in new.read_text()
    assert_identified(json.loads(out.stdout), model, hidden, load_rig(new))


def assert_identified(res: dict, model, hidden, updated) -> None:
    """Issue 21's acceptance of the fit ``res`` (``identify --from --json``)
    of recordings of ``hidden`` started from ``model``: f1-f3 within 1 %,
    zeta1 within 20 %, the ring inertia within 10 %, the updated rig file
    ``updated`` holding it, and the semi-active and feedback reductions
    within 2 points of the hidden rig's.  Each check is one the model rig
    alone fails, so every assertion can fail."""
    fitted = {f["name"]: f for f in res["fitted"]}
    assert all(len(f["bound_2sigma"]) == 2 for f in res["fitted"])
    assert res["residual"]["rms_relative"] < res["initial_residual"]["rms_relative"]
    truth = from_log.modal_figures(hidden)
    prior = from_log.modal_figures(model)
    for k in ("f1_hz", "f2_hz", "f3_hz"):
        # the start is off by more than the tolerance, so the test can fail
        assert abs(prior[k] / truth[k] - 1) > 0.01
        assert abs(fitted[k]["value"] / truth[k] - 1) < 0.01, (k, fitted[k], truth[k])
    assert abs(prior["zeta1"] / truth["zeta1"] - 1) > 0.2
    assert abs(fitted["zeta1"]["value"] / truth["zeta1"] - 1) < 0.20
    J_true = from_log.ring_inertia(hidden)
    assert abs(from_log.ring_inertia(model) / J_true - 1) > 0.1
    assert abs(fitted["ring_inertia"]["value"] / J_true - 1) < 0.10
    # the written file is a valid rig file holding the fitted values
    assert abs(from_log.ring_inertia(updated) - fitted["ring_inertia"]["value"]) < 1e-9
    # the prediction: the controlled reductions of the hidden rig, on the
    # paper's three segments (the bundled nominal rig's)
    got = predicted_reductions(res["values"])
    want = predicted_reductions(None, hidden=True)
    before = predicted_reductions(None)
    for m in ("semi-active", "feedback"):
        assert abs(before[m] - want[m]) > 2.0        # the model rig alone misses them
        assert abs(got[m] - want[m]) < 2.0, (m, got[m], want[m])


def predicted_reductions(values: dict | None, hidden: bool = False) -> dict:
    """{mode: dynamic % of off} of ``closed_loop.compare`` on the bundled
    nominal rig (the paper's three segments) with the fitted ``values``
    {path: value}, or the hidden rig's (``hidden``), or the model's (neither)."""
    from mrdrive_core.experiments import closed_loop

    nominal = load_rig("nominal")
    if hidden:
        gs = [g for g in from_log.GROUPS if g.name in HIDDEN]
        rig = from_log.apply_values(nominal, from_log.scaled_values(
            nominal, gs, [HIDDEN[g.name] for g in gs]))
    else:
        rig = from_log.apply_values(nominal, values or {})
    c = closed_loop.compare(rig, modes=("off", "passive", "semi-active", "feedback"))
    return {m: float(v.dynamic_percent_of_off) for m, v in c.modes.items()}


def print_recordings(mcaps, model, hidden) -> None:
    """The recordings written and the hidden and model rigs' values, as JSON."""
    print(json.dumps({"recordings": [str(m) for m in mcaps],
                      "hidden": from_log.modal_figures(hidden),
                      "hidden_ring_inertia_kgm2": from_log.ring_inertia(hidden),
                      "model": from_log.modal_figures(model),
                      "model_ring_inertia_kgm2": from_log.ring_inertia(model)}, indent=1))


if __name__ == "__main__":
    # python tests/core/test_identify_from_log.py DIR: write the hidden rig's
    # recordings (DIR/hidden_off.mcap, DIR/hidden_passive.mcap) and the model
    # rig file (DIR/lab_model.yaml), print the hidden values;
    # ... DIR --predict FIT.json: the reductions predicted by the fit of
    # `identify --from ... --json` (FIT.json), the hidden rig's and the
    # model's (docs/identification.md §9)
    out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else "hidden_rig")
    if len(sys.argv) > 3 and sys.argv[2] == "--predict":
        fit_values = json.loads(Path(sys.argv[3]).read_text())["values"]
        print(json.dumps({"fitted": predicted_reductions(fit_values),
                          "hidden": predicted_reductions(None, hidden=True),
                          "model": predicted_reductions(None)}, indent=1))
        sys.exit(0)
    print_recordings(*write_hidden_recording(out_dir))
