"""Reliability under misuse, continued: generated bad data for the Chapter 5-6 models and domains.

``tests/test_reliability.py`` fuzzes the metrics, Transitions, every method config, the image and
toy-DBN environments' ``step`` and the collectors' sizes. This file throws data that is bad *by
construction* (a NaN or Inf at a drawn index, a wrong rank, a mismatched length, an empty array,
a complex / text / object dtype, a float or out-of-range index, a non-positive size, a reset state
of the wrong size...) at what those tests do not reach:

* CAMP (``actlib.methods.camp``): ``camp_batches``, ``previous_index``, ``camp`` and its loss'
  batch, the critic kernels;
* NMS-ACF and the phase-conditioned Nash adapter: ``segment_batch``, ``nms_acf`` and its loss,
  ``score_signals``, ``stratify``, ``block_norms``, ``phase_objective``, the adapter's loss;
* ``actlib.ddqn`` (config, ``act``, the replay buffer, the targets, the training loop's sizes) and
  ``actlib.abstract_mdp`` (``abstract_state``, ``LatentGoal``, the latent task environments);
* Pinball, Antmaze and the cube domains, with their option collectors and ``OptionTransitions``.

Every call must raise ``ValueError`` / ``TypeError`` / ``KeyError`` naming the argument, without a
warning (:func:`test_reliability._refused`). Collectors get a huge size together with the bad
argument, so a check that came after the expensive work would hang instead of passing.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_reliability import FUZZ, _refused

from actlib import assets
from actlib.abstract_mdp import LatentBatchEnv, LatentGoal, LatentOptionEnv, abstract_state
from actlib.ddqn import DDQNConfig, ReplayBuffer, ddqn, ddqn_targets, evaluate, train_ddqn
from actlib.envs import collect
from actlib.envs import cube as cb
from actlib.envs import pinball as pb
from actlib.envs.options import OptionTransitions
from actlib.methods.camp import (
    CAMP_BATCH_FIELDS,
    CAMPConfig,
    camp,
    camp_batches,
    gaussian_log_density_matrix,
    info_nce,
    previous_index,
    weighted_bce,
)
from actlib.methods.nms_acf import NMSACFConfig, nms_acf, score_signals, segment_batch
from actlib.methods.phase_nash import (
    PhaseNashConfig,
    block_norms,
    phase_nash,
    phase_objective,
    stratify,
)

HUGE = 10**8  # a collection this large would run for hours: bad arguments must be refused first


# --------------------------------------------------------------------------------------------
# spoiling arrays
# --------------------------------------------------------------------------------------------

FLOAT_SPOILS = ("nan", "inf", "short", "rank", "complex", "text", "object")


def _spoil(data, good: np.ndarray, kinds=FLOAT_SPOILS):
    """``good`` spoiled in one drawn way (a NaN / Inf at a drawn index, one row short, one axis
    too many, complex, text, object); returns ``(bad, kind)``."""
    kind = data.draw(st.sampled_from(kinds))
    if kind in ("nan", "inf"):
        bad = np.array(good, np.float64)
        index = tuple(data.draw(st.integers(0, d - 1)) for d in bad.shape)
        bad[index] = np.nan if kind == "nan" else data.draw(st.sampled_from([np.inf, -np.inf]))
    elif kind == "short":
        bad = good[1:]
    elif kind == "rank":
        bad = good[..., None]
    elif kind == "complex":
        bad = good + 1j
    elif kind == "text":
        bad = "not an array"
    else:
        bad = np.array([object()] * len(good))
    return bad, kind


def _bad_index(data, high: int):
    """An index array spoiled in one drawn way: out of range, negative, float, bool or text."""
    kind = data.draw(st.sampled_from(["high", "negative", "float", "bool", "text"]))
    value = {"high": data.draw(st.integers(high, high + 50)), "negative": data.draw(st.integers(-50, -1)),
             "float": data.draw(st.floats(0.1, high - 0.1)), "bool": True, "text": "a"}[kind]
    return value, kind


# --------------------------------------------------------------------------------------------
# CAMP
# --------------------------------------------------------------------------------------------

N_OPT, D_OBS = 4, 6


def _option_dict(n=12, seed=0):
    rng = np.random.default_rng(seed)
    return {"obs": rng.normal(size=(n, D_OBS)).astype(np.float32),
            "next_obs": rng.normal(size=(n, D_OBS)).astype(np.float32),
            "option": rng.integers(0, N_OPT, n).astype(np.int32),
            "reward": rng.normal(size=n).astype(np.float32),
            "duration": rng.integers(1, 9, n).astype(np.int32),
            "initiation": rng.uniform(size=(n, N_OPT)) < 0.7,
            "episode": np.repeat(np.arange(3), n // 3).astype(np.int32)}


@FUZZ
@given(data=st.data())
def test_camp_batches_refuse_spoiled_option_data(data):
    fields = _option_dict()
    name = data.draw(st.sampled_from(sorted(fields)))
    if name in ("option", "episode"):
        kind = data.draw(st.sampled_from(["index", "short"]))
        if kind == "short":
            bad = fields[name][1:]
        else:
            value, kind = _bad_index(data, N_OPT if name == "option" else 10**6)
            if name == "episode" and kind == "high":
                value = 0.5  # any non-negative int is an episode id: use a float instead
            bad = fields[name].copy().astype(object if kind == "text" else np.asarray(value).dtype)
            bad[data.draw(st.integers(0, len(bad) - 1))] = value
    elif name == "initiation":
        kind = data.draw(st.sampled_from(["two", "short", "rank1", "nan"]))
        bad = {"two": fields[name] * 2, "short": fields[name][1:], "rank1": fields[name][:, 0],
               "nan": np.where(fields[name], np.nan, 0.0)}[kind]
    elif name == "duration" and data.draw(st.booleans()):
        bad = fields[name].copy()
        bad[data.draw(st.integers(0, len(bad) - 1))] = data.draw(st.integers(-5, 0))  # kappa >= 1
    else:
        bad, _ = _spoil(data, fields[name], ("nan", "inf", "short", "complex", "text", "object"))
    _refused(lambda: camp_batches({**fields, name: bad}), name, "share N")


@FUZZ
@given(data=st.data())
def test_previous_index_refuses_non_integer_or_misshapen_episodes(data):
    n = data.draw(st.integers(1, 20))
    episode = np.sort(np.random.default_rng(n).integers(0, 4, n))
    kind = data.draw(st.sampled_from(["float", "nan", "complex", "text", "bool", "rank2", "empty", "negative"]))
    bad = {"float": episode + 0.5, "nan": np.where(episode == episode[0], np.nan, episode), "complex": episode + 1j,
           "text": "episode", "bool": episode > 1, "rank2": episode[:, None], "empty": episode[:0],
           "negative": episode - 10}[kind]
    _refused(lambda: previous_index(bad), "episode")


_CAMP_CONFIG = CAMPConfig(latent_dim=2, n_options=N_OPT, encoder="mlp", encoder_hidden=(8,), model_hidden=(8,))


@pytest.fixture(scope="module")
def camp_model():
    model = camp(_CAMP_CONFIG, (D_OBS,))
    batch = {k: jnp.asarray(v[:8]) for k, v in camp_batches(_option_dict()).items()}
    return model, model.init(jax.random.key(0)), batch


@FUZZ
@given(data=st.data())
def test_camp_constructor_refuses_bad_shapes_and_means(data):
    kind = data.draw(st.sampled_from(["size", "float", "text", "rank", "mean_size", "mean_nan"]))
    shape, mean = (D_OBS,), None
    if kind == "size":
        shape = (data.draw(st.integers(-5, 0)),)
    elif kind == "float":
        shape = (data.draw(st.floats(0.5, 10.0).filter(lambda x: not x.is_integer())),)
    elif kind == "text":
        shape = "six"
    elif kind == "rank":
        shape = (2,) * data.draw(st.sampled_from([0, 4, 5]))
    elif kind == "mean_size":
        mean = np.zeros(data.draw(st.integers(1, 12).filter(lambda k: k != D_OBS)))
    else:
        mean = np.zeros(D_OBS)
        mean[data.draw(st.integers(0, D_OBS - 1))] = np.nan
    _refused(lambda: camp(_CAMP_CONFIG, shape, input_mean=mean), "obs_shape", "input_mean")


@FUZZ
@given(data=st.data())
def test_camp_loss_refuses_misshapen_batches_before_tracing(camp_model, data):
    model, params, batch = camp_model
    name = data.draw(st.sampled_from(CAMP_BATCH_FIELDS))
    kind = data.draw(st.sampled_from(["missing", "short", "width", "single"]))
    if kind == "missing":
        bad = {k: v for k, v in batch.items() if k != name}
    elif kind == "short":
        bad = {**batch, name: batch[name][1:]}
    elif kind == "width":
        bad = {**batch, name: batch[name][..., None] if batch[name].ndim == 1 else batch[name][..., :-1]}
    else:
        name, bad = "samples", {k: v[:1] for k, v in batch.items()}  # InfoNCE needs two
    _refused(lambda: model.loss(params, bad, jax.random.key(1)), name, "option")


@FUZZ
@given(data=st.data())
def test_camp_critic_kernels_refuse_mismatched_shapes(data):
    n, d = data.draw(st.integers(1, 6)), data.draw(st.integers(1, 4))
    which = data.draw(st.sampled_from(["info_nce", "weighted_bce", "gaussian"]))
    off = data.draw(st.integers(1, 3))
    if which == "info_nce":
        shape = data.draw(st.sampled_from([(n,), (n, n + off), (0, 0), (n, n, 1)]))
        _refused(lambda: info_nce(jnp.zeros(shape)), "scores")
    elif which == "weighted_bce":
        _refused(lambda: weighted_bce(jnp.zeros((n, d)), jnp.zeros((n, d + off), bool)), "logits")
    else:
        _refused(lambda: gaussian_log_density_matrix(jnp.zeros((n, d)), jnp.zeros((n, d + off)),
                                                     jnp.zeros((n, d))), "log_std")


# --------------------------------------------------------------------------------------------
# NMS-ACF and the phase-conditioned adapter
# --------------------------------------------------------------------------------------------

M, T, DA, DX, PHASES = 6, 3, 2, 5, 2
_NMS_CONFIG = NMSACFConfig(n_factors=2, action_dim=DA, max_steps=T, n_phases=PHASES, n_negatives=2,
                           encoder_hidden=(8,), energy_width=4, context_hidden=(4,), next_hidden=(4,),
                           summary_features=4, head_dim=2, decoder_hidden=(4,))


def _segments(seed=0):
    rng = np.random.default_rng(seed)
    return dict(obs=rng.normal(size=(M, DX)), actions=rng.normal(size=(M, T, DA)), next_obs=rng.normal(size=(M, DX)),
                phase=rng.integers(0, PHASES, M), kappa=rng.integers(1, T + 1, M))


@FUZZ
@given(data=st.data())
def test_segment_batch_refuses_spoiled_segments(data):
    args = _segments()
    name = data.draw(st.sampled_from(["obs", "actions", "next_obs", "phase", "kappa", "mask"]))
    if name in ("obs", "actions", "next_obs"):
        kind = data.draw(st.sampled_from(FLOAT_SPOILS + ("empty",)))
        bad = args[name][:, :0] if kind == "empty" else _spoil(data, args[name], (kind,))[0]
    elif name == "phase":
        value, _ = _bad_index(data, PHASES)
        bad = args["phase"].astype(object if isinstance(value, str) else np.asarray(value).dtype)
        bad[data.draw(st.integers(0, M - 1))] = value
    elif name == "kappa":
        bad = args["kappa"].copy()
        bad[data.draw(st.integers(0, M - 1))] = data.draw(st.sampled_from([0, -1, T + 1, T + 7]))
        if data.draw(st.booleans()):
            bad = bad + 0.5
    else:
        mask = np.ones((M, T))
        kind = data.draw(st.sampled_from(["nan", "above_one", "negative", "shape"]))
        index = (data.draw(st.integers(0, M - 1)), data.draw(st.integers(0, T - 1)))
        mask[index] = {"nan": np.nan, "above_one": 2.0, "negative": -0.5, "shape": 1.0}[kind]
        bad = mask[:, :-1] if kind == "shape" else mask
    call_args = {**args, name: bad}
    _refused(lambda: segment_batch(call_args["obs"], call_args["actions"], call_args["next_obs"],
                                   phase=call_args["phase"], kappa=call_args["kappa"], mask=call_args.get("mask"),
                                   n_phases=PHASES), name)


@pytest.fixture(scope="module")
def nms_model():
    method = nms_acf(_NMS_CONFIG, DX)
    return method, method.init(jax.random.key(0)), segment_batch(**_segments())


@FUZZ
@given(data=st.data())
def test_nms_acf_refuses_bad_sizes_and_misshapen_batches(nms_model, data):
    method, params, batch = nms_model
    kind = data.draw(st.sampled_from(["obs_dim", "chunk_size", "missing", "field", "single"]))
    if kind == "obs_dim":
        bad = data.draw(st.one_of(st.integers(-5, 0), st.floats(0.5, 9.5).filter(lambda x: not x.is_integer())))
        _refused(lambda: nms_acf(_NMS_CONFIG, bad), "obs_dim")
    elif kind == "chunk_size":
        bad = data.draw(st.one_of(st.integers(-5, 0), st.just(2.5), st.just("64")))
        _refused(lambda: score_signals(method, params, batch, chunk_size=bad), "chunk_size")
    elif kind == "missing":
        name = data.draw(st.sampled_from(sorted(batch)))
        _refused(lambda: method.loss(params, {k: v for k, v in batch.items() if k != name}, jax.random.key(0)), name)
    elif kind == "field":
        name = data.draw(st.sampled_from(sorted(batch)))
        value = batch[name]
        bad = value[1:] if value.ndim == 1 or data.draw(st.booleans()) else value[..., :-1]  # N or last axis
        _refused(lambda: method.loss(params, {**batch, name: bad}, jax.random.key(0)), name)
    else:
        _refused(lambda: method.loss(params, {k: v[:1] for k, v in batch.items()}, jax.random.key(0)), "segments")


def _signals(n=10):
    rng = np.random.default_rng(0)
    return {"z": rng.normal(size=(n, 3)), "z_next": rng.normal(size=(n, 3)),
            "cross_hessian": rng.normal(size=(n, 3, 3)), "score_difference": rng.normal(size=(n, 1, 3))}


@FUZZ
@given(data=st.data())
def test_stratify_refuses_bad_phases_sizes_and_signals(data):
    signals, phase = _signals(), np.array([0, 1] * 5)
    kind = data.draw(st.sampled_from(["phase", "short", "rank2", "rows", "n_phases", "signal"]))
    kwargs = dict(n_phases=2, rows=4)
    if kind == "phase":
        value, _ = _bad_index(data, 2)
        bad = phase.astype(object if isinstance(value, str) else np.asarray(value).dtype)
        bad[data.draw(st.integers(0, 9))] = value
        _refused(lambda: stratify(signals, bad, **kwargs), "phase")
    elif kind in ("short", "rank2"):
        _refused(lambda: stratify(signals, phase[1:] if kind == "short" else phase[:, None], **kwargs), "phase")
    elif kind in ("rows", "n_phases"):
        bad = data.draw(st.one_of(st.integers(-5, 0), st.just(2.5), st.just(None)))
        _refused(lambda: stratify(signals, phase, **{**kwargs, kind: bad}), kind)
    else:
        name = data.draw(st.sampled_from(sorted(signals)))
        bad, _ = _spoil(data, signals[name], ("nan", "inf", "complex", "text"))
        _refused(lambda: stratify({**signals, name: bad}, phase, **kwargs), name)


@FUZZ
@given(data=st.data())
def test_block_norms_and_phase_objective_refuse_bad_arguments(data):
    which = data.draw(st.sampled_from(["block", "block_shapes", "weights", "log_eps", "disagreement", "players"]))
    u = {k: jnp.ones((2, 3)) for k in ("action", "row", "col")}
    kwargs = dict(weights=(0.5, 0.5), disagreement=(2.0, 3.0))
    if which == "block":
        bad = data.draw(st.one_of(st.integers(-4, 0), st.just(1.5)))
        _refused(lambda: block_norms(jnp.zeros((1, 4, 4)), jnp.zeros((1, 4, 2)), bad), "block")
    elif which == "block_shapes":
        shapes = data.draw(st.sampled_from([((4,), (1, 4, 2)), ((1, 4, 6), (1, 4, 2)), ((1, 4, 4), (1, 6, 2))]))
        _refused(lambda: block_norms(jnp.zeros(shapes[0]), jnp.zeros(shapes[1]), 2), "hessian")
    elif which == "weights":
        bad = data.draw(st.sampled_from([(1.0,), (0.3, 0.3, 0.4), (math.nan, 0.5), (-0.5, 1.5), "ab"]))
        _refused(lambda: phase_objective(u, **{**kwargs, "weights": bad}, objective="union_nash"), "weights")
    elif which == "log_eps":
        bad = data.draw(st.sampled_from([0.0, -1e-3, math.nan, math.inf]))
        _refused(lambda: phase_objective(u, **kwargs, log_eps=bad), "log_eps")
    elif which == "disagreement":
        bad = data.draw(st.sampled_from([(2.0,), (1.0, 2.0, 3.0), (math.nan, 1.0)]))
        _refused(lambda: phase_objective(u, **{**kwargs, "disagreement": bad}), "disagreement")
    else:
        missing = data.draw(st.sampled_from(sorted(u)))
        _refused(lambda: phase_objective({k: v for k, v in u.items() if k != missing}, **kwargs), missing)


@pytest.fixture(scope="module")
def adapter():
    method = phase_nash(PhaseNashConfig(3, 1, 2, (0.5, 0.5)))
    arrays, _ = stratify(_signals(), np.array([0, 1] * 5), n_phases=2, rows=4)
    return method, method.init(jax.random.key(0)), arrays


@FUZZ
@given(data=st.data())
def test_phase_nash_loss_refuses_unstratified_or_misshapen_batches(adapter, data):
    method, phi, arrays = adapter
    name = data.draw(st.sampled_from(sorted(arrays)))
    kind = data.draw(st.sampled_from(["missing", "unstratified", "phases", "width"]))
    bad = {"missing": None, "unstratified": arrays[name][:, 0], "phases": arrays[name][:, :1],
           "width": arrays[name][..., :-1]}[kind]
    batch = {k: v for k, v in arrays.items() if k != name} if bad is None else {**arrays, name: bad}
    _refused(lambda: method.loss(phi, batch, None), name)


# --------------------------------------------------------------------------------------------
# Double DQN and the abstract MDP
# --------------------------------------------------------------------------------------------

_DDQN_FLOATS = ("gamma", "learning_rate", "epsilon_start", "epsilon_end", "huber_delta")
_DDQN_SIZES = ("batch_size", "buffer_size", "train_every", "target_period", "epsilon_decay", "learning_starts")


@FUZZ
@given(data=st.data())
def test_ddqn_config_and_constructor_refuse_bad_numbers(data):
    kind = data.draw(st.sampled_from(["float", "size", "hidden", "builder"]))
    if kind == "float":
        name = data.draw(st.sampled_from(_DDQN_FLOATS))
        bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf, -1.0]))
        _refused(lambda: DDQNConfig(**{name: bad}), name, "epsilon")
    elif kind == "size":
        name = data.draw(st.sampled_from(_DDQN_SIZES))
        bad = data.draw(st.one_of(st.integers(-5, -1), st.just(2.5)))
        _refused(lambda: DDQNConfig(**{name: bad}), name)
    elif kind == "hidden":
        bad = data.draw(st.sampled_from([(0,), (8, -1), (2.5,), ("8",)]))
        _refused(lambda: DDQNConfig(hidden=bad), "hidden")
    else:
        name = data.draw(st.sampled_from(["obs_dim", "n_options"]))
        bad = data.draw(st.one_of(st.integers(-5, 0), st.just(2.5), st.just("3")))
        _refused(lambda: ddqn(DDQNConfig(hidden=(4,)), **{"obs_dim": 3, "n_options": 4, name: bad}), name)


@pytest.fixture(scope="module")
def agent():
    agent = ddqn(DDQNConfig(hidden=(4,), batch_size=4, learning_starts=4), 3, 4)
    return agent, agent.init(jax.random.key(0))


@FUZZ
@given(data=st.data())
def test_ddqn_act_refuses_misshapen_inputs_dead_ends_and_bad_epsilon(agent, data):
    agent, state = agent
    b = data.draw(st.integers(1, 6))
    obs, mask = np.zeros((b, 3), np.float32), np.ones((b, 4), bool)
    kind = data.draw(st.sampled_from(["obs", "mask", "dead_end", "epsilon"]))
    epsilon = 0.1
    if kind == "obs":
        obs = np.zeros((b, data.draw(st.sampled_from([1, 2, 4, 7]))), np.float32)
    elif kind == "mask":
        mask = np.ones((b, data.draw(st.sampled_from([1, 3, 5]))), bool)
    elif kind == "dead_end":
        mask[data.draw(st.integers(0, b - 1))] = False  # no executable option in that row
    else:
        epsilon = data.draw(st.sampled_from([-0.1, 1.5, math.nan]))
    _refused(lambda: agent.act(state.params, jnp.asarray(obs), jnp.asarray(mask), jax.random.key(0), epsilon),
             "obs", "mask", "epsilon")


@FUZZ
@given(data=st.data())
def test_replay_buffer_refuses_spoiled_rows_and_sizes(data):
    buffer = ReplayBuffer(8, 3, 4)
    b = 3
    rows = dict(obs=np.zeros((b, 3)), action=np.array([0, 1, 2]), reward=np.zeros(b), duration=np.ones(b),
                next_obs=np.zeros((b, 3)), terminal=np.zeros(b, bool), next_mask=np.ones((b, 4), bool))
    name = data.draw(st.sampled_from(sorted(rows) + ["capacity", "batch_size"]))
    if name == "capacity":
        bad = data.draw(st.one_of(st.integers(-3, 0), st.just(2.5)))
        _refused(lambda: ReplayBuffer(bad, 3, 4), "capacity")
        return
    if name == "batch_size":
        buffer.add(**rows)
        bad = data.draw(st.one_of(st.integers(-3, 0), st.just(2.5)))
        _refused(lambda: buffer.sample(np.random.default_rng(0), bad), "batch_size")
        return
    if name == "action":
        value, _ = _bad_index(data, 4)
        bad = rows["action"].astype(object if isinstance(value, str) else np.asarray(value).dtype)
        bad[data.draw(st.integers(0, b - 1))] = value
    elif name in ("terminal", "next_mask"):
        bad = rows[name].astype(np.float32) if data.draw(st.booleans()) else rows[name][1:]
    else:
        bad, _ = _spoil(data, rows[name], ("nan", "inf", "short", "rank", "complex", "text"))
    _refused(lambda: buffer.add(**{**rows, name: bad}), name)
    assert buffer.size == 0  # nothing stored from a refused batch


@FUZZ
@given(data=st.data())
def test_ddqn_targets_and_loops_refuse_bad_shapes_and_sizes(agent, data):
    agent, state = agent
    kind = data.draw(st.sampled_from(["targets_shape", "gamma", "decisions", "max_decisions"]))
    n = data.draw(st.integers(1, 5))
    q, mask = jnp.zeros((n, 4)), jnp.ones((n, 4), bool)
    vec = jnp.zeros(n)
    if kind == "targets_shape":
        name = data.draw(st.sampled_from(["reward", "duration", "terminal", "next_mask"]))
        args = dict(reward=vec, duration=vec + 1, terminal=vec.astype(bool), next_mask=mask)
        args[name] = jnp.zeros((n + 1, 4) if name == "next_mask" else (n + 1,), args[name].dtype)
        _refused(lambda: ddqn_targets(q, q, args["reward"], args["duration"], args["terminal"], args["next_mask"],
                                      0.9), name)
    elif kind == "gamma":
        bad = data.draw(st.sampled_from([-0.5, 1.5, math.nan]))
        _refused(lambda: ddqn_targets(q, q, vec, vec + 1, vec.astype(bool), mask, bad), "gamma")
    else:
        bad = data.draw(st.one_of(st.integers(-5, 0), st.just(2.5), st.just(math.nan)))
        env = object()  # never reached: the sizes are checked first
        if kind == "decisions":
            _refused(lambda: train_ddqn(env, agent, decisions=bad), "decisions")
        else:
            _refused(lambda: evaluate(env, agent, state.params, seed=0, max_decisions=bad), "max_decisions")


@FUZZ
@given(data=st.data())
def test_abstract_state_refuses_spoiled_tuples(data):
    n = data.draw(st.integers(1, 5))
    z_prev, z, option = np.zeros((n, 2)), np.ones((n, 2)), np.full(n, N_OPT)
    kind = data.draw(st.sampled_from(["z", "z_prev", "option_prev", "length", "n_options"]))
    if kind in ("z", "z_prev"):
        good = z if kind == "z" else z_prev
        bad, _ = _spoil(data, good, ("nan", "inf", "short", "rank", "complex", "text"))
        _refused(lambda: abstract_state(z_prev if kind == "z" else bad, option, bad if kind == "z" else z, N_OPT),
                 kind)
    elif kind == "option_prev":
        value, _ = _bad_index(data, N_OPT + 1)  # N_OPT itself is o_⊥
        bad = option.astype(object if isinstance(value, str) else np.asarray(value).dtype)
        bad[data.draw(st.integers(0, n - 1))] = value
        _refused(lambda: abstract_state(z_prev, bad, z, N_OPT), "option_prev")
    elif kind == "length":
        _refused(lambda: abstract_state(z_prev, np.zeros(n + 1, int), z, N_OPT), "option_prev")
    else:
        bad = data.draw(st.one_of(st.integers(-3, 0), st.just(2.5)))
        _refused(lambda: abstract_state(z_prev, np.zeros(n, int), z, bad), "n_options")


@pytest.fixture(scope="module")
def camp_task(camp_model):
    model, params, _ = camp_model
    bank = np.random.default_rng(0).uniform(-1, 1, (10, 2))
    return model, params, LatentGoal(bank, np.arange(10) < 3, k=1)


@FUZZ
@given(data=st.data())
def test_latent_goal_and_task_envs_refuse_bad_arguments(camp_task, data):
    model, params, goal = camp_task
    bank, labels = goal.latents, goal.labels
    kind = data.draw(st.sampled_from(["latents", "labels", "k", "query", "with_data", "start", "max_options",
                                      "mask_threshold", "goal_reward", "n_envs", "goal"]))
    start = np.zeros((2, 2))
    if kind == "latents":
        bad, _ = _spoil(data, bank, ("nan", "inf", "short", "complex", "text"))
        _refused(lambda: LatentGoal(bad, labels), "latents", "labels")
    elif kind == "labels":
        bad = data.draw(st.sampled_from([labels.astype(float), labels.astype(int), labels[1:], np.array(["yes"] * 10)]))
        _refused(lambda: LatentGoal(bank, bad), "labels")
    elif kind == "k":
        bad = data.draw(st.one_of(st.integers(-3, 0), st.integers(11, 40), st.just(2.5)))
        _refused(lambda: LatentGoal(bank, labels, k=bad), "k")
    elif kind == "query":
        bad = data.draw(st.sampled_from([np.zeros((3, 5)), np.full((3, 2), np.nan), np.zeros((2, 2, 2))]))
        _refused(lambda: goal(bad), "z")
    elif kind == "with_data":
        _refused(lambda: goal.with_data(np.zeros((2, 3)), np.array([True, False])), "latents")
    elif kind == "start":
        bad, _ = _spoil(data, start, ("nan", "inf", "rank", "complex", "text"))
        _refused(lambda: LatentOptionEnv(model, params, bad, goal), "start_latents")
    elif kind in ("max_options", "n_envs"):
        bad = data.draw(st.one_of(st.integers(-3, 0), st.just(2.5)))
        _refused(lambda: LatentBatchEnv(model, params, start, goal, **{kind: bad}), kind)
    elif kind == "mask_threshold":
        bad = data.draw(st.sampled_from([-0.1, 1.1, math.nan]))
        _refused(lambda: LatentOptionEnv(model, params, start, goal, mask_threshold=bad), kind)
    elif kind == "goal_reward":
        bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        _refused(lambda: LatentOptionEnv(model, params, start, goal, goal_reward=bad), kind)
    else:
        bad = data.draw(st.sampled_from([LatentGoal(np.zeros((2, 3)), np.array([True, False]), k=1), "goal"]))
        _refused(lambda: LatentOptionEnv(model, params, start, bad), "goal")


@pytest.fixture(scope="module")
def task_envs(camp_task):
    model, params, goal = camp_task
    single = LatentOptionEnv(model, params, np.zeros((2, 2)), goal, check_mask=False)
    single.reset(seed=0)
    batch = LatentBatchEnv(model, params, np.zeros((2, 2)), goal, n_envs=3)
    batch.reset(0)
    return single, batch


@FUZZ
@given(data=st.data())
def test_latent_task_envs_refuse_bad_actions(task_envs, data):
    single, batch = task_envs  # a refused action changes no episode state, so the envs are shared
    value, _ = _bad_index(data, N_OPT)
    if data.draw(st.booleans()):
        bad = data.draw(st.sampled_from([value, None, [1, 2]]))
        _refused(lambda: single.step(bad), "action")
    else:
        options = np.array([0, 1, 2], object if isinstance(value, str) else np.asarray(value).dtype)
        options[data.draw(st.integers(0, 2))] = value
        bad = data.draw(st.sampled_from([options, np.array([0, 1])]))
        _refused(lambda: batch.step(bad), "options")


# --------------------------------------------------------------------------------------------
# Pinball
# --------------------------------------------------------------------------------------------


@functools.cache
def _layout() -> pb.PinballLayout:
    """The layout of these tests, loaded inside them: a missing file fails these tests only."""
    return pb.load_layout("pinball_simple_single")


_STATES = np.array([[0.2, 0.2, 0.0, 0.0], [0.5, 0.5, 0.1, 0.0], [0.8, 0.3, 0.0, -0.2]])


@FUZZ
@given(data=st.data())
def test_pinball_physics_geometry_and_rendering_refuse_spoiled_states(data):
    which = data.draw(st.sampled_from(["physics_state", "physics_action", "max_speed", "goal", "initiation",
                                       "free_positions", "capsule", "targets", "run_options", "render"]))
    config = pb.PinballOptionConfig(max_steps=3)
    if which == "physics_state":
        bad, _ = _spoil(data, _STATES, ("nan", "inf", "short", "rank", "complex", "text"))
        _refused(lambda: pb.physics_step(_layout(), bad, np.zeros((3, 2))), "state", "action")
    elif which == "physics_action":
        bad, _ = _spoil(data, np.zeros((3, 2)), ("nan", "inf", "short", "rank", "complex", "text"))
        _refused(lambda: pb.physics_step(_layout(), _STATES, bad), "action")
    elif which == "max_speed":
        bad = data.draw(st.sampled_from([0.0, -2.0, math.nan, math.inf]))
        _refused(lambda: pb.physics_step(_layout(), _STATES, np.zeros((3, 2)), max_speed=bad), "max_speed")
    elif which == "goal":
        bad = data.draw(st.sampled_from([(0.5, 0.5), (0.5, 0.5, 0.0), (math.nan, 0.5, 0.1), (0.5, 0.5, -0.1)]))
        _refused(lambda: pb.physics_step(_layout(), _STATES, np.zeros((3, 2)), goal=bad), "goal")
    elif which in ("initiation", "free_positions", "render"):
        good = _STATES[:, :2] if which == "free_positions" else _STATES  # positions (x, y) or states
        bad, kind = _spoil(data, good, ("nan", "inf", "rank", "complex", "text"))
        if kind == "rank":
            bad = good[:, :1]  # a position needs (x, y)
        call = {"initiation": lambda: pb.initiation(_layout(), bad, config),
                "free_positions": lambda: pb.free_positions(bad, _layout()),
                "render": lambda: pb.render_observations(None, _layout(), bad, noise_std=0.0)}[which]
        _refused(call, "states", "p")
    elif which == "capsule":
        bad, _ = _spoil(data, _STATES[:, :2], ("nan", "inf", "short", "rank", "complex"))
        _refused(lambda: pb.capsule_free(_STATES[:, :2], bad, _layout()), "p1")
    elif which == "targets":
        value, _ = _bad_index(data, 4)
        options = np.array([0, 1, 2], object if isinstance(value, str) else np.asarray(value).dtype)
        options[data.draw(st.integers(0, 2))] = value
        bad = data.draw(st.sampled_from([options, np.array([0, 1])]))
        _refused(lambda: pb.option_targets(_STATES, bad, config), "options")
    else:
        name = data.draw(st.sampled_from(["gamma", "thrust_cost", "goal_reward"]))
        bad = {"gamma": data.draw(st.sampled_from([0.0, 1.5, math.nan]))}.get(name, math.nan)
        _refused(lambda: pb.run_options(_layout(), _STATES, np.array([0, 1, 2]), config, **{name: bad}), name)


_PINBALL_NUMBERS = ("max_speed", "thrust_cost", "step_cost", "goal_reward", "gamma", "noise_std", "ball_min_px")


@FUZZ
@given(data=st.data())
def test_pinball_env_refuses_bad_arguments_reset_states_and_actions(data):
    env = pb.make_pinball(noise_std=0.0)
    env.reset(seed=0)
    kind = data.draw(st.sampled_from(["number", "size", "layout", "options", "reset_state", "step", "option"]))
    if kind == "number":
        name = data.draw(st.sampled_from(_PINBALL_NUMBERS))
        out_of_range = {"gamma": [0.0, 1.5], "max_speed": [0.0, -1.0], "noise_std": [-0.1], "ball_min_px": [-1.0]}
        bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf] + out_of_range.get(name, [])))
        _refused(lambda: pb.make_pinball(**{name: bad}), name)
    elif kind == "size":
        name = data.draw(st.sampled_from(["obs_size", "max_steps", "render_size"]))
        bad = data.draw(st.one_of(st.integers(-5, 0), st.just(2.5)))
        _refused(lambda: pb.make_pinball(**{name: bad}), name)
    elif kind == "layout":
        bad = data.draw(st.sampled_from([3, None, "no_such_layout", b"bytes"]))
        _refused(lambda: pb.make_pinball(bad), "layout")
    elif kind == "options":
        _refused(lambda: pb.make_pinball(options={"step": 0.1}), "options")
    elif kind == "reset_state":
        size = data.draw(st.sampled_from([0, 1, 2, 3, 5, 8]))
        state = np.full(size, 0.5)
        kind = data.draw(st.sampled_from(["size", "nan", "obstacle", "text"]))
        if kind == "nan":
            state = np.array([0.2, 0.2, 0.0, 0.0])
            state[data.draw(st.integers(0, 3))] = np.nan
        elif kind == "obstacle":
            state = np.array([data.draw(st.sampled_from([-0.5, 1.5, 0.0])), 0.5, 0.0, 0.0])  # off the board
        elif kind == "text":
            state = "0.2 0.2 0 0"
        _refused(lambda: env.reset(options={"state": state}), "state", "start position")
    elif kind == "step":
        bad = data.draw(st.sampled_from([np.array([np.nan, 0.0]), np.zeros(3), np.zeros(1), np.array([1j, 0]),
                                         "up", np.array([0.0, -np.inf])]))
        _refused(lambda: env.step(bad), "action")
    else:
        value, _ = _bad_index(data, 4)
        bad = data.draw(st.sampled_from([value, None]))
        _refused(lambda: env.execute_option(bad), "options")


@FUZZ
@given(data=st.data())
def test_pinball_option_config_layouts_and_collector_refuse_bad_settings(data):
    kind = data.draw(st.sampled_from(["config", "layout_text", "collector", "batch"]))
    if kind == "config":
        name = data.draw(st.sampled_from([f.name for f in dataclasses.fields(pb.PinballOptionConfig)]))
        bad = data.draw(st.sampled_from([math.nan, math.inf]))
        _refused(lambda: pb.PinballOptionConfig(**{name: bad}), name)
    elif kind == "layout_text":
        text = data.draw(st.sampled_from(["ball 0.02\ntarget 0.5 0.5 -1\npolygon 0 0 1 0 1 1",
                                          "ball 0.02\npolygon 0 0 0 0 1 1", "ball nan\npolygon 0 0 1 0 1 1",
                                          "ball 0.02\npolygon 0 0 1 0", "ball 0.02\npolygon 0 0 1 0 x 1",
                                          "ball 0.02\nwall 0 0 1 0 1 1", "target 0.5 0.5 0.1"]))
        _refused(lambda: pb.parse_layout(text, "fuzzed"), "fuzzed")
    elif kind == "collector":
        name = data.draw(st.sampled_from(["episode_length", "n_envs", "obs_size", "gamma", "noise_std", "options",
                                          "thrust_cost", "layout", "seed"]))
        bad = {"episode_length": 0, "n_envs": -1, "obs_size": 0, "gamma": data.draw(st.sampled_from([0.0, 1.5])),
               "noise_std": -0.1, "options": {"step": 0.1}, "thrust_cost": math.nan, "layout": "moon",
               "seed": data.draw(st.sampled_from([1.5, "0", None]))}[name]
        _refused(lambda: pb.collect_pinball_options(HUGE, **{"seed": 0, name: bad}), name)
    else:
        batch = pb.PinballOptionBatch((0.5, 0.5, 0.05), n_envs=2, observation="state",
                                      options=pb.PinballOptionConfig(max_steps=2))
        batch.reset(0)
        value, _ = _bad_index(data, 4)
        options = np.array([0, 1], object if isinstance(value, str) else np.asarray(value).dtype)
        options[data.draw(st.integers(0, 1))] = value
        bad = data.draw(st.sampled_from([options, np.array([0]), np.array([0, 1, 2])]))
        _refused(lambda: batch.step(bad), "options")


# --------------------------------------------------------------------------------------------
# Antmaze (needs MuJoCo, OGBench and the TD3 actor asset)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def antmaze():
    pytest.importorskip("mujoco", reason="MuJoCo is needed for the Antmaze environment")
    pytest.importorskip("ogbench", reason="OGBench is needed for the Antmaze environment")
    assets.resolve("antmaze_td3_actor", download=False)  # vendored: a missing copy fails, never skips
    from actlib.envs import antmaze as am

    try:
        env = am.AntmazeOptionEnv(max_options=2)
    except Exception as error:  # pragma: no cover - depends on the machine's MuJoCo build
        pytest.skip(f"OGBench antmaze-medium-v0 could not be built here: {error!r}")
    env.reset(seed=0)
    return am, env


@FUZZ
@given(data=st.data())
def test_antmaze_refuses_spoiled_inputs_states_and_options(antmaze, data):
    am, env = antmaze
    kind = data.draw(st.sampled_from(["actor_obs", "actor_goal", "config", "reset_xy", "goal", "option",
                                      "collector", "quaternion"]))
    if kind in ("actor_obs", "actor_goal"):
        obs, goal = np.zeros((2, 29)), np.zeros((2, 2))
        bad, _ = _spoil(data, obs if kind == "actor_obs" else goal, ("nan", "inf", "short", "complex", "text"))
        if kind == "actor_obs" and data.draw(st.booleans()):
            bad = np.zeros((2, data.draw(st.sampled_from([2, 28, 30, 31]))))
        _refused(lambda: am.actor_forward(env.ant.actor, bad if kind == "actor_obs" else obs,
                                          goal if kind == "actor_obs" else bad), "obs", "goal")
    elif kind == "config":
        name = data.draw(st.sampled_from([f.name for f in dataclasses.fields(am.AntmazeConfig)]))
        bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        _refused(lambda: am.AntmazeConfig(**{name: bad}), name)
    elif kind == "reset_xy":
        wall = env.ant.walls[data.draw(st.integers(0, len(env.ant.walls) - 1))]  # x0 y0 x1 y1 of a wall block
        xy = data.draw(st.sampled_from([np.zeros(1), np.zeros(3), np.array([np.nan, 0.0]), np.array([-100.0, 4.0]),
                                        (wall[:2] + wall[2:]) / 2, "far"]))
        _refused(lambda: env.reset(options={"xy": xy}), "xy")
    elif kind == "goal":
        bad = data.draw(st.sampled_from([(1.0, 2.0), (math.nan, 0.0, 0.5), (0.0, 0.0, -0.5), "goal"]))
        _refused(lambda: env.reset(options={"goal": bad}), "goal")
    elif kind == "option":
        value, _ = _bad_index(data, 8)
        bad = data.draw(st.sampled_from([value, None, np.array([1, 2])]))
        _refused(lambda: env.step(bad), "option")
    elif kind == "collector":
        name = data.draw(st.sampled_from(["episode_length", "seed", "config"]))
        bad = {"episode_length": data.draw(st.integers(-3, 0)), "seed": 0.5, "config": {"distance": 1.0}}[name]
        _refused(lambda: am.collect_antmaze_options(HUGE, **{"seed": 0, name: bad}), name)
    else:
        qpos = np.zeros(data.draw(st.sampled_from([3, 15])))  # too short, or a zero quaternion
        _refused(lambda: am.upside_down(qpos), "qpos")


# --------------------------------------------------------------------------------------------
# Cube domains, option containers and the image-env collector
# --------------------------------------------------------------------------------------------


@FUZZ
@given(data=st.data())
def test_cube_phase_rule_and_observations_refuse_spoiled_inputs(data):
    n = 6
    args = dict(effector=np.zeros((n, 3)), cubes=np.ones((n, 2, 3)), contact=np.zeros(n))
    kind = data.draw(st.sampled_from(["phase_labels", "threshold", "gaps_phase", "gaps_episode", "observe",
                                      "n_cubes", "collector"]))
    if kind == "phase_labels":
        name = data.draw(st.sampled_from(sorted(args)))
        bad, _ = _spoil(data, args[name], ("nan", "inf", "short", "complex", "text"))
        _refused(lambda: cb.phase_labels(**{**args, name: bad}), name, "effector")
    elif kind == "threshold":
        name = data.draw(st.sampled_from(["grasp_radius", "contact_threshold"]))
        _refused(lambda: cb.phase_labels(**args, **{name: math.nan}), name)
    elif kind in ("gaps_phase", "gaps_episode"):
        phase, episode = np.array([1, 0, 1, 2, 0, 2]), np.array([0, 0, 0, 1, 1, 1])
        if kind == "gaps_phase":
            value, _ = _bad_index(data, 10**6)
            value = value if not isinstance(value, int) or value < 0 else 1.5
            bad = phase.astype(object if isinstance(value, str) else np.asarray(value).dtype)
            bad[data.draw(st.integers(0, n - 1))] = value
            _refused(lambda: cb.fill_phase_gaps(bad, episode), "phase")
        else:
            bad = data.draw(st.sampled_from([episode[::-1].copy(), episode + 0.5, episode[1:]]))
            _refused(lambda: cb.fill_phase_gaps(phase, bad), "episode")
    elif kind == "observe":
        bad, _ = _spoil(data, np.zeros((n, 9)), ("nan", "inf", "rank", "complex", "text"))
        if data.draw(st.booleans()):
            bad = np.zeros((n, data.draw(st.sampled_from([3, 8, 12]))))
        _refused(lambda: cb.observe("cube-double", bad), "state")
    elif kind == "n_cubes":
        bad = data.draw(st.one_of(st.integers(-3, 0), st.just(2.5)))
        _refused(lambda: cb.phase_names(bad), "n_cubes")
        _refused(lambda: cb.factor_blocks(bad), "n_cubes")
    else:
        name = data.draw(st.sampled_from(["env_name", "episode_steps", "seed", "action_noise", "p_random_action",
                                          "grasp_radius", "max_gap"]))
        bad = {"env_name": "cube-quintuple", "episode_steps": 0, "seed": 1.5, "action_noise": math.nan,
               "p_random_action": 1.5, "grasp_radius": -0.01, "max_gap": -1}[name]
        kwargs = {"env_name": "cube-double", "seed": 0, name: bad}
        _refused(lambda: cb.collect_cube(kwargs.pop("env_name"), HUGE, **kwargs, cache=False), name, "cube domain")


def _option_fields(n=6, k=3):
    rng = np.random.default_rng(0)
    return dict(obs=rng.uniform(size=(n, 4, 4)).astype(np.float32),
                next_obs=rng.uniform(size=(n, 4, 4)).astype(np.float32),
                state=rng.normal(size=(n, 2)).astype(np.float32), next_state=rng.normal(size=(n, 2)).astype(np.float32),
                option=rng.integers(0, k, n).astype(np.int32), reward=rng.normal(size=n).astype(np.float32),
                duration=rng.integers(1, 9, n).astype(np.int32), initiation=rng.uniform(size=(n, k)) < 0.5,
                next_initiation=rng.uniform(size=(n, k)) < 0.5, success=rng.uniform(size=n) < 0.8,
                episode=np.repeat(np.arange(2), n // 2).astype(np.int32), gamma=0.95, factor_names=("x", "y"),
                option_names=("a", "b", "c"))


@FUZZ
@given(data=st.data())
def test_option_transitions_refuse_bad_values_at_drawn_rows(data):
    """tests/test_options.py checks each rule on one fixed row; here the row and the field are drawn."""
    fields = _option_fields()
    name = data.draw(st.sampled_from(["obs", "next_obs", "state", "next_state", "reward", "option", "duration",
                                      "episode"]))
    bad = fields[name].copy()
    row = data.draw(st.integers(0, len(bad) - 1))
    if bad.dtype.kind == "f":
        bad.reshape(len(bad), -1)[row, 0] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    else:
        bad[row] = {"option": data.draw(st.sampled_from([-1, 3, 99])), "duration": data.draw(st.integers(-3, 0)),
                    "episode": data.draw(st.integers(-9, -1))}[name]
    _refused(lambda: OptionTransitions(**{**fields, name: bad}), name, "kappa")


@FUZZ
@given(data=st.data())
def test_collect_refuses_bad_policies_and_episode_lengths(data):
    kind = data.draw(st.sampled_from(["count", "values", "dtype", "probs", "episode_length"]))
    n = data.draw(st.integers(101, 400))  # more than one episode of 100 steps: several slots at once
    if kind == "count":
        delta = data.draw(st.sampled_from([-1, 1]))
        policy = lambda rng, states: np.zeros(len(states) + delta, int)  # noqa: E731
    elif kind == "values":
        value = data.draw(st.sampled_from([-1, 5, 99]))
        policy = lambda rng, states: np.full(len(states), value)  # noqa: E731
    elif kind == "dtype":
        policy = lambda rng, states: np.zeros(len(states)) + 0.5  # noqa: E731
    elif kind == "probs":
        policy = data.draw(st.sampled_from([[0.5, 0.5], [math.nan] * 5, [-0.2, 0.3, 0.3, 0.3, 0.3], "greedy"]))
    else:
        bad = data.draw(st.one_of(st.integers(-5, 0), st.just(2.5)))
        _refused(lambda: collect("grid2d", n, seed=0, episode_length=bad), "episode_length")
        return
    _refused(lambda: collect("grid2d", n, seed=0, policy=policy), "policy", "actions")
