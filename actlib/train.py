"""``fit``: the one training loop every method in the book uses.

The loop follows the purejaxrl pattern: each chunk of optimisation steps is a ``jax.lax.scan``
inside ``jax.jit``, so Python runs once per chunk (to update the progress bar and check the loss),
never once per step. ``loop="python"`` runs a chunk as one jitted call per step instead, for models
that XLA's CPU backend runs slowly inside a loop body (CNN decoders). Minibatches are drawn
uniformly at random, with replacement across steps, on device inside the scan. Several seeds train
at once with ``jax.vmap`` over PRNG keys, or one after another (``seed_batching="sequential"``,
faster on CPU) with the same keys. Given a
:class:`actlib.training_state.TrainingState`, the loop saves its state between chunks and resumes
from it, so a run longer than a sitting can be finished in several.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from actlib import checks
from actlib.training_state import TrainingState

__all__ = ["fit", "FitResult", "TrainingDivergedError", "TrainingState", "default_optimizer", "chunk_runner"]

LossFn = Callable[[Any, Any, jax.Array], Any]
"""``loss_fn(params, batch, key) -> loss`` or ``-> (loss, aux)`` with ``aux`` a dict of scalars."""


class FitResult(NamedTuple):
    """What :func:`fit` returns.

    Attributes:
        params: trained parameters (with a leading seed axis ``[S, ...]`` when ``seeds`` was given).
        losses: loss per step, ``[steps]`` (or ``[S, steps]``).
        aux: each auxiliary scalar of the loss per step, same shape as ``losses``.
        seeds: the seeds trained, in order.
        wall_time_s: total wall time, compilation included (of every sitting, when resumed).
        resumed_from: the step this call resumed from (0: trained from the start).
    """

    params: Any
    losses: np.ndarray
    aux: dict[str, np.ndarray]
    seeds: tuple[int, ...]
    wall_time_s: float
    resumed_from: int = 0


class TrainingDivergedError(FloatingPointError):
    """The loss became NaN or Inf. ``last_finite_params`` holds the parameters of the last chunk
    that finished with finite losses (the initial parameters if the first chunk diverged)."""

    def __init__(self, message: str, last_finite_params: Any):
        super().__init__(message)
        self.last_finite_params = last_finite_params


def default_optimizer(learning_rate: float = 1e-3, weight_decay: float = 1e-4) -> optax.GradientTransformation:
    """AdamW (Loshchilov & Hutter 2019), the optimiser used throughout the thesis's experiments."""
    checks.positive("learning_rate", learning_rate)
    checks.non_negative("weight_decay", weight_decay)
    return optax.adamw(learning_rate, weight_decay=weight_decay)


def _nbytes(tree) -> int:
    """Bytes of the arrays (or ``jax.ShapeDtypeStruct`` s) of a pytree; PRNG keys count as their data."""
    return sum(math.prod(leaf.shape) * (8 if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key)
                                        else np.dtype(leaf.dtype).itemsize)
               for leaf in jax.tree_util.tree_leaves(tree))


def _dataset_size(data) -> int:
    """``N`` of ``data``, whose leaves must be numeric arrays (float ones finite) sharing it."""
    paths = jax.tree_util.tree_flatten_with_path(data)[0]
    if not paths:
        raise ValueError("data has no arrays: expected a pytree (dict, Transitions...) of [N, ...] arrays")
    leaves = [leaf for _, leaf in paths]
    sizes = {np.shape(leaf)[0] if np.ndim(leaf) else None for leaf in leaves}
    if None in sizes or len(sizes) != 1:
        shapes = [np.shape(leaf) for leaf in leaves]
        raise ValueError(f"every array in data must share the leading dimension N; got shapes {shapes}")
    (n,) = sizes
    if n == 0:
        raise ValueError("data is empty (N = 0)")
    for path, leaf in paths:
        name = f"data{jax.tree_util.keystr(path)}"
        dtype = leaf.dtype if hasattr(leaf, "dtype") else np.asarray(leaf).dtype
        if not (jnp.issubdtype(dtype, jnp.number) or jnp.issubdtype(dtype, jnp.bool_)):
            raise TypeError(f"{name} must be a numeric array (bool, integer or float); got dtype {dtype}")
        if jnp.issubdtype(dtype, jnp.inexact):
            finite = jnp.isfinite(leaf).all() if isinstance(leaf, jax.Array) else np.isfinite(leaf).all()
            if not finite:
                checks.check_finite(name, np.asarray(leaf))
    return int(n)


