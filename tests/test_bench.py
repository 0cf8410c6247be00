"""``actlib.bench`` on tiny sizes: the figures come out finite and positive, the growth-exponent
fit recovers a known exponent, and ``--only`` picks benchmarks by name. Nothing here asserts a
timing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from actlib import bench

#: XLA compiles the steps faster without its backend optimisation; these tests time nothing.
FAST = {"compiler_options": {"xla_backend_optimization_level": 0}}


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    # The tiny datasets below must not land in (or be read from) the user's dataset cache.
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "cache"))


def _check_throughput(by_mode, modes=bench.MODES):
    assert list(by_mode) == list(modes)
    for figures in by_mode.values():
        for key in ("step_s", "transitions_per_s"):
            assert math.isfinite(figures[key]) and figures[key] > 0, (key, figures)
        assert figures["transitions_per_s"] == pytest.approx(figures["batch_size"] / figures["step_s"])


def test_acf_throughput_on_tiny_sizes():
    by_mode = bench.bench_acf(1, "grid2d", n=64, batch=16, iters=2, **FAST)
    _check_throughput(by_mode)
    assert math.isfinite(by_mode["quick"]["gflops"]) and by_mode["quick"]["gflops"] > 0
    # Chapter 3's quick and full cells train the same step: timed once, the full row says so.
    assert by_mode["full"]["same_as"] == "quick"
    rows = bench._rows_acf({"grid2d": by_mode}, {})
    assert any("same step as quick" in note for _, _, note in rows)


def test_camp_throughput_on_tiny_sizes():
    by_mode = bench.bench_camp(1, n=48, batch=16, **FAST)  # iters=None: steps per run from a probe
    _check_throughput(by_mode)
    assert bench._rows_camp(by_mode, {})


def test_nms_throughput_on_tiny_sizes():
    by_mode = bench.bench_nms(1, modes=("full",), n=40, batch=8, iters=2, **FAST)
    _check_throughput(by_mode, ("full",))
    assert by_mode["full"]["same_as"] is None
    assert bench._rows_nms(by_mode, {})
    # Full mode adds kappa = 10: longer action sequences than quick mode's, so a step of its own
    # (the quick one is only built here, not compiled).
    quick, full = (bench._nms_case("cube-double", mode, n=40, batch=8) for mode in bench.MODES)
    assert quick.shapes() != full.shapes()
    assert full.data["action"].shape[1] == 10 and quick.data["action"].shape[1] == 5


def test_loop_benchmark_on_tiny_sizes():
    by_method = bench.bench_loop(1, n=64, batch=16, length=2, **FAST)
    assert list(by_method) == ["acf", "vae"]
    for figures in by_method.values():
        assert all(math.isfinite(v) and v > 0 for v in figures.values()), figures
        assert figures["scan_slowdown"] == pytest.approx(figures["scan_step_s"] / figures["call_step_s"])
    assert len(bench._rows_loop(by_method, {})) == 4


def test_seed_batching_benchmark_on_tiny_sizes():
    by_cell = bench.bench_seeds(1, cells=(("grid2d", "acf"), ("grid2d", "vae")), n_seeds=2, n=64, batch=16,
                                iters=2, **FAST)
    assert list(by_cell) == ["grid2d/acf", "grid2d/vae"]
    for figures in by_cell.values():
        assert figures["n_seeds"] == 2
        assert all(math.isfinite(figures[k]) and figures[k] > 0 for k in ("sequential_step_s", "vmap_step_s"))
        assert figures["speedup"] == pytest.approx(figures["sequential_step_s"] / figures["vmap_step_s"])
    assert len(bench._rows_seeds(by_cell, {})) == 4


def test_metric_scaling_on_tiny_sizes():
    out = bench.bench_metrics(1, ns=(40, 80), ks=(2, 3), k_at=2, n_at=40, r2_kwargs={"regressor": "linear"})
    for name in ("r2_matrix", "mi_matrix"):
        for axis, sizes in (("n", [40, 80]), ("k", [2, 3])):
            scaling = out[name][axis]
            assert scaling["sizes"] == sizes
            assert all(math.isfinite(t) and t > 0 for t in scaling["seconds"])
            assert isinstance(scaling["exponent"], float)  # finite, or NaN when within noise
    rows = bench._rows_metrics(out, {})
    assert any("growth exponent vs N" in name for name, _, _ in rows)


@pytest.mark.parametrize("power", [2.0, 1.0, 0.5, 0.0])
def test_growth_exponent_recovers_a_known_exponent(power):
    sizes = np.array([1_000, 4_000, 16_000])
    assert bench.growth_exponent(sizes, 3e-7 * sizes**power) == pytest.approx(power, abs=1e-9)


def test_growth_exponent_fits_noisy_times_and_refuses_degenerate_input():
    sizes = np.array([4, 8, 16, 32])
    noisy = 0.01 * sizes**2 * np.array([1.02, 0.99, 1.01, 0.98])
    assert bench.growth_exponent(sizes, noisy) == pytest.approx(2.0, abs=0.05)
    assert math.isnan(bench.growth_exponent([4, 4], [1.0, 2.0]))
    assert math.isnan(bench.growth_exponent([4, 8], [1.0, 0.0]))
    assert math.isnan(bench.growth_exponent([4, 8], [1.0, float("nan")]))
    with pytest.raises(ValueError, match="equal length"):
        bench.growth_exponent([4, 8, 16], [1.0, 2.0])


def test_only_rejects_unknown_names(capsys):
    with pytest.raises(SystemExit) as error:
        bench.main(["--only", "acf", "warp_drive"])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'warp_drive'" in err
    assert all(name in err for name in bench.BENCHMARKS)


def test_only_runs_just_the_named_benchmarks(monkeypatch, capsys):
    called = []
    for name in bench.BENCHMARKS:
        def runner(repeats, name=name):
            called.append((name, repeats))
            return {"value": float("nan") if name == "nms" else 1.5}

        monkeypatch.setitem(bench._RUNNERS, name, (runner, lambda f, results, name=name: [
            (f"{name} figure", f"{f['value']:.2f}", "s")]))
    assert bench.main(["--repeats", "2", "--only", "nms", "fit"]) == 0
    assert called == [("fit", 2), ("nms", 2)]  # table order, not command-line order
    out = capsys.readouterr().out
    assert "| benchmark" in out and "| fit figure" in out and "1.50" in out
    assert "nan" in out  # a figure swamped by noise prints as NaN, not as a number
    assert "metrics figure" not in out


def test_workers_benchmark_pins_each_worker_to_its_own_core():
    import os

    usable = sorted(os.sched_getaffinity(0))
    by_worker = bench.bench_workers(1, steps=20)
    assert list(by_worker) == [f"worker {i}" for i in range(min(2, len(usable)))]
    cores = [f["cores"] for f in by_worker.values()]
    assert all(len(c) == 1 and c[0] in usable for c in cores)  # one core each, from this process's own
    assert len({c[0] for c in cores}) == len(cores)            # and never the same core twice
    for f in by_worker.values():
        assert math.isfinite(f["median_cpu_per_wall"]) and f["median_cpu_per_wall"] > 0
        assert f["threads"] >= 1
    rows = bench._rows_workers(by_worker, {})
    assert rows[0][0].startswith("worker 0 (cores ") and "CPU s per wall s" in rows[0][2]


def test_acf_parts_on_tiny_sizes():
    by_domain = bench.bench_acf_parts(1, ("grid2d",), n=64, batch=16, iters=2, **FAST)
    figures = by_domain["grid2d"]
    assert all(math.isfinite(v) and v > 0 for v in figures.values()), figures
    assert figures["encoder_share"] == pytest.approx(figures["encoder_s"] / figures["step_s"])
    assert len(bench._rows_acf_parts(by_domain, {})) == 2


def test_peers_benchmark_without_pytorch_says_skipped(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "torch", None)  # an import of torch now fails
    monkeypatch.delitem(sys.modules, "actlib.bench_peers", raising=False)
    by_case = bench.bench_peers(1)
    assert "PyTorch" in by_case["skipped"]
    assert bench._rows_peers(by_case, {})[0][1] == "skipped"


def test_peer_models_train_as_many_parameters_as_ours():
    pytest.importorskip("torch", reason="the peers extra (PyTorch) is not installed")
    import jax

    from actlib import bench_peers as peers

    for case in peers.PEER_CASES:
        ours = bench._peer_case(case, n=32)
        params = jax.eval_shape(ours.method.init, jax.random.key(0))
        count = sum(int(np.prod(x.shape)) for x in jax.tree_util.tree_leaves(params))
        assert count == peers.parameter_count(peers.build_peer(case, ours.data)), case.label
