"""`identify --from` on recordings made BY THE VIRTUAL RIG (issue 21, item 6
"Identification", and its "Checked by": an uncontrolled recording of the
virtual rig).

A HIDDEN perturbed rig (the lab's model rig with the shafts' stiffness
x1.08, the overload coupling's x0.92, the multi-disk couplings' x1.06,
every coupling dashpot x2.5 and the rings x0.75) is served by the virtual
rig (``mrdrive_sim.virtual_rig.VirtualRig``): its instruments are the rig
file's ``sensing`` section (2048-line encoders at the motor, both dampers
and the tool and on the rings, the torque meters built into coupling 1 and
coupling 2 with a 1 kHz bandwidth and 0.5 N m of noise).  The driver's UDP
backend (``mrdrive_driver.device.udp.UdpBackend``, the one the driver node
runs) talks to it over its loopback UDP transport: counts -> speeds, meter
torques, the coil currents of the commanded k.  They run in lockstep (the
rig stepped by the test one period per driver cycle, the graph's order:
state, command, next period), not in real time: a real-time 1 kHz rig on
this loaded machine overruns and loses periods.  The states are written as
the recorder writes them (``recordings.write_rig_run``).  Two start-ups:
off (k = 0 commanded) and passive (k = 3 N m s/rad held).

The fit starts from the unperturbed model rig and must recover f1-f3
within 1 %, zeta1 within 20 % and the ring inertia within 10 %, and the
updated rig must predict the semi-active and feedback reductions
(``closed_loop.compare``) of the hidden rig within 2 points.  Every truth
is the hidden rig's own (eigenvalues, its compare), and each check is one
the unfitted model rig fails.
"""
from __future__ import annotations

import json
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

from mrdrive_core.experiments.identification import from_log
from mrdrive_core.io import runlog
from mrdrive_core.model.rig import load_rig

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:          # run as a script (the docs' reproduction)
    sys.path.insert(0, str(ROOT))
from tests.core.recordings import write_rig_run  # noqa: E402
from tests.core.test_identify_from_log import (HIDDEN, HELD_K,  # noqa: E402
                                               identify_and_check, print_recordings)
from tests.timing import deadline  # noqa: E402

#: the lab's model rig: the bundled nominal rig seen through the rig's own
#: instruments (nominal_sensed's choice of encoders and meters), the meters'
#: noise 0.5 N m (2.3 % of Mn)
MODEL_RIG = """\
extends: nominal
name: lab_sensed
sensing:
  model: rig
  encoder_lines: 2048
  encoders: [motor, damper_1, damper_2, tool]
  torque_meters: [coupling_1, coupling_2]
  torque_noise_nm: 0.5
  torque_bandwidth_hz: 1000.0
  seed: 21
"""
DURATION_S = 1.0


def hidden_rig_file(directory: Path) -> tuple[Path, object, object]:
    """The model rig file and the hidden rig's file (the model's mapping
    with HIDDEN's factors); returns (hidden file, model rig, hidden rig)."""
    directory.mkdir(parents=True, exist_ok=True)
    model_file = directory / "lab_sensed.yaml"
    model_file.write_text(MODEL_RIG)
    model = load_rig(model_file)
    groups = [g for g in from_log.GROUPS if g.name in HIDDEN]
    hidden = from_log.apply_values(model, from_log.scaled_values(
        model, groups, [HIDDEN[g.name] for g in groups]))
    data = dict(hidden.data)
    data["name"] = "hidden"
    path = directory / "hidden.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, model, load_rig(path)