def _seed_tuple(seed, seeds) -> tuple[tuple[int, ...], bool]:
    if seeds is None:
        seed = checks.integer("seed", seed, wrong_type=TypeError, note="use seeds=[...] for several")
        return (seed,), False
    if seed != 0:
        raise ValueError("pass either seed=... or seeds=[...], not both")
    if isinstance(seeds, str | bytes) or not hasattr(seeds, "__iter__"):
        raise TypeError(f"seeds must be a sequence of integers; got {seeds!r}")
    chosen = tuple(checks.integer(f"seeds[{i}]", s, wrong_type=TypeError) for i, s in enumerate(seeds))
    if not chosen:
        raise ValueError("seeds must contain at least one seed")
    if len(set(chosen)) != len(chosen):
        raise ValueError(f"seeds must be distinct; got {chosen}")
    return chosen, True


def _split_output(output) -> tuple[jax.Array, dict[str, jax.Array]]:
    if isinstance(output, tuple):
        loss, aux = output
        return loss, dict(aux)
    return output, {}


def _make_chunk_runner(loss_fn: LossFn, optimizer, data, n: int, batch_size: int):
    """``(carry, key, start, length) -> (carry, (losses, aux))`` running steps ``start..start+length``."""

    def objective(params, batch, key):
        loss, aux = _split_output(loss_fn(params, batch, key))
        if jnp.ndim(loss) != 0:
            raise ValueError(f"loss_fn must return a scalar loss; got shape {jnp.shape(loss)}")
        return loss, aux

    grad_fn = jax.value_and_grad(objective, has_aux=True)

    def step(carry, key):
        params, opt_state = carry
        batch_key, loss_key = jax.random.split(key)
        index = jax.random.randint(batch_key, (batch_size,), 0, n)
        batch = jax.tree_util.tree_map(lambda x: x[index], data)
        (loss, aux), grads = grad_fn(params, batch, loss_key)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), (loss, aux)

    def run(carry, key, start, length):
        # Step i always uses fold_in(key, i), so results do not depend on the chunking.
        step_keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(start + jnp.arange(length))
        return jax.lax.scan(step, carry, step_keys)

    return run, step


def _stack(trees, axis: int = 0):
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves, axis=axis), *trees)


def _python_loop_runner(step, batched: bool):
    """``(carry, key(s), start, length) -> (carry, outputs)`` of ``loop="python"``: the same steps
    as the scan, each one jitted call, step ``i`` with ``fold_in(key, i)``. ``batched``: the carry
    and key have a leading seed axis and every call runs all seeds under one ``vmap``."""
    def keyed_step(carry, key, i):
        return step(carry, jax.random.fold_in(key, i))

    one_step = jax.jit(jax.vmap(keyed_step, in_axes=(0, 0, None)) if batched else keyed_step)

    def run_chunk(carry, keys, start, length):
        outputs = []
        for i in range(start, start + length):
            carry, out = one_step(carry, keys, i)
            outputs.append(out)
        return carry, _stack(outputs, axis=int(batched))

    return run_chunk


def _chunk_runner(run, step, loop: str, seed_batching: str):
    """The function :func:`fit` calls once per chunk: ``(carry, keys, start, length) ->
    (carry, (losses, aux))`` with a leading seed axis on the carry, the keys and the outputs.

    ``seed_batching="vmap"`` runs every seed in each compiled call; ``"sequential"`` runs the
    chunk of one seed after another with the unbatched program, slicing the seed out of the carry
    and stacking the results back, so the carry (and a saved training state) looks the same."""
    if seed_batching == "vmap":
        if loop == "scan":
            return jax.jit(jax.vmap(run, in_axes=(0, 0, None, None)), static_argnums=3)
        return _python_loop_runner(step, batched=True)
    run_one = jax.jit(run, static_argnums=3) if loop == "scan" else _python_loop_runner(step, batched=False)

    def run_chunk(carry, keys, start, length):
        per_seed = [run_one(jax.tree_util.tree_map(lambda x, s=s: x[s], carry), keys[s], start, length)
                    for s in range(len(keys))]
        return _stack([c for c, _ in per_seed]), _stack([out for _, out in per_seed])

    return run_chunk


#: Ways :func:`fit` runs a chunk of steps.
LOOPS = ("scan", "python")
#: Ways :func:`fit` runs several seeds.
SEED_BATCHINGS = ("vmap", "sequential")



