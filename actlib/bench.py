"""Benchmarks of the library's hot paths: ``python -m actlib.bench [--repeats 3] [--only NAME ...]``.

Each figure is the median over ``--repeats`` timed runs after one warm-up run (which pays the JIT
compilation, reported separately where it matters). Figures, not assertions: tests never time
anything. ``--only`` runs the named benchmarks (:data:`BENCHMARKS`) instead of all of them; the
output is one table (benchmark | figure | unit or note), every ratio computed in the same run.

* ``fit``: steps/s and samples/s of a 64→256→256→10 flax.linen MLP, batch 256, AdamW, and the
  achieved FLOP/s against a plain ``jnp.dot`` of the same shapes on the same machine.
* ``r2``: :func:`actlib.metrics.r2_matrix`, K = 10 latents × 10 factors, N = 10,000 samples (the
  default MLP regressor, all 100 regressors trained together).
* Training throughput (transitions/s = batch / seconds of one step) of one jitted training step
  (gradient + AdamW update on a fixed minibatch, the step :func:`actlib.train.fit` scans over;
  compilation excluded; each timed run is as many steps as take about half a second, 3 to 50),
  at the batch size and network widths of the *quick* and the *full* cell of each experiment. Where a full cell trains the very same step as the quick one (same batch,
  same widths; it only has more data and more steps) the step is timed once and the full row
  says so.

  - ``acf``: ACF on the pixels of Grid2D, Taxi and DoorKey (Chapter 3's cells: batch 128, 32
    InfoNCE candidates), and the FLOP/s the step achieves (XLA's own FLOP count of the compiled
    step) against the ``jnp.dot`` ceiling of ``fit``.
  - ``acf_parts``: where the time of the full cells' ACF step goes: the whole step against its
    encoder's forward and backward pass, each compiled on its own (:func:`bench_acf_parts`).
  - ``camp``: CAMP on Chapter 5's Pinball option data (32×32 noisy pixels, the MLP encoder of
    :class:`actlib.experiments.camp.CAMPCell`, batch 128).
  - ``nms``: NMS-ACF energies on Chapter 6's cube-double segments (Table 6.2's cell: batch 128;
    κ ∈ {1, 5} in quick mode, {1, 5, 10} in full mode, so the action sequences are 5 or 10 long).

  The step sees one fixed minibatch, so only the shapes of the data matter: every mode uses the
  quick cell's dataset (cached after its first collection).
* ``seeds``: one full-mode training step of Chapter 3's cells (ACF on Grid2D and FourRooms, GCL
  and VAE on Taxi; batch 128) for 5 seeds at once under ``jax.vmap`` against 5 single-seed steps
  one after the other: ``fit``'s ``seed_batching="vmap"`` and ``"sequential"`` (steady-state
  step time).
* ``loop``: one training step of ACF and of the VAE baseline on Grid2D's pixels (Chapter 3's
  cells: batch 128), run as its own jitted call and inside a ``jax.lax.scan`` of 10 steps, the way
  :func:`actlib.train.fit` runs a chunk with ``loop="python"`` and ``loop="scan"``. On XLA's CPU
  backend the VAE's transposed convolutions are slower inside the loop body (jax-ml/jax#12868),
  which is why Chapter 3's decoder baselines train with ``loop="python"`` there.
* ``nash``: Nash-ACF (Chapter 4) on ``dbn_lower_triangular``: one adapter step (batch 256, the
  default linear adapter and a 2-layer coupling adapter) relative to one ACF step on the same
  domain, and the one-off cost of the frozen-energy signals (cross-Hessians, score differences).
* ``metrics``: seconds of :func:`actlib.metrics.r2_matrix` (MLP regressors) and
  :func:`actlib.metrics.mi_matrix` (k-NN estimator) against N (1k, 4k, 16k at K = 10) and against
  K (4, 8, 16 at N = 4k; K latents × K factors), and the growth exponent fitted in the same run:
  the least-squares slope of log seconds against log N (or log K). It is NaN where the change
  from the smallest to the largest size is within the spread of the repeats (timing noise).
  ``mi_matrix`` compiles nothing, so it gets no warm-up run at each size (one tiny call first
  pays scikit-learn's import); ``r2_matrix`` compiles once per shape, in the warm-up run.
* ``workers``: the processes of ``reproduce --workers N`` (:func:`actlib.reproduce.one_core_pool`,
  one per usable core, at most 2) each train the ``fit`` MLP at the same time, after a warm-up;
  per worker, the CPU seconds of the whole process (every thread, ``getrusage``) per wall second
  of the timed training, its core and its thread count. A worker confined to one core reads at
  most 1.0 (less on a busy machine); one that spreads over several cores reads above it.
* ``peers``: our DMS and Markov steps against the same networks and losses in eager PyTorch on one
  thread (:mod:`actlib.bench_peers`; the frameworks of the DMS authors' and MSA's public code), at
  our full-mode sizes and at the DMS authors' defaults. Needs the optional ``peers`` extra
  (PyTorch) and prints "skipped" without it; run it pinned to one core (``taskset -c 0``) so
  that both sides get the same one.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from actlib.train import fit

#: Names ``--only`` accepts, in the order the table prints them.
BENCHMARKS = ("fit", "r2", "acf", "acf_parts", "camp", "nms", "seeds", "loop", "nash", "metrics", "workers", "peers")
#: Cell budgets every throughput benchmark covers (:mod:`actlib.config`).
MODES = ("quick", "full")
#: Chapter 3 domains of the ``acf`` benchmark.
ACF_DOMAINS = ("grid2d", "taxi", "doorkey")


def _timed_runs(run: Callable[[], object], repeats: int, warmup: bool = True) -> tuple[float, list[float]]:
    """(seconds of a warm-up call, NaN without one; seconds of each of ``repeats`` later calls)."""
    first = float("nan")
    if warmup:
        start = time.perf_counter()
        jax.block_until_ready(run())
        first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(run())
        times.append(time.perf_counter() - start)
    return first, times


def _median_time(run: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(first call seconds, median of ``repeats`` later calls)."""
    first, times = _timed_runs(run, repeats)
    return first, statistics.median(times)


