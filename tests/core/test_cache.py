"""The on-disk caches of start-up products and the compiled eq. 9 path.

* ``control_setup`` through the cache: a hit is bit-identical to a build
  without cache and does not build; a corrupt file, a changed rig or a
  disabled cache rebuild; the same rig read from another path hits.
* the plant's line and Cholesky factor through the cache equal the built
  ones bit for bit, a changed rig misses;
* the plant kernels' numba cache key: only module-level physics of the core
  are cached, and the key follows the physics functions.
* ``laws.solve_eq9_lines`` (compiled, fused) equals the numpy reference
  ``estimator.spread`` + ``laws.solve_eq9`` to round-off.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mrdrive_core.control import cache, controllers, laws
from mrdrive_core.control import estimator as est
from mrdrive_core.io import diskcache
from mrdrive_core.model.rig import load_rig


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv(diskcache.ENV, str(tmp_path))
    return tmp_path


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


@pytest.fixture(scope="module")
def reference(rig):
    return controllers.control_setup(rig, cache=False)


def _entries(root):
    return sorted((root / cache.KIND).glob("*.pkl"))


def _same(a, b):
    assert np.array_equal(a.table.e, b.table.e) and np.array_equal(a.table.r, b.table.r)
    assert np.array_equal(a.law.At, b.law.At)
    assert np.array_equal(a.passive.k, b.passive.k)
    assert np.array_equal(a.estimator.freq_hz, b.estimator.freq_hz)
    assert replace(a.estimator, freq_hz=None) == replace(b.estimator, freq_hz=None)


def _no_build(*_a, **_k):
    raise AssertionError("built although cached")


@pytest.mark.slow
def test_miss_writes_hit_loads_identical(cache_dir, rig, reference, monkeypatch):
    first = controllers.control_setup(rig)
    assert len(_entries(cache_dir)) == 1
    _same(first, reference)
    monkeypatch.setattr(controllers, "_build_setup", _no_build)
    second = controllers.control_setup(rig)
    _same(second, reference)


@pytest.mark.slow
def test_corrupt_file_rebuilds(cache_dir, rig, reference):
    controllers.control_setup(rig)
    (f,) = _entries(cache_dir)
    f.write_bytes(b"not a pickle")
    _same(controllers.control_setup(rig), reference)
    assert diskcache.load(cache.KIND, f.stem) is not None   # rewritten


def test_foreign_entry_is_ignored(cache_dir, rig, reference):
    key = cache.setup_key(rig)
    assert diskcache.save(cache.KIND, "other", "x")
    (cache_dir / cache.KIND / "other.pkl").rename(cache_dir / cache.KIND / f"{key}.pkl")
    _same(controllers.control_setup(rig), reference)


@pytest.mark.slow
def test_rig_change_misses(cache_dir, rig, monkeypatch):
    controllers.control_setup(rig)
    d0 = rig.dampers[0]
    other = replace(rig, dampers=(replace(d0, ring_inertia_kgm2=0.5 * d0.ring_inertia_kgm2),)
                    + rig.dampers[1:])
    assert cache.setup_key(other) != cache.setup_key(rig)
    calls = []
    build = controllers._build_setup

    def counting(r, line=None):
        calls.append(r)
        return build(r, line)
    monkeypatch.setattr(controllers, "_build_setup", counting)
    s = controllers.control_setup(other)
    assert len(calls) == 1 and len(_entries(cache_dir)) == 2
    ref = build(other)
    assert np.array_equal(s.table.e, ref.table.e)


def test_same_rig_from_another_path_hits(rig):
    moved = replace(rig, source="/elsewhere/nominal.yaml", text="# another copy\n" + rig.text)
    assert cache.setup_key(moved) == cache.setup_key(rig)


@pytest.mark.slow
def test_disabled_cache_builds_and_writes_nothing(tmp_path, monkeypatch, rig):
    monkeypatch.setenv(diskcache.ENV, "off")
    assert diskcache.cache_root() is None
    calls = []
    build = controllers._build_setup
    monkeypatch.setattr(controllers, "_build_setup",
                        lambda r, line=None: calls.append(1) or build(r, line))
    controllers.control_setup(rig)
    controllers.control_setup(rig)
    assert len(calls) == 2 and not any(tmp_path.iterdir())


def test_each_kind_keeps_its_most_recently_used_entries(cache_dir, monkeypatch):
    import os
    import time

    monkeypatch.setattr(diskcache, "MAX_ENTRIES", 3)
    for i in range(5):
        assert diskcache.save("demo", f"k{i}", i)
        f = cache_dir / "demo" / f"k{i}.pkl"
        os.utime(f, (time.time() - 100 + i, time.time() - 100 + i))   # newer each time
        diskcache._prune(f.parent)
    assert sorted(f.stem for f in (cache_dir / "demo").glob("*.pkl")) == ["k2", "k3", "k4"]
    assert diskcache.load("demo", "k2") == 2 and diskcache.load("demo", "k0") is None
    assert diskcache.save("demo", "k5", 5)   # k2 was used last: k3 goes
    assert sorted(f.stem for f in (cache_dir / "demo").glob("*.pkl")) == ["k2", "k4", "k5"]


def test_code_version_follows_the_stages():
    assert diskcache.code_version(("plant",)) != diskcache.code_version(("control",))
    assert diskcache.key_of(("io",), "a") != diskcache.key_of(("io",), "b")


def test_kernel_cache_key_for_module_level_physics_only(cache_dir, tmp_path, monkeypatch):
    from mrdrive_core.plant import cache as kernel_cache
    from mrdrive_core.plant import load, motor

    prod = (motor.motor_rhs, load.retarding_torque, motor.motor_power)
    k = kernel_cache.disk_key(*prod)
    assert k is not None and k == kernel_cache.disk_key(*prod)
    assert kernel_cache.disk_key(*prod, kind="adjoint") not in (None, k)

    def local(*a):
        return 0.0
    assert kernel_cache.disk_key(motor.motor_rhs, local, motor.motor_power) is None
    assert kernel_cache.disk_key(motor.motor_rhs, lambda *a: 0.0, motor.motor_power) is None
    other = kernel_cache.disk_key(motor.motor_rhs, load.retarding_torque, motor.motor_rhs)
    assert other is not None and other != k

    # a module-level stand-in outside the core is keyed by its file's content
    src = tmp_path / "standin_physics.py"
    src.write_text("def torque(omega, theta, p):\n    return 0.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib
    mod = importlib.import_module("standin_physics")
    first = kernel_cache.disk_key(motor.motor_rhs, mod.torque, motor.motor_power)
    assert first is not None and first != k
    src.write_text("def torque(omega, theta, p):\n    return 1.0\n")
    assert kernel_cache.disk_key(motor.motor_rhs, mod.torque, motor.motor_power) != first


@pytest.mark.parametrize("where", ["a file", "below a file"])
def test_a_cache_on_a_file_is_unusable_and_kernels_compile_in_memory(tmp_path, monkeypatch,
                                                                      where):
    """MRDRIVE_CACHE naming a file, or a place below one: no numba disk cache
    (which would fail at its first write), the other entries skipped."""
    from mrdrive_core.plant import cache as kernel_cache
    from mrdrive_core.plant import load, motor

    f = tmp_path / "afile"
    f.write_text("not a folder\n")
    root = f if where == "a file" else f / "cache"
    monkeypatch.setenv(diskcache.ENV, str(root))
    assert "is a file, not a folder" in diskcache.unusable(root)
    assert kernel_cache.disk_key(motor.motor_rhs, load.retarding_torque,
                                 motor.motor_power) is None
    assert diskcache.save("demo", "k", 1) is False and diskcache.load("demo", "k") is None
    assert f.read_text() == "not a folder\n"


def test_a_writable_or_creatable_cache_is_usable(tmp_path):
    assert diskcache.unusable(tmp_path) is None
    assert diskcache.unusable(tmp_path / "new" / "deeper") is None
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_plant_line_and_cholesky_cached_bit_identical(cache_dir, rig):
    from scipy.linalg import cholesky

    from mrdrive_core.model.lines import build_line
    from mrdrive_core.plant import cache as plant_cache

    ref = build_line(rig, "hybrid", None, 74)
    for _ in range(2):   # miss, then hit
        got = plant_cache.cached_line(rig, "hybrid", None, 74)
        for f in ("M", "C", "K", "b_motor", "b_tool", "B_damper", "S_k", "S_c", "omega"):
            assert np.array_equal(getattr(got, f), getattr(ref, f)), f
        assert np.array_equal(plant_cache.cached_cholesky(ref.M), cholesky(ref.M, lower=True))
    assert len(list((cache_dir / "line").glob("*.pkl"))) == 1
    d0 = rig.dampers[0]
    moved = replace(rig, dampers=(replace(d0, x_m=d0.x_m + 0.01),) + rig.dampers[1:])
    plant_cache.cached_line(moved, "hybrid", None, 74)
    assert len(list((cache_dir / "line").glob("*.pkl"))) == 2


def _lines_along_startup(cfg, n=400, seed=3):
    rng = np.random.default_rng(seed)
    sync = cfg.sync_speed_rad_s
    for om_m, om_t in zip(rng.uniform(0, 1.02 * sync, n), rng.uniform(0, 1.02 * sync, n)):
        yield est.excitation_lines(cfg, om_m, om_t)[1:]
    yield np.zeros((0, 2)), np.zeros((0, 2))                  # no usable cost
    yield np.array([[60.0, np.nan]]), np.zeros((0, 2))        # non-finite cost
    yield np.array([[np.nan, 1.0], [np.inf, 1.0]]), np.array([[30.0, 2.0]])


def test_compiled_eq9_equals_reference_to_round_off(reference):
    """k to 1e-7 relative: summation order and exp differ from numpy/BLAS
    (costs agree to ~1e-15), and the parabola's vertex divides cost
    differences by their second difference, which amplifies that round-off
    where the cost is flat."""
    law, cfg = reference.law, reference.estimator
    for le, lr in _lines_along_startup(cfg):
        we = est.spread(cfg.freq_hz, le, cfg.line_width_hz)
        wr = est.spread(cfg.freq_hz, lr, cfg.line_width_hz)
        ref = laws.solve_eq9(law, we, wr)
        got = laws.solve_eq9_lines(law, cfg.freq_hz, cfg.line_width_hz, le, lr)
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=0)


def test_screenings_equal_the_full_exact_pass(reference):
    """The low-rank bound and the float32 pass only choose which grid points
    are evaluated in float64: k is bit-identical to the full float64 pass
    (forced by no low-rank factors and a NaN float32 table), and the
    low-rank bound does decide most solves on its own."""
    from mrdrive_core.control import _eq9_kernel as kern

    law, cfg = reference.law, reference.estimator
    full = law.kernel_law
    none = full._replace(lowrank_basis_t=full.lowrank_basis_t[:0].copy(),
                         lowrank_coef=full.lowrank_coef[:0].copy())
    no_screen = none._replace(table_f32=np.full_like(full.table_f32, np.nan))
    work = law.kernel_work(5003)
    w, runs = work.weights, work.runs
    decided = n = 0
    for le, lr in _lines_along_startup(cfg, seed=5):
        le, lr = laws._lines(le), laws._lines(lr)
        ks = [np.zeros(len(full.shape)) for _ in range(3)]
        oks = [kern.eq9_from_lines(cfg.freq_hz, cfg.line_width_hz, le, lr, kl, work, k)
               for k, kl in zip(ks, (full, none, no_screen))]
        assert oks[0] == oks[1] == oks[2], oks
        assert np.array_equal(ks[0], ks[2]) and np.array_equal(ks[1], ks[2]), ks
        n += 1
        w[:] = 0.0
        n_runs = kern.spread_into(w, 0, cfg.freq_hz, le, cfg.line_width_hz, 4.0, 0.0, runs, 0)
        n_runs = kern.spread_into(w, len(cfg.freq_hz), cfg.freq_hz, lr, cfg.line_width_hz, 4.0,
                                  0.0, runs, n_runs)
        n_runs = kern.merge_runs(runs, n_runs)
        assert np.array_equal(np.flatnonzero(w),      # the runs are the non-zero rows
                              np.concatenate([np.arange(runs[2 * i], runs[2 * i + 1])
                                              for i in range(n_runs)] + [[]]).astype(int))
        decided += kern._lowrank_screened(full, work, n_runs) >= 0
    assert decided >= 0.5 * n, (decided, n)


def test_lowrank_basis_is_the_svd_subspace(reference):
    """``laws.leading_basis`` (Gram matrix, no SVD of the table) spans the
    leading left singular subspace of the SVD: orthonormal, the same
    projection, and the residual of At's rank-r approximation is the norm of
    the discarded singular values (Eckart-Young); with those factors the
    screened eq. 9 solves equal the full exact pass (as above)."""
    At = reference.law.kernel_args[0]
    r = laws.LOWRANK_RANK
    B = laws.leading_basis(At, r)
    U, S, _ = np.linalg.svd(At, full_matrices=False)
    np.testing.assert_allclose(B.T @ B, np.eye(r), atol=1e-12)
    np.testing.assert_allclose(B @ (B.T @ At), U[:, :r] @ (U[:, :r].T @ At),
                               atol=1e-9 * S[0])
    res = np.linalg.norm(At - B @ (B.T @ At))
    assert res == pytest.approx(np.sqrt(np.sum(S[r:] ** 2)), rel=1e-9)
    Bt, C, E, block, _ = reference.law.lowrank_args
    np.testing.assert_array_equal(Bt, B.T)
    R = np.zeros((E.shape[0] * block, At.shape[1]))
    R[:At.shape[0]] = At - Bt.T @ C
    norms = np.sqrt(np.sum(R.reshape(E.shape[0], block, -1) ** 2, axis=1))
    assert np.all(norms <= E)


def test_compiled_eq9_mismatched_grid_falls_back(reference):
    law, cfg = reference.law, reference.estimator
    got = laws.solve_eq9_lines(law, cfg.freq_hz[:-1], cfg.line_width_hz,
                               np.array([[60.0, 5.0]]), np.zeros((0, 2)))
    assert np.array_equal(got, law.k_fallback)


def test_each_kernel_key_has_an_index_of_its_own(cache_dir):
    """numba numbers a new entry's data file by the first free number of the
    function's one index: two processes saving different keys at once would
    take the same number, and one key would then load the other's code.
    Each key therefore gets a folder (and index) of its own."""
    from numba import njit

    from mrdrive_core.plant import cache as kernel_cache

    def body(x):
        return x + 1.0

    caches = {}
    for key in ("a" * 64, "b" * 64, "a" * 64):
        disp = njit(cache=False)(body)
        kernel_cache.enable(disp, key)
        caches.setdefault(key, []).append(disp._cache)
    (a1, a2), (b,) = caches["a" * 64], caches["b" * 64]
    assert a1._cache_path == a2._cache_path != b._cache_path
    assert a1._cache_file._index_path != b._cache_file._index_path
    disp = njit(cache=False)(body)
    kernel_cache.enable(disp, "b" * 64)
    assert disp(1.0) == 2.0                     # compiled and saved under b's folder
    assert any(Path(b._cache_path).glob("*.nbc"))
    assert not any(Path(a1._cache_path).glob("*.nbc"))
