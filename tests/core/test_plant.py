"""Coupled plant: closed-form cases, kernels, energy, hybrid vs FEM."""
import dataclasses

import numpy as np
import pytest

from mrdrive_core.plant import plant as pl
from mrdrive_core.analysis.measures import segment_stats
from mrdrive_core.model.lines import build_line
from mrdrive_core.plant.plant import Plant, simulate
from tests.core._plant_fixtures import (bank, const_motor, dc_motor, lumped_line,
                                        viscous_load)


# ---------------------------------------------------------------------------
# closed-form lumped cases (stand-in physics with known answers)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_two_disk_step_torque_closed_form(kernel):
    # T0 applied at t = 0 to disk 1 of an undamped two-disk line from rest:
    # spring torque T(t) = T0 I2/(I1+I2) (1 - cos w t), w^2 = k (1/I1 + 1/I2)
    I1, I2, k, T0 = 0.02, 0.05, 4e3, 10.0
    line = lumped_line([I1, I2], [k])
    p = Plant(None, line=line, dampers=bank(0), motor=const_motor(T0),
              load=viscous_load(0.0), kernel=kernel, dt=2e-5)
    res = simulate(None, duration_s=0.1 if kernel == "numba" else 0.02, plant=p,
                   output_rate_hz=5000, dt=2e-5)
    w = np.sqrt(k * (1 / I1 + 1 / I2))
    T_exact = T0 * I2 / (I1 + I2) * (1 - np.cos(w * res.t))
    np.testing.assert_allclose(res.segment_torques[:, 0], T_exact, atol=1e-6 * T0)
    # rigid-body motion: mean speed = T0 t / (I1 + I2)
    wmean = (I1 * res.sensor_speeds[:, 0] + I2 * res.sensor_speeds[:, 1]) / (I1 + I2)
    np.testing.assert_allclose(wmean, T0 * res.t / (I1 + I2), rtol=1e-9, atol=1e-12)


def test_single_disk_viscous_load_closed_form():
    # I w' = T0 - c w  ->  w = T0/c (1 - exp(-c t / I))
    I, c, T0 = 0.1, 0.2, 2.0
    p = Plant(None, line=lumped_line([I], []), dampers=bank(0), motor=const_motor(T0),
              load=viscous_load(c))
    res = simulate(None, duration_s=1.0, plant=p, output_rate_hz=100)
    np.testing.assert_allclose(res.sensor_speeds[:, 0],
                               T0 / c * (1 - np.exp(-c * res.t / I)), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.retarding_torque, c * res.sensor_speeds[:, 0], rtol=1e-12)


def _lumped_damped_plant(kernel):
    line = lumped_line([0.02, 0.01, 0.06], [3e4, 1e4], [0.5, 0.2], damper_nodes=(1, 2))
    return Plant(None, line=line,
                 dampers=bank(2, ring_inertia=0.008, k_max=4.0, lag_s=5e-3, yield_torque=0.5),
                 motor=dc_motor(V=50.0), load=viscous_load(0.05), kernel=kernel)


@pytest.mark.slow
def test_numba_and_numpy_kernels_agree_lumped():
    runs = {}
    for kern in ("numba", "numpy"):
        p = _lumped_damped_plant(kern)
        p.advance(0.01, [3.0, 1.0])
        p.advance(0.01, [0.5, 4.0])
        runs[kern] = (p.state, p.sample())
    np.testing.assert_allclose(runs["numba"][0], runs["numpy"][0], rtol=1e-10, atol=1e-10)
    a, b = runs["numba"][1], runs["numpy"][1]
    for f in ("segment_torques", "ring_speeds", "damper_torques", "k_effective"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-10, atol=1e-10)