class _MLP(nn.Module):
    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(256)(x))
        x = nn.relu(nn.Dense(256)(x))
        return nn.Dense(10)(x)


def _fit_problem(n: int = 8_192):
    """``(loss, init, data)`` of the ``fit`` benchmark: the :class:`_MLP` regressing
    ``tanh(x W)`` of ``n`` standard normal inputs ``[n, 64]`` onto 10 targets."""
    model = _MLP()
    rng = np.random.default_rng(0)
    x = rng.standard_normal((n, 64)).astype(np.float32)
    data = {"x": x, "y": np.tanh(x @ rng.standard_normal((64, 10))).astype(np.float32)}

    def loss(params, b, key):
        return jnp.mean((model.apply(params, b["x"]) - b["y"]) ** 2)

    return loss, lambda key: model.init(key, x[:1]), data


def bench_fit(repeats: int, steps: int = 2_000, batch: int = 256) -> dict[str, float]:
    loss, init, data = _fit_problem()

    def run():
        return fit(loss, init, data, steps=steps, batch_size=batch, chunk_size=steps, progress=False).params

    first, median = _median_time(run, repeats)
    # Forward 2·B·(64·256 + 256·256 + 256·10) FLOP; backward about twice that.
    flop_per_step = 3 * 2 * batch * (64 * 256 + 256 * 256 + 256 * 10)
    a = jnp.ones((batch, 256), jnp.float32)
    w = jnp.ones((256, 256), jnp.float32)
    dot = jax.jit(lambda a, w: jnp.dot(a, w))
    reps = 2_000
    chained = jax.jit(lambda a, w: jax.lax.fori_loop(0, reps, lambda i, acc: dot(acc, w) * 1e-3, a))
    _, dot_time = _median_time(lambda: chained(a, w), repeats)
    dot_flops = reps * 2 * batch * 256 * 256 / dot_time
    return {
        "fit_first_call_s": first,
        "fit_steps_per_s": steps / median,
        "fit_samples_per_s": steps * batch / median,
        "fit_gflops": flop_per_step * steps / median / 1e9,
        "dot_gflops": dot_flops / 1e9,
    }


def bench_r2(repeats: int, n: int = 10_000, k: int = 10) -> dict[str, float]:
    from actlib.metrics import r2_matrix

    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (n, k))
    z = np.tanh(s @ np.linalg.qr(rng.standard_normal((k, k)))[0])
    first, median = _median_time(lambda: r2_matrix(z, s, seed=0), repeats)
    return {"r2_first_call_s": first, "r2_median_s": median}


# ------------------------------------------------------------------------------------------------
# One training step: the builder every throughput benchmark shares
# ------------------------------------------------------------------------------------------------
def _training_step(loss_fn, data, batch_size: int):
    """``(step, optimizer)``: one gradient + AdamW update on the fixed minibatch ``data[:batch_size]``,
    the same step that :func:`actlib.train.fit` scans over (not jitted)."""
    import optax

    from actlib.train import default_optimizer

    rows = {int(np.shape(x)[0]) for x in jax.tree_util.tree_leaves(data)}
    if min(rows) < batch_size:
        raise ValueError(f"a training step of batch {batch_size} needs at least that many rows; data has {min(rows)}")
    optimizer = default_optimizer()
    batch = jax.tree_util.tree_map(lambda x: jnp.asarray(x[:batch_size]), data)

    def step(params, state, key):
        (_, _), grads = jax.value_and_grad(lambda p: loss_fn(p, batch, key), has_aux=True)(params)
        updates, state = optimizer.update(grads, state, params)
        return optax.apply_updates(params, updates), state

    return step, optimizer


def _flops(executable) -> float:
    """XLA's FLOP count of one call of a compiled ``executable``."""
    analysis = executable.cost_analysis()
    if isinstance(analysis, list | tuple):  # older JAX: one dict per device
        analysis = analysis[0]
    return float(analysis["flops"])


class _CompiledStep(NamedTuple):
    """A compiled training step with the parameters and optimiser state it starts from."""

    executable: Any
    params: Any
    state: Any
    key_of: Callable[[int], Any]

    def flops(self) -> float:
        """XLA's FLOP count of one step."""
        return _flops(self.executable)

    def seconds(self, repeats: int, iters: int | None = None, run_s: float = 0.5) -> float:
        """Median over ``repeats`` runs (after a warm-up run) of ``iters`` steps, per step.

        ``iters=None``: as many steps as take about ``run_s`` seconds (judged from the fastest of
        three single steps), between 3 and 50.
        """
        if iters is None:
            p, s_ = self.executable(self.params, self.state, self.key_of(0))
            single = []
            for i in range(3):
                start = time.perf_counter()
                p, s_ = jax.block_until_ready(self.executable(p, s_, self.key_of(i)))
                single.append(time.perf_counter() - start)
            iters = int(np.clip(round(run_s / min(single)), 3, 50))

        keys = [self.key_of(i) for i in range(iters)]  # made before timing: a key costs ~0.1 ms to dispatch

        def run():
            p, s_ = self.params, self.state
            for key in keys:
                p, s_ = self.executable(p, s_, key)
            return jax.block_until_ready(p)

        _, median = _median_time(run, repeats)
        return median / iters


def _run_once(fn, *args):
    """``fn(*args)`` for a function called once and never timed (a model's initialisation):
    jitted with XLA's backend optimisation off. Op by op, a flax init compiles every op on its own,
    and fully optimised its compilation took longer than the training step's; the values are the
    same either way."""
    lowered = jax.jit(fn).lower(*args)
    return lowered.compile(compiler_options={"xla_backend_optimization_level": 0})(*args)


