"""Speed of the Gymnasium environment ``mrdrive/Rig-v0`` (docs/gym.md).

Single-threaded, pinned to one CPU (``os.sched_setaffinity``, ``--cpu``;
``--cpu -1``: not pinned): the env made by ``gymnasium.make`` (its
wrappers included, the defaults a user gets), one episode (the 1 s window,
one action per 1 ms control period) stepped with a constant action (eq.
10's passive k).  First one whole episode untimed (numba's compilation,
the draw's uncontrolled reference run, scipy's import), then ``--repeat``
episodes, each timed over its 1000 steps only (``reset`` outside the
timed region), in simulated seconds per wall second and per CPU second
(``time.process_time``) as "x real time": median and [min, max].  The
env is timed first, in a fresh process, before anything else of the bench.

Beside it, in the same run and after it: the same loop through
``plant.simulate`` with a constant controller (the batch core's loop, no
env; its plant built once and reset, as the env's), the same 1000 control
periods through numba's dispatcher call of the compiled ``advance`` (type
resolution per call: the crossing before issue 23's speed-up, today's
kernel), the kernel alone (the 1 s in one ``advance``, recording the rows:
the floor of any per-period loop; printed also as us per RK4 step), and
the cost of ``reset`` with a phase kept and a new one.  The garbage
collector stays on (a user's default); the collections it ran during the
env's timed steps are printed.  The 1-min load average at the start and
the end is printed: on a shared machine the wall figures depend on it,
the CPU figures less (not at all only on an idle host).

``--against DIR``: side by side with another source tree (e.g. ``git
archive <commit> src | tar -x -C DIR``): the env's steps of this tree and
of DIR timed in fresh processes, alternately, ``--rounds`` times, each
pinned to the same CPU (and in each process the kernel alone of the env's
own plant, us per RK4 step); prints each round's medians and the ratio (this / DIR) of CPU
medians, and their median.

``--parts``: the Python of the step path layer by layer (``env.step``,
``RigEnv.step``, ``ClosedLoop.step``, ``Plant._integrate``,
``Plant.command``, the observation, the reward's sum), CPU us per step with
a no-op kernel in place of the compiled ``advance``, and the real step.

``--fast``: also the opt-in ``integration_step_s=STEP_FAST_S`` (1/6 ms, the
default 0.1 ms): its steps' speed and its error against the default, the
dynamic RMS % of off of the baselines at ``NOMINAL_DRAW`` (each run
against the uncontrolled reference of its own step) and the largest
difference of the segment torques over the episode [N m].

Run: ``python bench/bench_gym.py [--rig nominal] [--repeat 7] [--cpu 0] [--fast]
[--parts] [--against DIR [--rounds 3]] [--json]``
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _src_root(argv) -> Path:
    """The tree whose core is timed (``--src``, internal: ``--against``'s runs)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--src" in argv:
        return Path(argv[argv.index("--src") + 1])
    return ROOT


def _pin(cpu: int):
    """Pin this process to ``cpu``; the CPUs it runs on (None: not pinned)."""
    if cpu < 0 or not hasattr(os, "sched_setaffinity"):
        return None
    os.sched_setaffinity(0, {cpu})
    return sorted(os.sched_getaffinity(0))


def _spread(wall: list, cpu: list, window_s: float, n_steps: int) -> dict:
    """x real time (wall, CPU): median, min, max over the repeats; us per step."""
    x = lambda ts: [window_s / t for t in ts]            # noqa: E731
    xw, xc = x(wall), x(cpu)
    return {"x_real_time_wall": statistics.median(xw), "x_wall_range": [min(xw), max(xw)],
            "x_real_time_cpu": statistics.median(xc), "x_cpu_range": [min(xc), max(xc)],
            "us_per_step_wall": 1e6 * statistics.median(wall) / n_steps,
            "us_per_step_cpu": 1e6 * statistics.median(cpu) / n_steps}


def _timed(fn, repeat: int, window_s: float, n_steps: int) -> dict:
    """``fn()`` once untimed, then ``repeat`` times timed (``_spread``)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeat):
        a, b = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - a)
        cpu.append(time.process_time() - b)
    return _spread(wall, cpu, window_s, n_steps)


def _env_steps(env, k, window_s: float, repeat: int) -> dict:
    """The env's steps with the constant action ``k``: one episode untimed,
    then ``repeat`` episodes timed over their steps only (``_spread``), and
    the garbage collections during the timed steps."""
    n = int(round(window_s / env.unwrapped.step_s))
    wall, cpu = [], []
    gc0 = sum(g["collections"] for g in gc.get_stats())
    for i in range(repeat + 1):
        env.reset(seed=0)
        done = False
        a, b = time.perf_counter(), time.process_time()
        while not done:
            _, _, term, trunc, _ = env.step(k)
            done = term or trunc
        if i == 0:                   # compiled, the reference run cached
            gc0 = sum(g["collections"] for g in gc.get_stats())
            continue
        wall.append(time.perf_counter() - a)
        cpu.append(time.process_time() - b)
    out = _spread(wall, cpu, window_s, n)
    out["gc_collections"] = sum(g["collections"] for g in gc.get_stats()) - gc0
    return out


def _env_only(a) -> dict:
    import gymnasium
    import numpy as np

    import mrdrive_core.envs  # noqa: F401  (registers mrdrive/Rig-v0)
    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.envs.rig import WINDOW_S

    env = gymnasium.make("mrdrive/Rig-v0", rig=a.rig, load_phase=0.0)
    k = np.asarray(control_setup(env.unwrapped.rig).passive.k, dtype=float)
    out = _env_steps(env, k, WINDOW_S, a.repeat)
    # the env's own plant: its kernels (specialised to its structure since
    # issue 23's third pass; the generic ones before)
    out["kernel_us_per_rk4_step_cpu"] = _kernel_alone(env.unwrapped._run.plant, k, a.repeat)
    return out


def _kernel_alone(plant, k, repeat: int) -> float:
    """CPU us per RK4 step of the 1 s in one ``advance`` of ``plant``'s
    compiled kernels, rows recorded at 2 kHz (median of ``repeat`` after one
    untimed run); the plant is reset."""
    import numpy as np

    n = int(round(1.0 / plant.dt))
    every = int(round(n / 2000))
    full = np.zeros((2001, plant.schema.n_columns))
    cpu = []
    for i in range(repeat + 1):
        plant.reset()
        plant.command(k)
        b = time.process_time()
        plant._kern.advance(plant._y, 0.0, 0, plant.dt, n, full, every, 0, 1, plant._kcmd,
                            plant.params, plant._work)
        if i:
            cpu.append(time.process_time() - b)
    return 1e6 * statistics.median(cpu) / n


def _parts(a) -> dict:
    """CPU us per env step of each layer of the step path with a no-op kernel
    in place of the compiled ``advance`` (it writes no rows and returns 2, the
    rows of a 1 ms period): the Python around the kernel.  999 calls per
    layer after a reset, ``--repeat`` times, median; the reset's share taken
    off.  Also the real step, for the kernel's share."""
    import gymnasium
    import numpy as np

    import mrdrive_core.envs  # noqa: F401
    from mrdrive_core.control.controllers import control_setup

    env = gymnasium.make("mrdrive/Rig-v0", rig=a.rig, load_phase=0.0)
    e = env.unwrapped
    k = np.asarray(control_setup(e.rig).passive.k, dtype=float)
    env.reset(seed=0)
    env.step(k)

    def prep(noop=True):
        e.reset(seed=0)
        p = e._run.plant
        if noop:
            p._fast_advance = (p.params, e._run.recording.rows, lambda *args: 2)
        return p, e._run, e._run.recording

    def real():
        prep(False)
        for _ in range(999):
            env.step(k)

    def wrapped():
        prep()
        for _ in range(999):
            env.step(k)

    def unwrapped():
        prep()
        for _ in range(999):
            e.step(k)

    def closed_loop():
        _, run, _ = prep()
        for _ in range(999):
            run.step(k, 1)

    def integrate():
        p, _, rec = prep()
        for _ in range(999):
            p._integrate(10, rec)

    def command():
        p, _, _ = prep()
        for _ in range(999):
            p.command(k)

    def observe():
        prep()
        for _ in range(999):
            e._observe()

    def reward_sum():
        _, _, rec = prep()
        for _ in range(999):
            e._squares(rec.rows, 0, 2, e._tcols, e._sos, e._z)

    def reset_only():
        prep()

    fns = {"env.step (real kernel)": real, "env.step (no-op kernel)": wrapped,
           "RigEnv.step": unwrapped, "ClosedLoop.step": closed_loop,
           "Plant._integrate": integrate, "Plant.command": command,
           "RigEnv._observe": observe, "reward sum": reward_sum, "reset": reset_only}
    got = {name: [] for name in fns}
    for _ in range(a.repeat):
        for name, fn in fns.items():
            b = time.process_time()
            fn()
            got[name].append((time.process_time() - b) / 999 * 1e6)
    med = {name: statistics.median(v) for name, v in got.items()}
    r = med.pop("reset")
    return {name: v - r for name, v in med.items()}


def _against(a, pinned) -> dict:
    """This tree's env steps and ``a.against``'s, alternately in fresh processes."""
    rounds = []
    for _ in range(a.rounds):
        got = {}
        for label, src in (("this", ROOT), ("against", Path(a.against))):
            cmd = [sys.executable, str(Path(__file__).resolve()), "--src", str(src),
                   "--env-only", "--json", "--rig", a.rig, "--repeat", str(a.repeat),
                   "--cpu", str(a.cpu)]
            res = subprocess.run(cmd, check=True, capture_output=True, text=True)
            got[label] = json.loads(res.stdout)
        got["ratio_cpu"] = got["this"]["x_real_time_cpu"] / got["against"]["x_real_time_cpu"]
        got["kernel_ratio_cpu"] = (got["against"]["kernel_us_per_rk4_step_cpu"]
                                   / got["this"]["kernel_us_per_rk4_step_cpu"])
        got["ratio_wall"] = (got["this"]["x_real_time_wall"]
                             / got["against"]["x_real_time_wall"])
        rounds.append(got)
    return {"against": str(a.against), "rounds": rounds, "cpu": pinned,
            "median_ratio_cpu": statistics.median(r["ratio_cpu"] for r in rounds),
            "median_ratio_wall": statistics.median(r["ratio_wall"] for r in rounds),
            "median_kernel_ratio_cpu": statistics.median(r["kernel_ratio_cpu"] for r in rounds)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="nominal")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cpu", type=int, default=0,
                    help="pin to this CPU (os.sched_setaffinity); -1: not pinned")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fast", action="store_true",
                    help="also the opt-in integration_step_s=STEP_FAST_S: speed and error")
    ap.add_argument("--against", metavar="DIR",
                    help="time the env's steps side by side with the source tree DIR")
    ap.add_argument("--rounds", type=int, default=3, help="alternations of --against")
    ap.add_argument("--parts", action="store_true",
                    help="the Python of the step path, layer by layer, with a no-op kernel")
    ap.add_argument("--src", help=argparse.SUPPRESS)
    ap.add_argument("--env-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    sys.path.insert(0, str(_src_root(argv) / "src" / "mrdrive_core"))
    pinned = _pin(a.cpu)

    if a.env_only:
        print(json.dumps(dict(_env_only(a), cpu=pinned)))
        return 0
    if a.parts:
        got = _parts(a)
        if a.json:
            print(json.dumps(dict(got, cpu=pinned), indent=2))
            return 0
        print(f"CPU us per env step, a no-op kernel in place (the Python around it), "
              f"pinned to CPU {pinned}, median of {a.repeat}:")
        for name, v in got.items():
            print(f"  {name:<26} {v:6.2f}")
        return 0
    if a.against:
        out = _against(a, pinned)
        if a.json:
            print(json.dumps(out, indent=2))
            return 0
        print(f"env steps, this tree / {a.against}, CPU {pinned}, median of {a.repeat} "
              f"episodes per process, {a.rounds} rounds (x real time, CPU | wall):")
        for r in out["rounds"]:
            t, b = r["this"], r["against"]
            print(f"  this {t['x_real_time_cpu']:6.1f} | {t['x_real_time_wall']:6.1f}   "
                  f"against {b['x_real_time_cpu']:6.1f} | {b['x_real_time_wall']:6.1f}   "
                  f"ratio {r['ratio_cpu']:.3f} | {r['ratio_wall']:.3f};  kernel alone "
                  f"{t['kernel_us_per_rk4_step_cpu']:.2f} against "
                  f"{b['kernel_us_per_rk4_step_cpu']:.2f} us per RK4 step")
        print(f"  median ratio {out['median_ratio_cpu']:.3f} (CPU), "
              f"{out['median_ratio_wall']:.3f} (wall); the kernel alone's speed "
              f"{out['median_kernel_ratio_cpu']:.3f}")
        return 0

    load0 = os.getloadavg()[0]
    import gymnasium
    import numpy as np

    import mrdrive_core.envs  # noqa: F401  (registers mrdrive/Rig-v0)
    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.envs.rig import NOMINAL_DRAW, STEP_FAST_S, WINDOW_S
    from mrdrive_core.plant import plant as pl

    env = gymnasium.make("mrdrive/Rig-v0", rig=a.rig, load_phase=0.0)
    rig = env.unwrapped.rig
    k = np.asarray(control_setup(rig).passive.k, dtype=float)
    n_steps = int(round(WINDOW_S / env.unwrapped.step_s))
    out = {"rig": rig.name, "load": load0, "window_s": WINDOW_S, "cpu": pinned,
           "steps_per_episode": n_steps, "repeat": a.repeat}
    # the env first: nothing else of the bench compiled or run before it
    out["env_steps"] = _env_steps(env, k, WINDOW_S, a.repeat)

    plant = pl.Plant(rig)
    dt0 = plant.dt
    out["integration_step_s"] = dt0

    def batch():
        plant.reset()
        plant.dt = dt0
        pl.simulate(rig, duration_s=WINDOW_S, controller=lambda s: k, plant=plant)

    kern = plant._kern
    rows = np.zeros((1, plant.schema.n_columns))
    n_ctrl = int(round(WINDOW_S / 1e-3))
    per = int(round(1e-3 / dt0))
    n_out = int(round(WINDOW_S * 2000.0))
    rec_every = int(round(n_ctrl * per / n_out))
    full = np.zeros((n_out + 1, plant.schema.n_columns))

    def dispatcher():       # the crossing before: numba's type resolution per call
        plant.reset()
        plant.command(k)
        for i in range(n_ctrl):
            plant.command(k)
            kern.advance(plant._y, 0.0, i * per, dt0, per, rows, 0, 0, 0, plant._kcmd,
                         plant.params, plant._work)

    def kernel_alone():     # the 1 s in one advance, the rows recorded (2 kHz)
        plant.reset()
        plant.command(k)
        kern.advance(plant._y, 0.0, 0, dt0, n_ctrl * per, full, rec_every, 0, 1,
                     plant._kcmd, plant.params, plant._work)

    out["batch_simulate"] = _timed(batch, a.repeat, WINDOW_S, n_steps)
    out["dispatcher_calls"] = _timed(dispatcher, a.repeat, WINDOW_S, n_steps)
    out["kernel_alone"] = _timed(kernel_alone, a.repeat, WINDOW_S, n_steps)
    ka = out["kernel_alone"]
    ka["us_per_rk4_step_cpu"] = 1e6 * WINDOW_S / ka["x_real_time_cpu"] / (n_ctrl * per)
    ka["rk4_steps_per_simulated_s"] = n_ctrl * per / WINDOW_S
    # the env's plant's kernels (specialised to its structure, Plant(specialize=True))
    env.reset(seed=0)
    out["env_kernel_us_per_rk4_step_cpu"] = _kernel_alone(env.unwrapped._run.plant, k,
                                                          a.repeat)

    def reset_new():
        env.reset(seed=0, options={"load_phase_rad": float(np.random.uniform(0.1, 6.2))})

    reset_kept = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        env.reset(seed=0)
        reset_kept.append(time.perf_counter() - t0)
    out["reset_kept_s"] = statistics.median(reset_kept)
    reset_new()
    t0 = time.perf_counter()
    reset_new()
    out["reset_new_phase_s"] = time.perf_counter() - t0
    if a.fast:
        out["fast"] = _fast(a, rig, k, WINDOW_S, STEP_FAST_S, NOMINAL_DRAW)
    out["load_end"] = os.getloadavg()[0]
    e = out["env_steps"]
    out["headline"] = {"env_x_real_time_wall": e["x_real_time_wall"],
                       "env_x_real_time_cpu": e["x_real_time_cpu"], "goal": 20.0,
                       "met_wall": e["x_real_time_wall"] >= 20.0,
                       "load": [out["load"], out["load_end"]], "cpu": pinned}
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{rig.name}: 1 s episode, {n_steps} steps, load {out['load']:.1f} .. "
          f"{out['load_end']:.1f}, pinned to CPU {pinned}, median [min, max] of {a.repeat}")
    for name in ("env_steps", "batch_simulate", "dispatcher_calls", "kernel_alone"):
        r = out[name]
        lw, hw = r["x_wall_range"]
        lc, hc = r["x_cpu_range"]
        print(f"  {name:<16} {r['x_real_time_wall']:6.1f} [{lw:5.1f}, {hw:5.1f}] x real time "
              f"(wall), {r['x_real_time_cpu']:6.1f} [{lc:5.1f}, {hc:5.1f}] x (CPU)")
    print(f"  env step        {e['us_per_step_wall']:.1f} us (wall), "
          f"{e['us_per_step_cpu']:.1f} us (CPU); gc collections while timed: "
          f"{e['gc_collections']}")
    print(f"  kernel alone    {ka['us_per_rk4_step_cpu']:.2f} us (CPU) per RK4 step x "
          f"{ka['rk4_steps_per_simulated_s']:.0f} steps per simulated s (generic kernels); "
          f"the env's plant's: {out['env_kernel_us_per_rk4_step_cpu']:.2f} us")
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