def chunk_runner(loss_fn: LossFn, optimizer, data, *, batch_size: int, loop: str = "scan",
                 seed_batching: str = "vmap"):
    """The compiled training chunk :func:`fit` runs: ``(carry, keys, start, length) -> (carry,
    (losses [seeds, length], aux))``, with ``carry = (params, opt_state)`` and ``keys`` carrying a
    leading seed axis; step ``i`` draws its minibatch and noise from ``fold_in(key, i)``.

    For callers that drive training themselves in segments (the random search of
    :mod:`actlib.experiments.tuning` scores latents between them) and must train exactly as
    :func:`fit` does. ``data`` is a dict of equally long device arrays.
    """
    n = len(next(iter(data.values())))
    run, step = _make_chunk_runner(loss_fn, optimizer, data, n, checks.positive_int("batch_size", batch_size))
    return _chunk_runner(run, step, loop, seed_batching)


def fit(
    loss_fn: LossFn,
    init_fn: Callable[[jax.Array], Any],
    data,
    *,
    steps: int,
    batch_size: int,
    seed: int = 0,
    seeds: Sequence[int] | None = None,
    learning_rate: float = 1e-3,
    weight_decay: float = 1e-4,
    optimizer: optax.GradientTransformation | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    desc: str | None = None,
    state: TrainingState | None = None,
    loop: str = "scan",
    seed_batching: str = "vmap",
) -> FitResult:
    """Train ``init_fn``'s parameters to minimise ``loss_fn`` on random minibatches of ``data``.

    Args:
        loss_fn: ``loss_fn(params, batch, key)`` returning a scalar loss, or ``(loss, aux)`` with
            ``aux`` a dict of scalar diagnostics recorded per step. ``batch`` has the structure of
            ``data`` with leading dimension ``batch_size``; ``key`` is a fresh PRNG key per step
            (for noise, dropout, negative sampling).
        init_fn: ``init_fn(key) -> params`` (any pytree, e.g. flax.linen variables).
        data: a pytree of arrays sharing the leading dimension ``N`` (dict, :class:`Transitions`).
        steps: number of optimisation steps.
        batch_size: samples per step (``<= N``).
        seed: PRNG seed for initialisation, batches and loss keys.
        seeds: train one model per seed at once with ``jax.vmap``; ``params`` and the histories
            then carry a leading seed axis. Seed ``s`` trains the same way alone or in a group, up
            to floating-point rounding (batched matrix products may sum in another order).
        learning_rate, weight_decay: AdamW settings used when ``optimizer`` is None.
        optimizer: any optax transformation, replacing the default AdamW.
        chunk_size: steps per compiled chunk (default ``ceil(steps / 20)``, or ``ceil(steps / 100)``
            with ``state``): the progress bar, the divergence check and saving run once per chunk.
        progress: show a tqdm progress bar with the running loss.
        desc: label of the progress bar.
        loop: ``"scan"`` runs each chunk as one ``jax.lax.scan`` (one dispatch per chunk);
            ``"python"`` runs it as one jitted call per step, the same steps with the same keys. On
            XLA's CPU backend, convolutions whose input gradients are taken (a CNN decoder) run
            about 2.5x slower inside a loop body than in their own call (jax-ml/jax#12868;
            ``benchmarks`` in the README): use ``"python"`` for those models there.
        seed_batching: how ``seeds`` train: ``"vmap"`` runs all seeds in one batched program per
            chunk (or step); ``"sequential"`` runs the chunk of each seed in turn with the
            unbatched program. Both use the same keys and give the same result up to rounding;
            on XLA's CPU backend the batched convolutions of a ``vmap`` over seeds ran 1.4-1.7x
            slower than the seeds one after another (``python -m actlib.bench --only seeds``).
        state: a :class:`~actlib.training_state.TrainingState`: resume from its file when it holds
            this training (same tag, steps, batch size, seeds, dataset size, optimiser settings and
            parameter layout), and save to it every ``state.save_every_s`` seconds and after the
            last chunk. A resumed run with the same chunk size ends exactly as an uninterrupted one.
            Both are best-effort: a save that fails warns and training goes on, and a file that
            fails the checks of :mod:`actlib.training_state` (its sizes, step count, finiteness:
            NaN weights are never resumed) warns and training starts from step 0.

    Returns:
        A :class:`FitResult` with the trained parameters and per-step loss history.

    Raises:
        ValueError / TypeError: invalid sizes, seeds or data (a leaf that is not a numeric array,
            NaN/Inf in a float one: ``"data['x'] must be finite; found 1 NaN/Inf value(s), ..."``),
            before any compilation, or
            parameters that with their optimiser state and gradients would take more than
            :func:`actlib.checks.max_bytes` (their shapes traced, nothing allocated).
        TrainingDivergedError: the loss became NaN/Inf; the message names the first bad step and seed.
    """
    checks.one_of("loop", loop, LOOPS)
    checks.one_of("seed_batching", seed_batching, SEED_BATCHINGS)
    steps = checks.positive_int("steps", steps)
    batch_size = checks.positive_int("batch_size", batch_size)
    n = _dataset_size(data)
    if batch_size > n:
        raise ValueError(f"batch_size ({batch_size}) is larger than the dataset (N = {n})")
    if state is not None and not isinstance(state, TrainingState):
        raise TypeError(f"state must be an actlib.training_state.TrainingState; got {type(state).__name__}")
    default_chunk = math.ceil(steps / (20 if state is None else 100))
    chunk = checks.positive_int("chunk_size", chunk_size) if chunk_size is not None else default_chunk
    chunk = min(chunk, steps)
    seed_list, batched = _seed_tuple(seed, seeds)
    optimizer_given = optimizer is not None
    optimizer = optimizer if optimizer_given else default_optimizer(learning_rate, weight_decay)

    start = time.perf_counter()
    device_data = jax.tree_util.tree_map(jnp.asarray, data)
    run, step = _make_chunk_runner(loss_fn, optimizer, device_data, n, batch_size)

    def init_one(key):
        init_key, train_key = jax.random.split(key)
        params = init_fn(init_key)
        return (params, optimizer.init(params)), train_key

    keys = jnp.stack([jax.random.key(s) for s in seed_list])
    init_all = jax.jit(jax.vmap(init_one))
    (params_shape, _), _ = shapes = jax.eval_shape(init_all, keys)  # traced, nothing allocated
    checks.allocation("init_fn", _nbytes(shapes) + _nbytes(params_shape),
                      what=f"the parameters of {len(seed_list)} seed(s), their optimiser state and gradients")
    carry, train_keys = init_all(keys)
    run_chunk = _chunk_runner(run, step, loop, seed_batching)

    losses: list[np.ndarray] = []
    aux_history: list[dict[str, np.ndarray]] = []
    done, earlier_s, sittings = 0, 0.0, 1
    if state is not None:
        optimizer_settings = ("custom" if optimizer_given else
                              {"adamw": {"learning_rate": float(learning_rate), "weight_decay": float(weight_decay)}})
        fingerprint = state.fingerprint(carry, {"steps": steps, "batch_size": batch_size, "n": n,
                                                "seeds": list(seed_list), "optimizer": optimizer_settings})
        saved = state.load(fingerprint)
        if saved is not None:
            carry = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(carry),
                                                 [jnp.asarray(leaf) for leaf in saved.carry_leaves])
            losses, aux_history = [saved.losses], [saved.aux]
            done, earlier_s, sittings = saved.done, saved.elapsed_s, saved.sittings + 1
    resumed_from = done
    with tqdm(total=steps, initial=done, desc=desc or "fit", disable=not progress, leave=False) as bar:
        while done < steps:
            length = min(chunk, steps - done)
            last_finite = carry[0]
            carry, (chunk_losses, chunk_aux) = run_chunk(carry, train_keys, done, length)
            chunk_losses = np.asarray(chunk_losses)
            bad = ~np.isfinite(chunk_losses)
            if bad.any():
                seed_index, step_index = np.argwhere(bad)[0]
                raise TrainingDivergedError(
                    f"loss became {chunk_losses[seed_index, step_index]} at step {done + step_index} "
                    f"(seed {seed_list[seed_index]}); lower the learning rate, check the data for "
                    "extreme values, or clip gradients (pass optimizer=optax.chain(...))",
                    last_finite if batched else jax.tree_util.tree_map(lambda x: x[0], last_finite))
            losses.append(chunk_losses)
            aux_history.append({k: np.asarray(v) for k, v in chunk_aux.items()})
            done += length
            bar.update(length)
            bar.set_postfix(loss=f"{float(chunk_losses[:, -1].mean()):.4g}")
            if state is not None and (done == steps or state.due()):
                state.save(fingerprint, carry, done=done, losses=np.concatenate(losses, axis=1),
                           aux={k: np.concatenate([h[k] for h in aux_history], axis=1) for k in aux_history[0]},
                           elapsed_s=earlier_s + time.perf_counter() - start, sittings=sittings)

    params = carry[0]
    loss_array = np.concatenate(losses, axis=1)
    aux = {k: np.concatenate([h[k] for h in aux_history], axis=1) for k in aux_history[0]}
    if not batched:
        params = jax.tree_util.tree_map(lambda x: x[0], params)
        loss_array, aux = loss_array[0], {k: v[0] for k, v in aux.items()}
    return FitResult(params, loss_array, aux, seed_list, earlier_s + time.perf_counter() - start, resumed_from)
