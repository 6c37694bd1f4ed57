"""The Gymnasium environment ``mrdrive/Rig-v0`` (``mrdrive_core.envs``,
docs/gym.md) against the batch core it is built on: ``plant.ClosedLoop`` is
``simulate``'s loop, an episode of a law is its ``compare`` run to the bit,
the return is minus ``compare``'s dynamic RMS % of off, the API passes
Gymnasium's checker and its vector envs."""
from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import mrdrive_core.envs  # noqa: F401  (registers mrdrive/Rig-v0)
from mrdrive_core.envs import RIG_ENV_ID
from mrdrive_core.envs import baselines as B
from mrdrive_core.envs.rig import NOMINAL_DRAW, RESET_OPTIONS, RigEnv, Variations
from mrdrive_core.model.rig import load_rig
from mrdrive_core.plant import plant as pl



def test_import_registers_the_env_once():
    """Registration is the import's only work (no plant is built); bad
    keywords are named before anything is built."""
    import importlib

    spec = gymnasium.spec(RIG_ENV_ID)
    assert spec.entry_point == "mrdrive_core.envs.rig:RigEnv"
    importlib.reload(mrdrive_core.envs)                 # a second import registers nothing
    assert gymnasium.spec(RIG_ENV_ID) is spec
    with pytest.raises(ValueError, match="variations.damping"):
        Variations(damping=(3.0, 0.3))
    with pytest.raises(ValueError, match="variations.delay_s"):
        Variations(delay_s=-1.0)
    for kw, field in (({"action_every": 0}, "action_every"),
                      ({"load_phase": "x"}, "load_phase"),
                      ({"model": "exact"}, "model"),
                      ({"variations": "all"}, "variations"),
                      ({"render_mode": "human"}, "render_mode")):
        with pytest.raises(ValueError, match=f"^{field}: "):
            RigEnv("nominal", **kw)            # checked before anything is built


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


@pytest.fixture(scope="module")
def setup(rig):
    from mrdrive_core.control.controllers import control_setup
    return control_setup(rig)


@pytest.fixture(scope="module")
def env(rig):
    e = gymnasium.make(RIG_ENV_ID, rig=rig)
    yield e
    e.close()


@pytest.fixture(scope="module")
def comparison(rig, setup):
    """``compare``'s runs of the laws (computed here by the core)."""
    from mrdrive_core.envs.rig import OUTPUT_RATE_HZ
    from mrdrive_core.experiments.closed_loop import compare
    # at the episode's row rate (compare's default rows are every integrator
    # step, for the peaks; its RMS figures come from 2 kHz rows either way)
    return compare(rig, modes=("off", "passive", "semi-active", "feedback"), setup=setup,
                   output_rate_hz=OUTPUT_RATE_HZ)


# ---------------------------------------------------------------------------
# the step-wise entry point of the plant is simulate's loop
# ---------------------------------------------------------------------------
@pytest.mark.slow
def test_closed_loop_stepped_with_a_law_is_simulate_to_the_bit(rig, setup):
    k = np.asarray(setup.passive.k)
    ref = pl.simulate(rig, duration_s=0.05, controller=lambda s: k)
    run = pl.ClosedLoop(pl.Plant(rig), duration_s=0.05)
    steps = 0
    while not run.done:
        run.step(k)
        steps += 1
    assert steps == 50
    assert np.array_equal(run.trace().data, ref.data)
    assert run.trace().settings == ref.settings
    # one advance of several periods is the same as those periods one by one
    run3 = pl.ClosedLoop(pl.Plant(rig), duration_s=0.05)
    while not run3.done:
        run3.step(k, periods=3)      # 16 x 3 periods and the 2 left
    assert np.array_equal(run3.trace().data, ref.data)
    with pytest.raises(ValueError, match="done"):
        run3.step(k)


@pytest.mark.slow
def test_closed_loop_off_is_simulate_off(rig):
    ref = pl.simulate(rig, duration_s=0.02)
    run = pl.ClosedLoop(pl.Plant(rig), duration_s=0.02, controlled=False)
    run.run_off()
    assert run.done and np.array_equal(run.trace().data, ref.data)
    with pytest.raises(ValueError, match="run_off"):
        run.step(None)


# ---------------------------------------------------------------------------
# episodes of the core's laws are compare's runs; the return is the measure
# ---------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["passive", "semi-active", "feedback"])
def test_a_laws_episode_is_its_compare_run(env, setup, comparison, mode):
    ep = B.run_episode(env, B.make_policy(mode, env, setup=setup), seed=3,
                       options={"load_phase_rad": 0.0})
    expected = comparison.modes[mode].dynamic_percent_of_off
    assert np.array_equal(env.unwrapped.trace().data, comparison.traces[mode].data)
    assert ep["dynamic_percent_of_off"] == expected
    assert -ep["return"] == pytest.approx(expected, rel=0, abs=1e-9)
    assert ep["steps"] == 1000