def test_energy_balances_lumped_with_supply():
    p = _lumped_damped_plant("numba")
    p.advance(0.05, [2.0, 2.0])
    e = p.energy()
    mech = e["motor_work"] - e["load_work"] - e["stored"] - e["passive_dissipated"] \
        - e["damper_dissipated"]
    elec = e["electrical_input"] - e["electrical_stored"] - e["electrical_losses"] \
        - e["motor_work"]
    assert abs(mech) < 1e-8 * e["motor_work"]
    assert abs(elec) < 1e-8 * e["electrical_input"]
    assert e["damper_dissipated"] > 0 and e["passive_dissipated"] > 0


def test_simulate_calls_controller_every_period_and_clips():
    calls = []

    def ctrl(s):
        calls.append(s.t)
        return [10.0, -1.0]

    p = _lumped_damped_plant("numba")
    res = simulate(None, duration_s=0.02, controller=ctrl, control_period_s=1e-3,
                   output_rate_hz=4000, plant=p)
    np.testing.assert_allclose(calls, np.arange(20) * 1e-3, atol=1e-12)
    np.testing.assert_allclose(res.t, np.arange(81) / 4000, atol=1e-12)
    np.testing.assert_allclose(res.k_command[1:], [[4.0, 0.0]] * 80)
    lag = 5e-3
    np.testing.assert_allclose(res.k_effective[:, 0], 4.0 * (1 - np.exp(-res.t / lag)),
                               atol=1e-8)