def record_virtual_rig(path: Path, rig_file: Path, k, mode: str,
                       duration_s: float = DURATION_S) -> Path:
    """One start-up of the virtual rig of ``rig_file`` read by the driver's
    UDP backend in lockstep with the commanded ``k`` [N m s/rad] held,
    written in the recorder's layout with the model rig's text as the run's
    rig (so ``identify --from`` fits the model rig, not the hidden one)."""
    from mrdrive_driver.device.udp import UdpBackend
    from mrdrive_sim import virtual_rig as vr

    rig = vr.VirtualRig(vr.RigConfig(rig=str(rig_file), port=0))
    period = rig.config.period_s
    host = UdpBackend(host="127.0.0.1", port=rig.address[1],
                      connect_timeout_s=deadline(60), link_timeout_s=deadline(60))
    now = [0.0]

    def step():
        rig.step(now[0])       # the rig's watchdog on the lockstep clock
        now[0] += period

    started: list = []
    try:
        th = threading.Thread(target=lambda: started.append(host.start()), daemon=True)
        th.start()
        import select
        assert select.select([rig.sock], [], [], deadline(60))[0], "no HELLO"
        step()                 # HELLO: the switch-on, INFO, the first MEASUREMENT
        th.join(deadline(60))
        assert started, "the UDP backend did not start"
        first: list = []       # the first read takes fresh frames only
        th = threading.Thread(target=lambda: first.append(host.read()), daemon=True)
        th.start()
        while th.is_alive():
            step()
            th.join(0.005)
        # the first read drops what came before it (frames stepped while it
        # waited may be among them): the record starts after it, and the
        # first command answers its first state (the rig's coils at 0 A
        # before it, as in the graph)
        step()
        samples = [host.read()]
        kk = np.asarray(k, dtype=float)
        while samples[-1].t < duration_s - 0.5 * period:
            host.write(kk)     # the command answering the state, as the driver sends it
            step()
            samples.append(host.read())
    finally:
        host.stop()
        rig.close()
    sc = samples[0].schema
    model_text = MODEL_RIG
    return write_rig_run(
        path, t=np.array([s.t for s in samples]), sensor_names=sc.sensor_names,
        sensor_speeds=np.array([s.sensor_speeds for s in samples]),
        segment_names=sc.segment_names,
        segment_torques=np.array([s.segment_torques for s in samples]),
        damper_names=sc.damper_names, k_held=kk, mode=mode,
        meta={"rig_name": "lab_sensed", "rig_yaml": model_text,
              "recorded_by": "virtual rig (lockstep) through the udp backend"})


def write_virtual_recordings(directory: Path) -> tuple[list, object, object]:
    """The hidden rig's off and passive start-ups from the virtual rig;
    returns ([off mcap, passive mcap], model rig, hidden rig)."""
    rig_file, model, hidden = hidden_rig_file(directory)
    paths = [record_virtual_rig(directory / "virtual_off.mcap", rig_file, (0.0, 0.0), "off"),
             record_virtual_rig(directory / "virtual_passive.mcap", rig_file, HELD_K,
                                "passive")]
    return paths, model, hidden


def test_a_sensed_log_is_accepted_with_its_coupling_meters(tmp_path):
    """A `sensing: model: rig` log names its meters after the couplings: the
    record takes them as coupling meters; a meter that is neither a segment
    nor a coupling is refused in one line naming it; a passive record's k
    applies from the state its first command answers."""
    rig = load_rig("nominal_sensed")
    n = 60
    t = (np.arange(n) + 4) * 1e-3          # the driver's first state 4 ms in
    enc = rig.sensing.encoders
    common = dict(t=t, sensor_names=enc, sensor_speeds=np.ones((n, len(enc))),
                  segment_torques=np.ones((n, 2)),
                  damper_names=[d.name for d in rig.dampers], k_held=HELD_K, mode="passive")
    path = write_rig_run(tmp_path / "s.mcap", segment_names=("coupling_1", "coupling_2"),
                         **common)
    rec = from_log.record_from_log(runlog.read_run(path), rig)
    assert rec.meter_names == ("coupling_1", "coupling_2")
    assert [from_log.meter_kind(rig, m) for m in rec.meter_names] == ["coupling"] * 2
    assert rec.sensor_names == enc and abs(rec.k_from_s - 0.004) < 1e-12
    bad = write_rig_run(tmp_path / "b.mcap", segment_names=("coupling_1", "shaft_a1"),
                        **common)
    with pytest.raises(from_log.RecordError, match="'shaft_a1' is neither a segment nor"):
        from_log.record_from_log(runlog.read_run(bad), rig, meters=("coupling_1", "shaft_a1"))
    late = write_rig_run(tmp_path / "l.mcap", segment_names=("coupling_1", "coupling_2"),
                         **{**common, "t": t + 0.05})
    with pytest.raises(from_log.RecordError, match="starts at 0.054"):
        from_log.record_from_log(runlog.read_run(late), rig)