@pytest.mark.slow
def test_a_schedule_replayed_as_actions_is_its_batch_run(rig, env):
    """The limit's baseline: an open-loop schedule of 5 ms intervals (here
    a random one) replayed at 1 ms is ``limit.run_schedule``'s run."""
    from types import SimpleNamespace

    from mrdrive_core.optimal.limit import run_schedule
    rng = np.random.default_rng(4)
    times = 0.005 * np.arange(200)
    K = rng.uniform(env.unwrapped.k_min, env.unwrapped.k_max, size=(200, 2))
    sched = SimpleNamespace(times=times, k=K, interval_s=0.005)
    ep = B.run_episode(env, B.make_policy("limit", env, limit=sched), seed=0,
                       options={"load_phase_rad": 0.0})
    ref = run_schedule(rig, times, K)
    assert np.array_equal(env.unwrapped.trace().data, ref.data)
    assert -ep["return"] == pytest.approx(ep["dynamic_percent_of_off"], rel=0, abs=1e-9)


@pytest.mark.slow
def test_passive_return_reproduces_compares_passive_figure(env, setup, comparison):
    """The issue's test: the passive law's return is minus compare's figure."""
    k = np.asarray(setup.passive.k, dtype=float)
    env.reset(seed=0, options={"load_phase_rad": 0.0})
    total, done = 0.0, False
    while not done:
        _, r, terminated, truncated, info = env.step(k)
        total += r
        done = terminated or truncated
    assert terminated and not truncated
    assert -total == pytest.approx(comparison.modes["passive"].dynamic_percent_of_off,
                                   rel=0, abs=1e-9)
    assert info["dynamic_percent_of_off"] == comparison.modes["passive"].dynamic_percent_of_off


@pytest.mark.slow
def test_rewards_are_the_negative_increments_of_the_running_measure(env):
    """Any policy: the partial sums of the reward are minus the running
    estimate, the whole sum minus the exact figure (the map of docs/gym.md)."""
    env.action_space.seed(7)
    _, draw = env.reset(seed=11)
    assert 0.0 <= draw["load_phase_rad"] < 2 * math.pi
    total, done, runs = 0.0, False, []
    while not done:
        _, r, terminated, _, info = env.step(env.action_space.sample())
        total += r
        if not terminated:
            runs.append((total, info["running_percent_of_off"]))
        done = terminated
    for partial, running in runs[::97]:
        assert partial == pytest.approx(-running, rel=0, abs=1e-9)
    assert runs[-1][1] > 0.0
    assert total == pytest.approx(-info["dynamic_percent_of_off"], rel=0, abs=1e-9)
    # the figure is the core's measure of the episode's record against its own off run
    assert info["dynamic_percent_of_off"] == env.unwrapped.summary()["dynamic_percent_of_off"]


# ---------------------------------------------------------------------------
# reset: the draws, reproducible
# ---------------------------------------------------------------------------
@pytest.mark.slow
def test_reset_draws_the_load_phase_reproducibly(env):
    a, da = env.reset(seed=21)
    b, db = env.reset(seed=21)
    c, dc = env.reset(seed=22)
    assert da == db and np.array_equal(a, b)
    assert dc["load_phase_rad"] != da["load_phase_rad"]
    assert da["stiffness"] == 1.0 and da["damping"] == 1.0 and da["delay_steps"] == 0
    # another phase is another run of the same rig: the same action gives other torques
    k = env.unwrapped.k_max
    env.reset(seed=21)
    for _ in range(300):
        env.step(k)
    ta = env.unwrapped.trace().segment_torques
    env.reset(seed=22)
    for _ in range(300):
        env.step(k)
    assert not np.allclose(env.unwrapped.trace().segment_torques, ta)


@pytest.mark.slow
def test_reset_with_variations_draws_within_the_robustness_cases(rig):
    e = RigEnv(rig, variations=True)
    v = Variations()
    assert v.stiffness == (0.8, 1.2) and v.damping == (0.3, 3.0) and v.delay_s == 0.005
    draws = [e.reset(seed=s)[1] for s in range(3)]
    assert draws == [e.reset(seed=s)[1] for s in range(3)]
    for d in draws:
        assert 0.8 <= d["stiffness"] <= 1.2 and 0.3 <= d["damping"] <= 3.0
        assert 0 <= d["delay_steps"] <= 5 and d["encoder_seed"] >= 0
    assert len({d["stiffness"] for d in draws}) == 3
    # the drawn factors are the plant's: its line's stiffness and damping matrices scaled
    e.reset(seed=0)
    d = draws[0]
    plant = e._run.plant
    assert np.allclose(plant.line.K, e._line.K * d["stiffness"], rtol=1e-12, atol=0)
    assert np.allclose(plant.line.C, e._line.C * d["damping"], rtol=1e-12, atol=0)