def test_simulate_control_paths_agree():
    # outputs every 1 ms (control instants are output instants) and every
    # 2 ms (not): the same trajectory at the common instants
    def ctrl(s):
        return [1.0 + 0.5 * np.sin(200 * s.t), 4.0 * (s.t > 0.005)]

    r1 = simulate(None, duration_s=0.02, controller=ctrl, output_rate_hz=1000,
                  plant=_lumped_damped_plant("numba"))
    r2 = simulate(None, duration_s=0.02, controller=ctrl, output_rate_hz=500,
                  plant=_lumped_damped_plant("numba"))
    np.testing.assert_allclose(r2.t, r1.t[::2], atol=1e-12)
    np.testing.assert_allclose(r2.segment_torques, r1.segment_torques[::2], rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(r2.k_effective, r1.k_effective[::2], rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------
# the real rig, motor (eq. 11) and load (eq. 12)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def nominal():
    from mrdrive_core.model.rig import load_rig
    return load_rig("nominal")


@pytest.fixture(scope="module")
def lines(nominal):
    return {m: build_line(nominal, m) for m in ("hybrid", "fem")}


@pytest.mark.slow
@pytest.mark.parametrize("model", ["hybrid", "fem"])
def test_free_vibration_conserves_energy(nominal, lines, model):
    # no damping (C = 0, dampers off), no supply, no load: a free vibration
    # of the line (first three elastic modes, no rigid-body spin, so all of
    # the energy is vibration energy) conserves kinetic + potential energy
    import scipy.linalg
    line = dataclasses.replace(lines[model], C=np.zeros_like(lines[model].C))
    p = Plant(nominal, line=line, supply=False, load_on=False,
              dt=2e-5 if model == "hybrid" else None)
    w2, V = scipy.linalg.eigh(line.K, line.M)
    V = V / np.max(np.abs(V), axis=0)
    p.set_state(q=1e-3 * V[:, 1:4].sum(axis=1), qdot=2.0 * V[:, 1] - 1.0 * V[:, 2])
    e0 = p.energy()["stored"]
    p.advance(1.0, None)
    e1 = p.energy()
    assert e1["potential"] > 0.01 * e0                # still vibrating
    assert abs(e1["stored"] - e0) < 1e-3 * e0
    assert e1["passive_dissipated"] == 0.0 and e1["damper_dissipated"] == 0.0


@pytest.mark.parametrize("specialize", [False, True])
def test_energy_balance_with_supply(nominal, lines, specialize):
    # electrical input = magnetic energy + copper losses + motor work, and
    # motor work - load work = stored mechanical + dissipated (passive, MR);
    # specialize: the kernels compiled for this plant's structure
    p = Plant(nominal, line=lines["hybrid"], specialize=specialize)
    p.advance(0.3, None)
    p.advance(0.3, [2.0, 2.0])
    e = p.energy()
    elec = e["electrical_input"] - e["electrical_stored"] - e["electrical_losses"] \
        - e["motor_work"]
    mech = e["motor_work"] - e["load_work"] - e["stored"] - e["passive_dissipated"] \
        - e["damper_dissipated"]
    assert e["damper_dissipated"] > 0 and e["load_work"] > 0
    assert abs(elec) < 1e-6 * e["electrical_input"]
    assert abs(mech) < 1e-6 * e["motor_work"]


def test_numba_and_numpy_kernels_agree_real_physics(nominal, lines):
    st = {}
    for kern in ("numba", "numpy"):
        p = Plant(nominal, line=lines["hybrid"], kernel=kern)
        p.advance(0.01, [1.0, 3.0])
        p.advance(0.01, None)
        st[kern] = p.state
    scale = np.maximum(np.abs(st["numpy"]), 1e-6)
    np.testing.assert_allclose(st["numba"] / scale, st["numpy"] / scale, atol=1e-9)


def test_dt_convergence_through_load_jumps(nominal, lines):
    # the steps split at eq. 12's jumps keep RK4 convergent: halving dt
    # changes the segment torques by far less than 0.1 % RMS
    r = {dt: simulate(nominal, duration_s=0.8, plant=Plant(nominal, line=lines["hybrid"]),
                      dt=dt).segment_torques for dt in (1e-4, 5e-5)}
    d = np.sqrt(np.mean((r[1e-4] - r[5e-5]) ** 2, axis=0))
    assert np.all(d < 1e-3 * np.sqrt(np.mean(r[5e-5] ** 2, axis=0)))


def test_off_mode_leaves_rings_at_rest(nominal, lines):
    res = simulate(nominal, duration_s=0.2, plant=Plant(nominal, line=lines["hybrid"]))
    assert np.all(res.k_effective == 0.0) and np.all(res.ring_speeds == 0.0)
    assert np.all(res.damper_torques == 0.0)
    assert res.sensor_speeds[-1, 0] > 10.0          # the motor is running up
    stats = segment_stats(res, nominal.rated_torque_nm)
    assert set(stats) == set(res.segment_names)
    for s in stats.values():
        assert s["peak_over_mn"] >= s["rms_over_mn"] >= s["rms_dynamic_over_mn"] >= 0


@pytest.mark.slow
def test_hybrid_and_fem_time_histories_agree(nominal, lines):
    # the same 2 s start-up (run-up ~0.5 s, then steady operation) in both forms:
    # RMS difference of each named segment's torque < 5 % of its RMS
    res = {m: simulate(nominal, duration_s=2.0, plant=Plant(nominal, line=lines[m]))
           for m in ("hybrid", "fem")}
    res["lumped"] = simulate(nominal, duration_s=2.0,
                             plant=Plant(nominal, line=lines["fem"], fem_mass="lumped"))
    b = res["fem"].segment_torques
    for other, tol in (("hybrid", 0.05), ("lumped", 0.01)):
        a = res[other].segment_torques
        rel = np.sqrt(np.mean((a - b) ** 2, axis=0)) / np.sqrt(np.mean(b ** 2, axis=0))
        assert np.all(rel < tol), (other, dict(zip(res["fem"].segment_names, rel)))


@pytest.mark.slow
def test_simulate_command_json(capsys, tmp_path):
    import json

    from mrdrive_cli.__main__ import main
    assert main(["simulate", "--rig", "nominal", "--mode", "off", "--duration", "0.1",
                 "--json", "--plot", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["segments"]) == {"between_dampers", "overload_coupling", "brake_input"}
    for s in out["segments"].values():
        assert set(s) == {"peak_over_mn", "rms_over_mn", "rms_dynamic_over_mn"}
    assert out["settings"]["mode"] == "off" and out["settings"]["model"] == "hybrid"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["simulate_segments.png",
                                                          "simulate_torques.png"]