@pytest.mark.slow
def test_virtual_rig_takes_its_instruments_from_the_rig_file(tmp_path):
    """The virtual rig's encoders, lines, meters, noise and seed are the rig
    file's sensing section; an explicit RigConfig value overrides one."""
    from mrdrive_sim import virtual_rig as vr

    rig_file, model, _ = hidden_rig_file(tmp_path)
    r = vr.VirtualRig(vr.RigConfig(rig=str(rig_file), port=0))
    try:
        spec = model.sensing
        assert r.info.encoder_names == spec.encoders + ("damper_1", "damper_2")
        assert r.config.encoder_lines == spec.encoder_lines == 2048
        assert r.config.torque_noise_nm == spec.torque_noise_nm == 0.5
        assert r.config.seed == 21 and r.info.torque_meter_names == spec.torque_meters
    finally:
        r.close()
    r = vr.VirtualRig(vr.RigConfig(rig=str(rig_file), port=0, encoder_lines=1024,
                                   torque_noise_nm=0.0))
    try:
        assert r.config.encoder_lines == 1024 and r.config.torque_noise_nm == 0.0
        assert r.config.ring_encoder_lines == 2048        # not overridden
    finally:
        r.close()
    # an ideal rig: the defaults, an encoder at every sensor
    r = vr.VirtualRig(vr.RigConfig(rig="nominal", port=0))
    try:
        assert r.config.encoders == tuple(s.name for s in load_rig("nominal").sensors)
        assert r.config.torque_meters == ("coupling_1", "coupling_2")
    finally:
        r.close()


@pytest.mark.slow
def test_fit_model_of_a_virtual_rig_recording(tmp_path):
    """The fit's re-simulation of the coupling meters and encoders (at the
    virtual rig's own values) matches a noise-free, finely quantised
    recording of the same rig: the measurement model is the same."""
    data = yaml.safe_load(MODEL_RIG)
    data["sensing"].update(torque_noise_nm=0.0, encoder_lines=1 << 20)
    rig_file = tmp_path / "fine.yaml"
    rig_file.write_text(yaml.safe_dump(data))
    rig = load_rig(rig_file)
    path = record_virtual_rig(tmp_path / "fine.mcap", rig_file, HELD_K, "passive",
                              duration_s=0.3)
    rec = from_log.record_from_log(runlog.read_run(path), rig)
    assert rec.meter_names == ("coupling_1", "coupling_2") and rec.mode == "passive"
    assert rec.t[0] > 0        # the driver's first state comes a few periods in
    T, W = from_log.simulate_record(rig, rec)
    rms = np.sqrt(np.mean(rec.torques ** 2, axis=0))
    err_T = np.sqrt(np.mean((T - rec.torques) ** 2, axis=0)) / rms
    err_W = np.sqrt(np.mean((W - rec.speeds) ** 2, axis=0)) / np.sqrt(
        np.mean(rec.speeds ** 2, axis=0))
    # the same model of the same rig, up to the encoders' 2**20-line counts
    assert np.all(err_T < 0.005), err_T
    assert np.all(err_W < 0.005), err_W
    # a wrong stiffness is visible: the check can fail
    stiff = from_log.apply_values(rig, {"shaft_defaults.G_pa": 1.1 * rig.data[
        "shaft_defaults"]["G_pa"]})
    T2, _ = from_log.simulate_record(stiff, rec)
    assert np.max(np.sqrt(np.mean((T2 - rec.torques) ** 2, axis=0)) / rms) > 0.05


@pytest.mark.slow
def test_identify_from_virtual_rig_recordings(tmp_path):
    paths, model, hidden = write_virtual_recordings(tmp_path)
    identify_and_check(paths, tmp_path / "updated.yaml", model, hidden, timeout=3600)


if __name__ == "__main__":
    # python tests/core/test_identify_virtual_rig.py DIR: write the model rig
    # file, the hidden rig file and the virtual rig's two recordings
    # (DIR/virtual_off.mcap, DIR/virtual_passive.mcap); print the hidden values;
    # ... DIR --check FIT.json NEW.yaml: the slow test's assertions
    # (``assert_identified``) on `identify --from ... --write NEW.yaml --json`'s
    # answer FIT.json for the rig files in DIR (docs/identification.md §9.2)
    out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else "virtual_hidden")
    if len(sys.argv) > 4 and sys.argv[2] == "--check":
        from tests.core.test_identify_from_log import assert_identified
        assert_identified(json.loads(Path(sys.argv[3]).read_text()),
                          load_rig(out_dir / "lab_sensed.yaml"),
                          load_rig(out_dir / "hidden.yaml"), load_rig(sys.argv[4]))
        print("the acceptance holds")
        sys.exit(0)
    print_recordings(*write_virtual_recordings(out_dir))