@pytest.mark.slow
def test_variations_delay_and_encoder_act_on_commands_and_speeds_only(rig, setup):
    """With the model factors at 1 the encoder changes only what is observed
    and the delay only when commands arrive (k_min before the first)."""
    k = np.asarray(setup.passive.k, dtype=float)
    plain = RigEnv(rig, load_phase=0.0)
    plain.reset(seed=0)
    noisy = RigEnv(rig, load_phase=0.0, variations=True)
    noisy.reset(seed=0, options={"stiffness": 1.0, "damping": 1.0, "delay_steps": 0})
    for _ in range(40):
        o1, *_ = plain.step(k)
        o2, *_ = noisy.step(k)
    assert np.array_equal(plain.trace().data, noisy.trace().data)
    assert o1[0] == o2[0] and not np.array_equal(o1[1:], o2[1:])
    enc = noisy._encoder                   # 2048 counts/rev read every 1 ms: 3.07 rad/s a count
    count = enc.step / enc.T
    assert np.all(np.abs(o1[1:] - o2[1:]) <= 2 * count + 10 * enc.noise * np.abs(o1[1:]))
    # the nominal draw switches every variation off: the plain env's episode
    noisy.reset(seed=0, options=NOMINAL_DRAW)
    for _ in range(40):
        o3, *_ = noisy.step(k)
    assert np.array_equal(o3, o1) and np.array_equal(plain.trace().data, noisy.trace().data)
    noisy.reset(seed=0, options={"stiffness": 1.0, "damping": 1.0, "delay_steps": 3})
    for _ in range(5):
        noisy.step(k)
    kc = noisy.trace().k_command
    rows = 2                                          # two rows per 1 ms period
    assert np.array_equal(kc[1:1 + 3 * rows], np.tile(noisy.k_min, (3 * rows, 1)))
    assert np.array_equal(kc[1 + 3 * rows], k)


@pytest.mark.slow
def test_reset_options_and_bad_input_are_named(env):
    _, d = env.reset(seed=1, options={"load_phase_rad": 1.25})
    assert d["load_phase_rad"] == 1.25
    with pytest.raises(ValueError, match="unknown 'phase'"):
        env.reset(options={"phase": 1.0})
    with pytest.raises(ValueError, match="stiffness"):
        env.reset(options={"stiffness": -1.0})
    assert set(RESET_OPTIONS) == {"load_phase_rad", "stiffness", "damping", "delay_steps",
                                  "encoder_seed"}
    with pytest.raises(ValueError, match="delay_steps: a whole number >= 0"):
        env.reset(options={"delay_steps": 1.5})
    env.reset(seed=1)
    with pytest.raises(ValueError, match="action: need 2 finite k"):
        env.step(np.array([1.0, float("nan")]))
    with pytest.raises(ValueError, match="action: need 2"):
        env.step(np.ones(3))


@pytest.mark.slow
def test_observation_is_what_the_rig_measures(rig, setup):
    e = RigEnv(rig, torque_meters=True, action_every=5, load_phase=0.0)
    obs, _ = e.reset(seed=0)
    sc = e._run.plant.schema
    assert e.observation_names[0] == "t"
    assert len(obs) == 1 + len(sc.sensor_names) + len(sc.damper_names) + len(sc.segment_names)
    assert e.observation_space.contains(obs)
    k = np.asarray(setup.passive.k, dtype=float)
    steps = 0
    done = False
    while not done:
        obs, _, done, _, info = e.step(k)
        steps += 1
    assert steps == 200 and obs[0] == pytest.approx(1.0, abs=1e-9)
    s = e.sample()
    assert np.array_equal(obs[1:], np.concatenate([s.sensor_speeds, s.ring_speeds,
                                                   s.segment_torques]))
    # a command every 5 periods with a constant k is the passive run itself
    from mrdrive_core.experiments.closed_loop import run_mode
    ref, _ = run_mode(rig, "passive", setup=setup)
    assert np.array_equal(e.trace().data, ref.data)


# ---------------------------------------------------------------------------
# Gymnasium's checker and vector envs
# ---------------------------------------------------------------------------
@pytest.mark.slow
def test_passes_gymnasiums_env_checker(env):
    from gymnasium.utils.env_checker import check_env
    check_env(env.unwrapped, skip_render_check=True)
    check_env(gymnasium.make(RIG_ENV_ID, rig="nominal", torque_meters=True).unwrapped,
              skip_render_check=True)


