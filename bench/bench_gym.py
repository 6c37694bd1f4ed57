"""Speed of the Gymnasium environment ``mrdrive/Rig-v0`` (docs/gym.md).

Single-threaded: the env made by ``gymnasium.make`` (its wrappers
included), one episode (the 1 s window, one action per 1 ms control period)
stepped with a constant action (eq. 10's passive k), best of ``--repeat``;
beside it, in the same run: the same loop through ``plant.simulate`` with a
constant controller (the batch core's loop, no env; its plant built once
and reset, as the env's), the same 1000 control periods through the
dispatcher call of the compiled ``advance`` that the plant made before
issue 23's speed-up (numba resolving the ~30 argument types per call: the
old crossing, with today's kernel), the kernel alone (the 1 s in one
``advance``: the floor of any per-period loop), and the cost of ``reset``
with a new load phase (a plant and its uncontrolled reference run built)
and with a phase seen before (kept).  Prints simulated seconds per wall
second ("x real time") and per CPU second (``time.process_time``), as a
table or one JSON object whose ``headline`` is the env's figure against
issue 23's goal of >= 20x real time.  On a shared machine the wall figures
depend on the load (printed: the 1-min load average at the start and the
end): the CPU figures less.

``--fast``: also the opt-in ``integration_step_s=STEP_FAST_S`` (1/6 ms, the
default 0.1 ms): its steps' speed and its error against the default, the
dynamic RMS % of off of the baselines at ``NOMINAL_DRAW`` (each run
against the uncontrolled reference of its own step) and the largest
difference of the segment torques over the episode [N m].

Run: ``python bench/bench_gym.py [--rig nominal] [--repeat 5] [--fast] [--json]``
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "mrdrive_core"))


def _best(fn, repeat: int):
    wall = cpu = float("inf")
    for _ in range(repeat):
        a, b = time.perf_counter(), time.process_time()
        fn()
        wall, cpu = min(wall, time.perf_counter() - a), min(cpu, time.process_time() - b)
    return wall, cpu


def _env_steps(env, k, window_s: float, repeat: int) -> dict:
    """x real time (wall, CPU) and us per step of one episode of ``env``
    stepped with ``k``, best of ``repeat``, the cost of ``reset`` taken off."""
    env.reset(seed=0)
    env.step(k)                           # compiled, the reference run cached

    def episode():
        env.reset(seed=0)
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(k)
            done = term or trunc

    n = int(round(window_s / env.unwrapped.step_s))
    wall, cpu = _best(episode, repeat)
    reset_wall, reset_cpu = _best(lambda: env.reset(seed=0), repeat)
    wall, cpu = wall - reset_wall, cpu - reset_cpu           # the steps only
    return {"x_real_time_wall": window_s / wall, "x_real_time_cpu": window_s / cpu,
            "us_per_step": 1e6 * wall / n, "reset_kept_s": reset_wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="nominal")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fast", action="store_true",
                    help="also the opt-in integration_step_s=STEP_FAST_S: speed and error")
    a = ap.parse_args(argv)

    import gymnasium
    import numpy as np

    import mrdrive_core.envs  # noqa: F401  (registers mrdrive/Rig-v0)
    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.envs.rig import NOMINAL_DRAW, STEP_FAST_S, WINDOW_S
    from mrdrive_core.plant import plant as pl

    env = gymnasium.make("mrdrive/Rig-v0", rig=a.rig, load_phase=0.0)
    rig = env.unwrapped.rig
    k = np.asarray(control_setup(rig).passive.k, dtype=float)
    plant = pl.Plant(rig)
    dt0 = plant.dt

    def batch():
        plant.reset()
        plant.dt = dt0
        pl.simulate(rig, duration_s=WINDOW_S, controller=lambda s: k, plant=plant)

    kern = plant._kern
    rows = np.zeros((1, plant.schema.n_columns))
    n_ctrl = int(round(WINDOW_S / 1e-3))
    per = int(round(1e-3 / dt0))

    def dispatcher():       # the crossing before: numba's type resolution per call
        plant.reset()
        plant.command(k)
        for i in range(n_ctrl):
            plant.command(k)
            kern.advance(plant._y, 0.0, i * per, dt0, per, rows, 0, 0, 0, plant._kcmd,
                         plant.params, plant._work)

    def kernel_alone():
        plant.reset()
        plant.command(k)
        kern.advance(plant._y, 0.0, 0, dt0, n_ctrl * per, rows, 0, 0, 0, plant._kcmd,
                     plant.params, plant._work)

    def reset_new():
        env.reset(seed=0, options={"load_phase_rad": float(np.random.uniform(0.1, 6.2))})

    batch()
    dispatcher()
    out = {"rig": rig.name, "load": os.getloadavg()[0], "window_s": WINDOW_S,
           "steps_per_episode": int(round(WINDOW_S / env.unwrapped.step_s)),
           "repeat": a.repeat, "integration_step_s": dt0}
    out["env_steps"] = _env_steps(env, k, WINDOW_S, a.repeat)
    out["reset_kept_s"] = out["env_steps"].pop("reset_kept_s")
    wall, cpu = _best(batch, a.repeat)
    out["batch_simulate"] = {"x_real_time_wall": WINDOW_S / wall,
                             "x_real_time_cpu": WINDOW_S / cpu}
    for name, fn in (("dispatcher_calls", dispatcher), ("kernel_alone", kernel_alone)):
        wall, cpu = _best(fn, a.repeat)
        out[name] = {"x_real_time_wall": WINDOW_S / wall, "x_real_time_cpu": WINDOW_S / cpu}
    out["reset_new_phase_s"] = _best(reset_new, a.repeat)[0]
    if a.fast:
        out["fast"] = _fast(a, rig, k, WINDOW_S, STEP_FAST_S, NOMINAL_DRAW)
    out["load_end"] = os.getloadavg()[0]
    e = out["env_steps"]
    out["headline"] = {"env_x_real_time_wall": e["x_real_time_wall"],
                       "env_x_real_time_cpu": e["x_real_time_cpu"], "goal": 20.0,
                       "met_wall": e["x_real_time_wall"] >= 20.0,
                       "load": [out["load"], out["load_end"]]}
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{rig.name}: 1 s episode, {out['steps_per_episode']} steps, load "
          f"{out['load']:.1f} .. {out['load_end']:.1f}, best of {a.repeat}")
    for name in ("env_steps", "batch_simulate", "dispatcher_calls", "kernel_alone"):
        r = out[name]
        print(f"  {name:<16} {r['x_real_time_wall']:6.1f} x real time (wall), "
              f"{r['x_real_time_cpu']:6.1f} x (CPU)")
    print(f"  env step        {out['env_steps']['us_per_step']:.1f} us (wall)")
    print(f"  reset, phase kept {1e3 * out['reset_kept_s']:.1f} ms; new phase (plant + "
          f"uncontrolled run) {1e3 * out['reset_new_phase_s']:.1f} ms")
    if a.fast:
        f = out["fast"]
        r = f["env_steps"]
        print(f"  integration_step_s={f['integration_step_s']:g} (opt-in): "
              f"{r['x_real_time_wall']:6.1f} x real time (wall), {r['x_real_time_cpu']:6.1f} x (CPU)")
        for row in f["error"]:
            print(f"    {row['baseline']:<12} dynamic % of off {row['default']:8.4f} -> "
                  f"{row['fast']:8.4f} ({row['fast'] - row['default']:+.4f}); "
                  f"max |dT| {row['max_torque_diff_nm']:.2e} N m")
    return 0


def _fast(a, rig, k, window_s, step_s, draw):
    """Speed and error of the opt-in larger step (module docstring)."""
    import gymnasium
    import numpy as np

    from mrdrive_core.envs.baselines import make_policy, run_episode

    env = gymnasium.make("mrdrive/Rig-v0", rig=rig, load_phase=0.0, integration_step_s=step_s)
    steps = _env_steps(env, k, window_s, a.repeat)
    steps.pop("reset_kept_s")
    out = {"integration_step_s": step_s, "env_steps": steps, "error": []}
    ref = gymnasium.make("mrdrive/Rig-v0", rig=rig, load_phase=0.0)
    for name in ("random", "k_min", "passive", "semi-active", "feedback"):
        got = {}
        for label, e in (("default", ref), ("fast", env)):
            ep = run_episode(e, make_policy(name, e, seed=1), seed=0, options=draw)
            tr = e.unwrapped.trace()
            got[label] = (ep["dynamic_percent_of_off"], tr.channel("segment_torques"))
        out["error"].append({
            "baseline": name, "default": got["default"][0], "fast": got["fast"][0],
            "max_torque_diff_nm": float(np.max(np.abs(got["fast"][1] - got["default"][1])))})
    return out


if __name__ == "__main__":
    sys.exit(main())