def _compile_step(loss_fn, init_fn, data, batch_size: int, n_seeds: int | None = None,
                  compiler_options: dict[str, Any] | None = None) -> _CompiledStep:
    """Compile :func:`_training_step` (ahead of time, so no timed run pays for it). With
    ``n_seeds``, one step of that many independently initialised models under ``jax.vmap``.
    ``compiler_options``: XLA options of the step (tests turn the backend optimisation off to
    compile faster; the figures are then not the library's)."""
    single, optimizer = _training_step(loss_fn, data, batch_size)
    if n_seeds is None:
        params = _run_once(init_fn, jax.random.key(0))
        step, state = single, _run_once(optimizer.init, params)
        key_of = jax.random.key
    else:
        params = _run_once(jax.vmap(init_fn), jax.random.split(jax.random.key(0), n_seeds))
        step, state = jax.vmap(single), _run_once(jax.vmap(optimizer.init), params)
        key_of = lambda i: jax.random.split(jax.random.key(i), n_seeds)  # noqa: E731
    executable = jax.jit(step).lower(params, state, key_of(0)).compile(compiler_options)
    return _CompiledStep(executable, params, state, key_of)


def _step_seconds(loss_fn, init_fn, data, batch_size: int, repeats: int, iters: int | None = None) -> float:
    """Median seconds of one jitted training step (gradient + AdamW update) on a fixed minibatch,
    excluding compilation: the same step that :func:`actlib.train.fit` scans over."""
    return _compile_step(loss_fn, init_fn, data, batch_size).seconds(repeats, iters)


class _StepCase(NamedTuple):
    """One method's training step at one cell's sizes: what :func:`_throughput` times."""

    method: Any          # the method's NamedTuple (``loss``, ``init``, ...)
    config: Any          # its config dataclass: with the batch and the data shapes, what the step costs
    data: dict[str, np.ndarray]
    batch_size: int

    def shapes(self) -> tuple:
        """Everything the step's cost depends on (the data's row count is not: the step sees
        ``batch_size`` rows)."""
        fields = tuple((k, np.shape(v)[1:], np.asarray(v).dtype.str) for k, v in sorted(self.data.items()))
        return self.batch_size, repr(self.config), fields


def _throughput(build: Callable[[str], _StepCase], repeats: int, *, modes: Sequence[str] = MODES,
                iters: int | None = None, flops: bool = False,
                compiler_options: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Per mode: ``step_s``, ``transitions_per_s`` (batch / step seconds), ``batch_size``,
    ``gflops`` (with ``flops``) and ``same_as``: the earlier mode whose step has exactly the same
    shapes and settings (then it is not timed again), or None."""
    out: dict[str, dict[str, Any]] = {}
    timed: dict[tuple, str] = {}
    for mode in modes:
        case = build(mode)
        key = case.shapes()
        if key in timed:
            out[mode] = {**out[timed[key]], "same_as": timed[key]}
            continue
        compiled = _compile_step(case.method.loss, case.method.init, case.data, case.batch_size,
                                 compiler_options=compiler_options)
        seconds = compiled.seconds(repeats, iters)
        figures = {"step_s": seconds, "transitions_per_s": case.batch_size / seconds,
                   "batch_size": case.batch_size, "same_as": None}
        if flops:
            figures["gflops"] = compiled.flops() / seconds / 1e9
        out[mode], timed[key] = figures, mode
    return out


# ------------------------------------------------------------------------------------------------
# The methods' steps at their cells' sizes
# ------------------------------------------------------------------------------------------------
def _acf_case(domain: str, mode: str, n: int = 4_096, batch: int | None = None,
              overrides: dict[str, Any] | None = None) -> _StepCase:
    """ACF at the batch and settings of Chapter 3's (or 4's, for the toy DBNs) ``mode`` cell,
    on ``n`` transitions collected as the cell collects them. ``batch`` and ``overrides``
    (:class:`ACFConfig` settings) replace the cell's, for tiny test sizes."""
    from actlib.envs import collect
    from actlib.experiments.factorization import DOMAINS, TOY_DBN_DOMAINS, make_cell
    from actlib.methods.acf import ACFConfig, acf, observation_mean

    cell = make_cell(domain, "acf", mode=mode)
    data = collect(domain, n, seed=cell.data_seed)
    config = ACFConfig(n_factors={**DOMAINS, **TOY_DBN_DOMAINS}[domain], n_actions=int(data.action.max()) + 1,
                       **{**dict(cell.method_config), **(overrides or {})})
    method = acf(config, data.obs.shape[1:], input_mean=observation_mean(data.obs))
    arrays = {"obs": data.obs, "action": data.action, "next_obs": data.next_obs}
    return _StepCase(method, config, arrays, batch or cell.batch_size)


def _camp_case(mode: str, n: int | None = None, batch: int | None = None,
               overrides: dict[str, Any] | None = None) -> _StepCase:
    """CAMP as :func:`actlib.experiments.camp.run_cell` builds it for the Pinball cell of ``mode``,
    on ``n`` option executions (default: the quick cell's dataset); ``overrides``:
    :class:`CAMPConfig` settings."""
    from actlib.experiments.camp import collect_options, make_cell
    from actlib.methods.camp import CAMPConfig, camp, camp_batches

    cell = make_cell("pinball", mode=mode)
    data = collect_options(cell, n or make_cell("pinball", mode="quick").n_data, cell.data_seed)
    config = CAMPConfig(latent_dim=cell.latent_dim, n_options=data.n_options, noise_std=cell.noise_std,
                        encoder=cell.encoder, **(overrides or {}))
    arrays = camp_batches(data)
    arrays["reward"] = arrays["reward"] * np.float32(cell.reward_scale)
    method = camp(config, data.obs_shape, input_mean=data.obs.mean(0))
    return _StepCase(method, config, arrays, batch or cell.batch_size)