@pytest.mark.slow
def test_the_module_path_form_of_the_id_makes_it(rig):
    e = gymnasium.make("mrdrive_core.envs:mrdrive/Rig-v0", rig=rig)
    assert isinstance(e.unwrapped, RigEnv)


def _vector_rollout(venv, steps: int = 4):
    obs, draws = venv.reset(seed=[5, 6])
    out = [obs]
    k = np.tile(venv.single_action_space.high, (2, 1))
    for _ in range(steps):
        obs, r, term, trunc, info = venv.step(k)
        out.append(obs)
        assert r.shape == (2,) and not term.any() and not trunc.any()
    return np.array(out), info, draws


@pytest.mark.slow
def test_sync_and_async_vector_envs_agree(env):
    env.reset(seed=0)                      # kernels compiled here: the forked workers inherit them
    make = [lambda: gymnasium.make(RIG_ENV_ID, rig="nominal")] * 2
    sync = gymnasium.vector.SyncVectorEnv(make)
    try:
        a, info, draws = _vector_rollout(sync)
    finally:
        sync.close()
    asy = gymnasium.vector.AsyncVectorEnv(make, context="fork")
    try:
        b, _, draws_b = _vector_rollout(asy)
    finally:
        asy.close()
    assert a.shape == (5, 2, len(env.unwrapped.observation_names))
    assert np.array_equal(a, b)
    assert np.array_equal(draws["load_phase_rad"], draws_b["load_phase_rad"])
    assert draws["load_phase_rad"][0] != draws["load_phase_rad"][1]   # other seeds, phases
    assert "running_percent_of_off" in info


@pytest.mark.slow
def test_gym_baselines_command_prints_one_json_object(capsys, env):
    """``scripts/mrdrive gym-baselines --json``: one object, a row per
    baseline, the return minus the figure; the limit row says why it is empty."""
    import json

    from mrdrive_cli.__main__ import main
    assert main(["gym-baselines", "--seeds", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = {r["baseline"]: r for r in out["rows"]}
    assert list(rows) == list(B.BASELINES) and out["off"]["return"] == -100.0
    for name in ("random", "k_min", "passive", "semi-active", "feedback"):
        r = rows[name]
        assert r["return_phase0"] == pytest.approx(-r["dynamic_percent_of_off_phase0"], abs=1e-9)
    assert 0 < rows["passive"]["dynamic_percent_of_off_phase0"] < 100
    if rows["limit"]["return_phase0"] is None:
        assert "--limit" in rows["limit"]["note"]
    with pytest.raises(SystemExit) as exc:
        main(["gym-baselines", "--seeds", "101"])
    assert exc.value.code == 2 and "a whole number in [0, 100]" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# the opt-in larger integration step
# ---------------------------------------------------------------------------
def test_integration_step_is_checked_and_named(rig):
    """A step that is no number, does not divide the output period or
    exceeds the plant's RK4 stability limit is refused, naming the field."""
    from mrdrive_core.envs.rig import STEP_FAST_S

    for bad, why in (("fast", "None or a step"), (0.0, "None or a step"),
                     (3e-4, "dividing the 0.5 ms output period"),
                     (2.5e-4, "RK4 stability limit")):
        with pytest.raises(ValueError, match=f"^integration_step_s: .*{why}"):
            RigEnv(rig, integration_step_s=bad)
    assert STEP_FAST_S < pl.Plant(rig).dt_stable


@pytest.mark.slow
def test_a_larger_step_keeps_the_return_map_and_the_figure(rig, setup):
    """With ``integration_step_s`` the episode is integrated at that step
    (its uncontrolled reference too), the return is still minus its
    dynamic RMS % of off, and the figure is the default step's within the
    0.05 percentage points docs/gym.md promises for ``STEP_FAST_S`` (the
    step is 1/6 ms instead of 0.1 ms: not the same run to the bit)."""
    from mrdrive_core.envs.rig import STEP_FAST_S

    k = np.asarray(setup.passive.k, dtype=float)
    got = {}
    for h in (None, STEP_FAST_S):
        e = RigEnv(rig, load_phase=0.0, integration_step_s=h)
        ep = B.run_episode(e, lambda obs: k, seed=0)
        assert ep["return"] == pytest.approx(-ep["dynamic_percent_of_off"], rel=0, abs=1e-9)
        assert e.trace().settings["dt_s"] == pytest.approx(h or 1e-4, rel=1e-12)
        got[h] = ep["dynamic_percent_of_off"]
    assert got[STEP_FAST_S] != got[None]
    assert got[STEP_FAST_S] == pytest.approx(got[None], rel=0, abs=0.05)