def _nms_case(env_name: str, mode: str, n: int | None = None, batch: int | None = None,
              overrides: dict[str, Any] | None = None) -> _StepCase:
    """NMS-ACF energies as Chapter 6's cube cell of ``mode`` trains them (its κ set, batch and
    model settings), on the segments of ``n`` collected steps (default: the quick cell's);
    ``overrides``: :class:`NMSACFConfig` settings."""
    from actlib.envs.cube import collect_cube, phase_names
    from actlib.experiments.nms import cube_batch, make_cube_cell
    from actlib.methods.nms_acf import NMSACFConfig, nms_acf

    cell = make_cube_cell(env_name, mode)
    data = collect_cube(env_name, n or make_cube_cell(env_name, "quick").n_train, seed=cell.data_seed)
    arrays, _ = cube_batch(data, cell.kappas)
    config = NMSACFConfig(n_factors=len(data.factor_blocks), block=3, action_dim=arrays["action"].shape[-1],
                          max_steps=max(cell.kappas), n_phases=len(phase_names(len(data.factor_blocks) - 1)),
                          **{**dict(cell.model_config), **(overrides or {})})
    return _StepCase(nms_acf(config, arrays["obs"].shape[1]), config, arrays, batch or cell.batch_size)


def bench_acf(repeats: int, domain: str, *, modes: Sequence[str] = MODES, n: int = 4_096,
              batch: int | None = None, overrides: dict[str, Any] | None = None, iters: int | None = None,
              compiler_options: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """ACF's training throughput on ``domain`` per mode, with the achieved GFLOP/s.

    ``n`` transitions; ``batch``, ``overrides`` (config settings), ``iters`` (steps per timed run)
    and ``compiler_options`` (:func:`_compile_step`) replace the cells' for tiny test sizes; the
    same holds for :func:`bench_camp` and :func:`bench_nms`."""
    return _throughput(lambda mode: _acf_case(domain, mode, n, batch, overrides), repeats, modes=modes, iters=iters,
                       flops=True, compiler_options=compiler_options)


def bench_camp(repeats: int, *, modes: Sequence[str] = MODES, n: int | None = None,
               batch: int | None = None, overrides: dict[str, Any] | None = None, iters: int | None = None,
               compiler_options: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """CAMP's training throughput on Pinball option data per mode (``n`` option executions)."""
    return _throughput(lambda mode: _camp_case(mode, n, batch, overrides), repeats, modes=modes, iters=iters,
                       compiler_options=compiler_options)


def bench_nms(repeats: int, env_name: str = "cube-double", *, modes: Sequence[str] = MODES,
              n: int | None = None, batch: int | None = None, overrides: dict[str, Any] | None = None,
              iters: int | None = None, compiler_options: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """NMS-ACF's training throughput on ``env_name`` segments per mode (``n`` collected steps)."""
    return _throughput(lambda mode: _nms_case(env_name, mode, n, batch, overrides), repeats, modes=modes, iters=iters,
                       compiler_options=compiler_options)



def bench_acf_parts(repeats: int, domains: Sequence[str] = ACF_DOMAINS, *, n: int = 4_096,
                    batch: int | None = None, overrides: dict[str, Any] | None = None, iters: int | None = None,
                    compiler_options: dict[str, Any] | None = None) -> dict[str, dict[str, float]]:
    """Where an ACF training step's time goes, per domain (Chapter 3's full cell).

    Times the whole step (:func:`_compile_step`) and, compiled on its own, the encoder's share
    of it: the gradient of ``f_phi`` on both observations of the batch (``[B, *obs] -> [B, K]``
    twice, forward and backward; the cotangents are ones, which costs the same as the loss's).
    The rest of the step is the energies, the policy head, the four losses and the AdamW update.
    Returns per domain ``step_s``, ``step_gflops``, ``encoder_s``, ``encoder_gflops`` (XLA's
    FLOP counts) and ``encoder_share`` (``encoder_s / step_s``)."""
    return {domain: _acf_parts(_acf_case(domain, "full", n, batch, overrides), repeats, iters, compiler_options)
            for domain in domains}


def _acf_parts(case: _StepCase, repeats: int, iters: int | None, compiler_options) -> dict[str, float]:
    """:func:`bench_acf_parts` on one cell's step."""
    step = _compile_step(case.method.loss, case.method.init, case.data, case.batch_size,
                         compiler_options=compiler_options)
    step_s = step.seconds(repeats, iters)
    obs, next_obs = (jnp.asarray(case.data[k][:case.batch_size]) for k in ("obs", "next_obs"))
    encode = case.method.encode
    grad = jax.grad(lambda p, o, o2: encode(p, o).sum() + encode(p, o2).sum())
    encoder = jax.jit(grad).lower(step.params, obs, next_obs).compile(compiler_options)
    calls = iters or 10
    _, encoder_s = _median_time(lambda: [encoder(step.params, obs, next_obs) for _ in range(calls)][-1], repeats)
    encoder_s /= calls
    return {"step_s": step_s, "step_gflops": step.flops() / step_s / 1e9, "encoder_s": encoder_s,
            "encoder_gflops": _flops(encoder) / encoder_s / 1e9, "encoder_share": encoder_s / step_s}


def _peer_case(case, n: int = 2_048) -> _StepCase:
    """Our method at a :class:`actlib.bench_peers.PeerCase`'s sizes, on random data of its shapes
    (a step's cost depends on the shapes only): float features or uint8 pixels."""
    from actlib.methods.acf import observation_mean
    from actlib.methods.dms import DMSConfig, dms
    from actlib.methods.markov import MarkovConfig, markov

    rng = np.random.default_rng(0)
    rows = max(n, case.batch_size)
    pixels = len(case.obs_shape) == 3
    draw = ((lambda: rng.integers(0, 256, (rows, *case.obs_shape), dtype=np.uint8)) if pixels
            else (lambda: rng.standard_normal((rows, *case.obs_shape)).astype(np.float32)))
    data = {"obs": draw(), "action": rng.integers(0, case.n_actions, rows).astype(np.int32), "next_obs": draw()}
    if case.method == "dms":
        config = DMSConfig(case.n_factors, case.n_actions, **case.config)
        built = dms(config, case.obs_shape)
    else:
        config = MarkovConfig(case.n_factors, case.n_actions, **case.config)
        built = markov(config, case.obs_shape, input_mean=observation_mean(data["obs"]))
    return _StepCase(built, config, data, case.batch_size)


def bench_peers(repeats: int, cases: Sequence[Any] | None = None, *, iters: int | None = None,
                compiler_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Our DMS and Markov training steps against the same networks and losses in eager PyTorch on
    one thread (:mod:`actlib.bench_peers`), at the sizes of ``cases`` (default
    :data:`actlib.bench_peers.PEER_CASES`). Per case label: ``actlib_steps_per_s``,
    ``peer_steps_per_s``, ``ratio`` (ours / theirs) and both parameter counts. Without PyTorch:
    ``{"skipped": reason}``."""
    try:
        from actlib import bench_peers as peers
    except ImportError as error:
        return {"skipped": str(error)}
    out: dict[str, Any] = {}
    for case in cases or peers.PEER_CASES:
        ours = _peer_case(case)
        step = _compile_step(ours.method.loss, ours.method.init, ours.data, ours.batch_size,
                             compiler_options=compiler_options)
        our_s = step.seconds(repeats, iters)
        model = peers.build_peer(case, ours.data)
        their_s = peers.peer_step_seconds(model, ours.data, case.batch_size, repeats, iters or 5)
        out[case.label] = {"actlib_steps_per_s": 1 / our_s, "peer_steps_per_s": 1 / their_s, "ratio": their_s / our_s,
                           "actlib_params": int(sum(np.size(x) for x in jax.tree_util.tree_leaves(step.params))),
                           "peer_params": peers.parameter_count(model)}
    return out


#: Chapter 3's full cells that :func:`bench_seeds` times: (domain, method).
SEED_CELLS = (("grid2d", "acf"), ("fourrooms", "acf"), ("taxi", "gcl"), ("taxi", "vae"))


def bench_seeds(repeats: int, cells: Sequence[tuple[str, str]] = SEED_CELLS, n_seeds: int = 5,
                batch: int | None = None, n: int = 1_024, iters: int | None = None,
                compiler_options: dict[str, Any] | None = None) -> dict[str, dict[str, float]]:
    """Per ``"domain/method"`` cell (its full-mode step): seconds of one step of ``n_seeds`` seeds
    under one ``vmap`` (``fit(seed_batching="vmap")``) against ``n_seeds`` times one single-seed
    step (``seed_batching="sequential"``), and ``speedup``, the ratio (below 1: vmap is slower)."""
    out = {}
    for domain, method in cells:
        case = _method_case(domain, method, n, batch)
        one = _compile_step(case.method.loss, case.method.init, case.data, case.batch_size,
                            compiler_options=compiler_options).seconds(repeats, iters)
        together = _compile_step(case.method.loss, case.method.init, case.data, case.batch_size, n_seeds,
                                 compiler_options=compiler_options).seconds(repeats, iters)
        out[f"{domain}/{method}"] = {"sequential_step_s": n_seeds * one, "vmap_step_s": together,
                                     "speedup": n_seeds * one / together, "n_seeds": n_seeds}
    return out


def _method_case(domain: str, method: str, n: int = 4_096, batch: int | None = None) -> _StepCase:
    """Chapter 3's full ``method`` cell on ``domain`` (a baseline or ACF), on ``n`` transitions."""
    from actlib.envs import collect
    from actlib.experiments.factorization import METHODS, make_cell, n_factors
    from actlib.methods.acf import observation_mean

    cell = make_cell(domain, method, mode="full")
    data = collect(domain, n, seed=cell.data_seed)
    built = METHODS[method](n_factors(domain), int(data.action.max()) + 1, data.obs.shape[1:],
                            input_mean=observation_mean(data.obs), **dict(cell.method_config))
    arrays = {"obs": data.obs, "action": data.action, "next_obs": data.next_obs}
    return _StepCase(built, built.config, arrays, batch or cell.batch_size)


def _call_and_scan_step_seconds(case: _StepCase, repeats: int, length: int,
                                compiler_options: dict[str, Any] | None) -> dict[str, float]:
    step, optimizer = _training_step(case.method.loss, case.data, case.batch_size)
    params = _run_once(case.method.init, jax.random.key(0))
    carry = (params, _run_once(optimizer.init, params))
    keys = jax.random.split(jax.random.key(1), length)
    one = jax.jit(lambda c, key: step(*c, key)).lower(carry, keys[0]).compile(compiler_options)
    scan = jax.jit(lambda c, ks: jax.lax.scan(lambda c_, k: (step(*c_, k), None), c, ks)[0]
                   ).lower(carry, keys).compile(compiler_options)

    def calls():
        c = carry
        for i in range(length):
            c = one(c, keys[i])
        return jax.block_until_ready(c)

    call_s = _median_time(calls, repeats)[1] / length
    scan_s = _median_time(lambda: jax.block_until_ready(scan(carry, keys)), repeats)[1] / length
    return {"call_step_s": call_s, "scan_step_s": scan_s, "scan_slowdown": scan_s / call_s}


def bench_loop(repeats: int, domain: str = "grid2d", methods: Sequence[str] = ("acf", "vae"),
               n: int = 4_096, batch: int | None = None, length: int = 10,
               compiler_options: dict[str, Any] | None = None) -> dict[str, dict[str, float]]:
    """Per method: seconds per step as its own jitted call (``call_step_s``) and inside a
    ``lax.scan`` of ``length`` steps (``scan_step_s``), the same step on the same fixed minibatch,
    and their ratio ``scan_slowdown``."""
    return {method: _call_and_scan_step_seconds(_method_case(domain, method, n, batch), repeats, length,
                                                compiler_options)
            for method in methods}


def bench_nash(repeats: int, domain: str = "dbn_lower_triangular", n: int = 8_192,
               iters: int | None = None) -> dict[str, float]:
    from actlib.methods.nash_acf import NashACFConfig, nash_acf, sparsity_signals

    case = _acf_case(domain, "quick", n)
    pretrain, arrays = case.method, case.data
    n_actions, n_factors = pretrain.config.n_actions, pretrain.config.n_factors
    figures = {"acf_step_s": _step_seconds(pretrain.loss, pretrain.init, arrays, case.batch_size, repeats, iters)}
    params = _run_once(pretrain.init, jax.random.key(0))
    z, z_next = pretrain.encode(params, arrays["obs"]), pretrain.encode(params, arrays["next_obs"])

    def signals():
        out = sparsity_signals(pretrain.energy, params, z, arrays["action"], z_next, n_actions=n_actions)
        return jax.block_until_ready(out.cross_hessian)

    _, signals_s = _median_time(signals, repeats)
    figures["signals_per_transition_s"] = signals_s / len(z)
    signal_arrays = sparsity_signals(pretrain.energy, params, z, arrays["action"], z_next,
                                     n_actions=n_actions)._asdict()
    for layers in (0, 2):
        method = nash_acf(NashACFConfig(n_factors, n_actions, adapter_layers=layers, adapter_hidden=32))
        figures[f"adapter{layers}_step_s"] = _step_seconds(method.loss, method.init, signal_arrays,
                                                           min(256, len(z)), repeats, iters)
    return figures


# ------------------------------------------------------------------------------------------------
# Metric scaling
# ------------------------------------------------------------------------------------------------
def growth_exponent(sizes: Sequence[float], seconds: Sequence[float]) -> float:
    """Least-squares slope of ``log seconds`` against ``log sizes``: ``p`` in ``t ≈ c · size^p``.

    NaN with fewer than two distinct sizes or a time that is not a finite positive number.
    """
    x, y = np.asarray(sizes, np.float64), np.asarray(seconds, np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"sizes and seconds must be 1-D of equal length; got {x.shape} and {y.shape}")
    if len(np.unique(x)) < 2 or not (np.all(np.isfinite(y)) and np.all(y > 0) and np.all(x > 0)):
        return float("nan")
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def _metric_data(n: int, k: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(z, s)``: K uniform factors and a noisy monotone warp of them as latents (every
    regressor has something to fit)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1.0, 1.0, (n, k))
    return np.tanh(1.5 * s) + 0.05 * rng.normal(size=(n, k)), s


def _scaling(call: Callable[[np.ndarray, np.ndarray], object], points: Sequence[tuple[int, int]], axis: int,
             repeats: int, warmup: bool) -> dict[str, Any]:
    """Median seconds of ``call(z, s)`` on :func:`_metric_data` at each ``(n, k)`` point (the data
    are drawn before the clock starts) and the growth exponent along ``axis`` (0: N, 1: K); NaN
    when the change from the first to the last point is within the spread of their repeats."""
    medians, spreads = [], []
    for n, k in points:
        z, s = _metric_data(n, k)
        _, times = _timed_runs(lambda z=z, s=s: call(z, s), repeats, warmup=warmup)
        medians.append(statistics.median(times))
        spreads.append(math.log(max(times) / min(times)))
    sizes = [point[axis] for point in points]
    exponent = growth_exponent(sizes, medians)
    if abs(math.log(medians[-1] / medians[0])) <= max(spreads[0], spreads[-1]):
        exponent = float("nan")  # the growth is swamped by timing noise
    return {"sizes": sizes, "seconds": medians, "exponent": exponent}


def bench_metrics(repeats: int, *, ns: Sequence[int] = (1_000, 4_000, 16_000), ks: Sequence[int] = (4, 8, 16),
                  k_at: int = 10, n_at: int = 4_000, r2_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Seconds of ``r2_matrix`` and ``mi_matrix`` vs N (at K = ``k_at``) and vs K (at N = ``n_at``),
    with the fitted growth exponents. ``r2_kwargs``: extra :func:`actlib.metrics.r2_matrix`
    settings (e.g. the linear regressor, in tests). ``mi_matrix`` compiles nothing: no warm-up
    run at every point, one tiny call before any (it imports scikit-learn)."""
    from actlib.metrics import mi_matrix, r2_matrix

    calls = {
        "r2_matrix": (lambda z, s: r2_matrix(z, s, seed=0, **(r2_kwargs or {})), True),
        "mi_matrix": (lambda z, s: mi_matrix(s, z, seed=0), False),
    }
    mi_matrix(*_metric_data(64, 2), seed=0)  # its first call imports scikit-learn: not timed
    out: dict[str, Any] = {"k_at": k_at, "n_at": n_at}
    for name, (call, warmup) in calls.items():
        out[name] = {"n": _scaling(call, [(n, k_at) for n in ns], 0, repeats, warmup),
                     "k": _scaling(call, [(n_at, k) for k in ks], 1, repeats, warmup)}
    return out


# ------------------------------------------------------------------------------------------------
# The table
# ------------------------------------------------------------------------------------------------
Row = tuple[str, str, str]


def _worker_load(steps: int) -> dict[str, Any]:
    """In a worker of :func:`bench_workers`: train the ``fit`` MLP for ``steps`` steps twice (a
    warm-up that compiles, then the timed run); the timed run's CPU seconds (all threads of the
    process) per wall second, the process's cores and its thread count."""
    import resource

    loss, init, data = _fit_problem()
    run = lambda: fit(loss, init, data, steps=steps, batch_size=256, chunk_size=steps, progress=False)  # noqa: E731
    run()
    before, wall = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    run()
    after, wall = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter() - wall
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    threads = len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else -1
    return {"cpu_per_wall": cpu / wall, "wall_s": wall, "cores": cores, "threads": threads}


def bench_workers(repeats: int, steps: int = 3_000, n_workers: int | None = None) -> dict[str, Any]:
    """Per worker of :func:`actlib.reproduce.one_core_pool` (``n_workers``, default one per usable
    core, at most 2), all training at once: the median and the largest CPU/wall ratio over
    ``repeats`` rounds, its cores and threads (:func:`_worker_load`)."""
    from actlib.reproduce import one_core_pool

    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    n = n_workers or min(2, usable)
    rounds: list[list[dict[str, Any]]] = []
    with one_core_pool(n) as pool:
        for _ in range(repeats):
            futures = [pool.submit(_worker_load, steps) for _ in range(n)]
            rounds.append(sorted((f.result() for f in futures), key=lambda r: r["cores"]))
    out = {}
    for index in range(n):
        ratios = [round_[index]["cpu_per_wall"] for round_ in rounds]
        out[f"worker {index}"] = {"median_cpu_per_wall": statistics.median(ratios), "max_cpu_per_wall": max(ratios),
                                  "cores": rounds[-1][index]["cores"], "threads": rounds[-1][index]["threads"]}
    return out


def _rows_workers(by_worker: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    return [(f"{name} (cores {', '.join(map(str, f['cores']))}; {f['threads']} threads)",
             f"{f['median_cpu_per_wall']:.2f} (max {f['max_cpu_per_wall']:.2f})",
             "CPU s per wall s while all workers train (at most 1.0 on one core)")
            for name, f in by_worker.items()]


def _rows_fit(f: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    return [
        ("fit: 64-256-256-10 MLP, batch 256, AdamW", f"{f['fit_steps_per_s']:,.0f}", "steps/s"),
        ("fit: samples per second", f"{f['fit_samples_per_s']:,.0f}", "samples/s"),
        ("fit: achieved compute", f"{f['fit_gflops']:.1f}", "GFLOP/s"),
        ("jnp.dot 256x256 ceiling, same machine", f"{f['dot_gflops']:.1f}", "GFLOP/s"),
        ("fit / dot ratio", f"{f['fit_gflops'] / f['dot_gflops']:.2f}", "ratio"),
        ("fit: first call incl. compile (2,000 steps)", f"{f['fit_first_call_s']:.2f}", "s"),
    ]


def _rows_r2(f: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    return [("r2_matrix K=10, N=10,000 (median)", f"{f['r2_median_s']:.2f}", "s"),
            ("r2_matrix first call incl. compile", f"{f['r2_first_call_s']:.2f}", "s")]


def _throughput_rows(label: str, by_mode: dict[str, dict[str, Any]], detail: Callable[[str], str]) -> list[Row]:
    rows = []
    for mode, f in by_mode.items():
        note = f"transitions/s (batch {f['batch_size']}{detail(mode)})"
        if f["same_as"]:
            note = f"transitions/s: same step as {f['same_as']} (batch, widths); only data and steps differ"
        rows.append((f"{label}, {mode} cell", f"{f['transitions_per_s']:,.0f}", note))
    return rows


def _rows_acf(by_domain: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    rows: list[Row] = []
    for domain, by_mode in by_domain.items():
        rows += _throughput_rows(f"ACF on {domain} pixels", by_mode, lambda mode: "")
    dot = results.get("fit", {}).get("dot_gflops")
    for domain, by_mode in by_domain.items():
        for mode, f in by_mode.items():
            if f["same_as"]:
                continue
            ratio = f" ({f['gflops'] / dot:.2f} of dot)" if dot else ""
            rows.append((f"ACF step on {domain}, {mode} cell: achieved compute", f"{f['gflops']:.1f}",
                         f"GFLOP/s{ratio}"))
    return rows


def _rows_acf_parts(by_domain: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    rows: list[Row] = []
    for domain, f in by_domain.items():
        rows += [(f"ACF step on {domain}, full cell", f"{f['step_s'] * 1e3:.2f}", f"ms ({f['step_gflops']:.1f} GFLOP/s)"),
                 ("  its encoder, forward + backward", f"{f['encoder_s'] * 1e3:.2f}",
                  f"ms ({f['encoder_gflops']:.1f} GFLOP/s; {f['encoder_share']:.0%} of the step; the rest: "
                  "energies, policy, losses, AdamW)")]
    return rows


def _rows_peers(by_case: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    if "skipped" in by_case:
        return [("peers (PyTorch counterparts)", "skipped", by_case["skipped"])]
    return [(label, f"{f['actlib_steps_per_s']:,.2f} / {f['peer_steps_per_s']:,.2f} = {f['ratio']:.2f}x",
             f"steps/s, actlib / PyTorch eager on 1 thread ({f['actlib_params']:,} / {f['peer_params']:,} parameters)")
            for label, f in by_case.items()]


def _rows_camp(by_mode: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    return _throughput_rows("CAMP on Pinball options", by_mode, lambda mode: ", 32x32 pixels, MLP encoder")


def _rows_nms(by_mode: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    from actlib.experiments.nms import make_cube_cell

    kappas = lambda mode: ", kappa " + ", ".join(map(str, sorted(make_cube_cell("cube-double", mode).kappas)))  # noqa: E731
    rows = _throughput_rows("NMS-ACF on cube-double segments", by_mode, kappas)
    if {"quick", "full"} <= set(by_mode):
        rows.append(("  full / quick step time", f"{by_mode['full']['step_s'] / by_mode['quick']['step_s']:.2f}",
                     "ratio"))
    return rows


def _two_way_rows(label: str, ways: str, first_s: float, second_s: float, unit: str,
                  ratio_name: str, ratio: float, ratio_note: str) -> list[Row]:
    """Two rows: the same step timed two ways (``first_s / second_s`` in ms), then their ratio."""
    return [(f"{label}, {ways}", f"{first_s * 1e3:.1f} / {second_s * 1e3:.1f}", unit),
            (f"  {label}: {ratio_name}", f"{ratio:.2f}", ratio_note)]


def _rows_seeds(by_cell: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    return [row for cell, f in by_cell.items()
            for row in _two_way_rows(f"{cell}, {f['n_seeds']} seeds", "one after another / in one vmap",
                                     f["sequential_step_s"], f["vmap_step_s"], "ms per step of all seeds",
                                     "vmap speed-up", f["speedup"], "x (below 1: vmap is slower)")]


def _rows_loop(by_method: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    return [row for method, f in by_method.items()
            for row in _two_way_rows(f"{method} on grid2d", "one jitted call per step / in a lax.scan",
                                     f["call_step_s"], f["scan_step_s"], "ms/step",
                                     "scan / call", f["scan_slowdown"], "x (above 1: the scan is slower)")]


def _rows_nash(f: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    return [
        ("ACF step on dbn_lower_triangular (batch 128)", f"{f['acf_step_s'] * 1e3:.2f}", "ms"),
        ("Nash-ACF linear adapter step (batch 256)", f"{f['adapter0_step_s'] * 1e3:.2f}", "ms"),
        ("  relative to one ACF step", f"{f['adapter0_step_s'] / f['acf_step_s']:.2f}", "x"),
        ("Nash-ACF 2-layer coupling adapter step", f"{f['adapter2_step_s'] * 1e3:.2f}", "ms"),
        ("  relative to one ACF step", f"{f['adapter2_step_s'] / f['acf_step_s']:.2f}", "x"),
        ("frozen-energy signals, per transition (once)", f"{f['signals_per_transition_s'] * 1e6:.1f}", "us"),
    ]


def _rows_metrics(f: dict[str, Any], results: dict[str, Any]) -> list[Row]:
    rows: list[Row] = []
    for name in ("r2_matrix", "mi_matrix"):
        for axis, fixed in (("n", f"K={f['k_at']}"), ("k", f"N={f['n_at']:,}")):
            scaling = f[name][axis]
            for size, seconds in zip(scaling["sizes"], scaling["seconds"], strict=True):
                point = f"N={size:,}, {fixed}" if axis == "n" else f"K={size}, {fixed}"
                rows.append((f"{name} {point}", f"{seconds:.2f}", "s (median)"))
            rows.append((f"  {name} growth exponent vs {axis.upper()}", f"{scaling['exponent']:.2f}",
                         f"slope of log t vs log {axis.upper()} ({fixed}; nan: within timing noise)"))
    return rows


_RUNNERS: dict[str, tuple[Callable[[int], Any], Callable[[Any, dict[str, Any]], list[Row]]]] = {
    "fit": (bench_fit, _rows_fit),
    "r2": (bench_r2, _rows_r2),
    "acf": (lambda repeats: {d: bench_acf(repeats, d) for d in ACF_DOMAINS}, _rows_acf),
    "acf_parts": (bench_acf_parts, _rows_acf_parts),
    "camp": (bench_camp, _rows_camp),
    "nms": (bench_nms, _rows_nms),
    "seeds": (bench_seeds, _rows_seeds),
    "loop": (bench_loop, _rows_loop),
    "nash": (bench_nash, _rows_nash),
    "metrics": (bench_metrics, _rows_metrics),
    "workers": (bench_workers, _rows_workers),
    "peers": (bench_peers, _rows_peers),
}


def _table(rows: list[Row]) -> str:
    header: Row = ("benchmark", "figure", "unit or note")
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(2)]
    lines = [f"| {header[0]:<{widths[0]}} | {header[1]:>{widths[1]}} | {header[2]} |",
             f"|{'-' * (widths[0] + 2)}|{'-' * (widths[1] + 1)}:|---|"]
    lines += [f"| {name:<{widths[0]}} | {figure:>{widths[1]}} | {note} |" for name, figure, note in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (median), default 3")
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=BENCHMARKS,
                        help=f"run only these benchmarks, of: {', '.join(BENCHMARKS)}")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1; got {args.repeats}")
    chosen = [name for name in BENCHMARKS if name in (args.only or BENCHMARKS)]
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPU cores ({usable} usable), "
          f"{platform.python_version()}, JAX {jax.__version__} on {jax.devices()[0].platform}")
    wall, cpu = time.perf_counter(), time.process_time()
    results: dict[str, Any] = {}
    for name in chosen:
        print(f"running {name} ...", end=" ", file=sys.stderr, flush=True)
        start, start_cpu = time.perf_counter(), time.process_time()
        results[name] = _RUNNERS[name][0](args.repeats)
        print(f"{time.perf_counter() - start:.0f} s wall, {time.process_time() - start_cpu:.0f} s CPU",
              file=sys.stderr, flush=True)
    rows = [row for name in chosen for row in _RUNNERS[name][1](results[name], results)]
    print(f"median of {args.repeats} runs after a warm-up; load average {os.getloadavg()[0]:.1f}; "
          f"{time.perf_counter() - wall:.0f} s wall, {time.process_time() - cpu:.0f} s CPU\n")
    print(_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
