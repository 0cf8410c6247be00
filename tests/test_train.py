import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from actlib.data import Transitions
from actlib.train import TrainingDivergedError, fit


class _MLP(nn.Module):
    @nn.compact
    def __call__(self, x):
        return nn.Dense(1)(nn.tanh(nn.Dense(32)(x)))


_MODEL = _MLP()
_RNG = np.random.default_rng(0)
_X = _RNG.uniform(-2, 2, (512, 2)).astype(np.float32)
_DATA = {"x": _X, "y": np.sin(_X[:, :1]) * _X[:, 1:]}


def _loss(params, batch, key):
    error = _MODEL.apply(params, batch["x"]) - batch["y"]
    mse = jnp.mean(error**2)
    return mse, {"mse": mse, "max_abs": jnp.max(jnp.abs(error))}


def _init(key):
    return _MODEL.init(key, _X[:1])


def test_fit_reduces_loss_and_records_history():
    result = fit(_loss, _init, _DATA, steps=400, batch_size=64, learning_rate=1e-2, progress=False)
    assert result.losses.shape == (400,) and set(result.aux) == {"mse", "max_abs"}
    np.testing.assert_allclose(result.aux["mse"], result.losses)
    assert result.losses[-20:].mean() < 0.3 * result.losses[:20].mean()
    full_loss, _ = _loss(result.params, _DATA, None)
    assert float(full_loss) < 0.1


def test_fit_is_deterministic_and_seed_dependent():
    kwargs = dict(steps=50, batch_size=32, progress=False, chunk_size=7)  # uneven final chunk
    a = fit(_loss, _init, _DATA, seed=3, **kwargs)
    b = fit(_loss, _init, _DATA, seed=3, **kwargs)
    c = fit(_loss, _init, _DATA, seed=4, **kwargs)
    assert np.array_equal(a.losses, b.losses)
    assert jax.tree_util.tree_all(jax.tree_util.tree_map(np.array_equal, a.params, b.params))
    assert not np.array_equal(a.losses, c.losses)


def test_chunking_does_not_change_the_result():
    a = fit(_loss, _init, _DATA, steps=30, batch_size=32, progress=False, chunk_size=30)
    b = fit(_loss, _init, _DATA, steps=30, batch_size=32, progress=False, chunk_size=4)
    np.testing.assert_allclose(a.losses, b.losses, rtol=1e-5)


@pytest.mark.parametrize("seeds", [None, [0, 5]])
def test_the_python_loop_runs_the_same_steps_as_the_scan(seeds):
    kwargs = dict(steps=23, batch_size=32, progress=False, chunk_size=10, seeds=seeds)  # uneven last chunk
    scanned = fit(_loss, _init, _DATA, loop="scan", **kwargs)
    looped = fit(_loss, _init, _DATA, loop="python", **kwargs)
    assert looped.losses.shape == scanned.losses.shape and set(looped.aux) == set(scanned.aux)
    np.testing.assert_allclose(looped.losses, scanned.losses, rtol=1e-5)
    np.testing.assert_allclose(looped.aux["max_abs"], scanned.aux["max_abs"], rtol=1e-5)
    jax.tree_util.tree_map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6),
                           looped.params, scanned.params)


def test_vmapped_seeds_match_sequential_runs():
    together = fit(_loss, _init, _DATA, steps=60, batch_size=32, seeds=[0, 5], progress=False)
    assert together.losses.shape == (2, 60) and together.seeds == (0, 5)
    kernel = together.params["params"]["Dense_1"]["kernel"]  # hidden layer (created second)
    assert kernel.shape == (2, 2, 32)
    for row, seed in enumerate((0, 5)):
        alone = fit(_loss, _init, _DATA, steps=60, batch_size=32, seed=seed, progress=False)
        np.testing.assert_allclose(together.losses[row], alone.losses, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("loop", ["scan", "python"])
def test_sequential_seed_batching_matches_vmap(loop):
    kwargs = dict(steps=23, batch_size=32, progress=False, chunk_size=10, seeds=[0, 5], loop=loop)
    batched = fit(_loss, _init, _DATA, seed_batching="vmap", **kwargs)
    sequential = fit(_loss, _init, _DATA, seed_batching="sequential", **kwargs)
    assert sequential.losses.shape == batched.losses.shape == (2, 23) and sequential.seeds == (0, 5)
    np.testing.assert_allclose(sequential.losses, batched.losses, rtol=1e-5)
    np.testing.assert_allclose(sequential.aux["max_abs"], batched.aux["max_abs"], rtol=1e-5)
    jax.tree_util.tree_map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6),
                           sequential.params, batched.params)
    assert not np.allclose(sequential.losses[0], sequential.losses[1])  # the seeds really differ


def test_sequential_seed_batching_of_one_seed_returns_unbatched_results():
    alone = fit(_loss, _init, _DATA, steps=12, batch_size=32, seed=3, progress=False)
    sequential = fit(_loss, _init, _DATA, steps=12, batch_size=32, seed=3, progress=False,
                     seed_batching="sequential")
    assert sequential.losses.shape == (12,)
    np.testing.assert_allclose(sequential.losses, alone.losses, rtol=1e-5)


def test_unknown_seed_batching_is_refused():
    with pytest.raises(ValueError, match="seed_batching must be one of"):
        fit(_loss, _init, _DATA, steps=2, batch_size=8, seed_batching="pmap", progress=False)


@pytest.mark.parametrize("seeds, message", [
    ([1.7, 2.2], r"seeds\[0\] must be an integer"),   # used to be truncated to (1, 2)
    ("12", "sequence of integers"),                  # used to become (1, 2)
    ([0, True], r"seeds\[1\]"),
    (3, "sequence of integers"),
])
def test_seeds_that_are_not_integers_are_refused(seeds, message):
    with pytest.raises(TypeError, match=message):
        fit(_loss, _init, _DATA, steps=2, batch_size=8, seeds=seeds, progress=False)


def test_fit_accepts_transitions_and_scalar_losses():
    n = 64
    data = Transitions(obs=_X[:n], action=np.zeros(n, np.int32), next_obs=_X[:n],
                       state=_DATA["y"][:n], next_state=_DATA["y"][:n])
    loss = lambda p, b, k: jnp.mean((_MODEL.apply(p, b.obs) - b.state) ** 2)  # noqa: E731
    result = fit(loss, _init, data, steps=10, batch_size=16, progress=False)
    assert result.aux == {} and np.all(np.isfinite(result.losses))


def test_divergence_names_the_step_and_keeps_finite_params():
    def exploding(params, batch, key):
        scale = jnp.exp(jnp.sum(params["w"]))  # grows without bound under ascent
        return -scale

    result_error = None
    with pytest.raises(TrainingDivergedError, match=r"at step \d+ \(seed 0\)") as info:
        fit(exploding, lambda k: {"w": jnp.ones(3)}, _DATA, steps=2000, batch_size=8,
            optimizer=optax.sgd(10.0), chunk_size=10, progress=False)
    result_error = info.value
    assert np.all(np.isfinite(np.asarray(result_error.last_finite_params["w"])))


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(steps=0, batch_size=8), ValueError, "steps"),
    (dict(steps=5, batch_size=10_000), ValueError, "larger than the dataset"),
    (dict(steps=5, batch_size=8, seeds=[]), ValueError, "at least one"),
    (dict(steps=5, batch_size=8, seeds=[1, 1]), ValueError, "distinct"),
    (dict(steps=5, batch_size=8, seed=1.5), TypeError, "seed"),
    (dict(steps=5, batch_size=8, learning_rate=float("nan")), ValueError, "learning_rate"),
    (dict(steps=5, batch_size=8, loop="while"), ValueError, "loop must be one of"),
])
def test_bad_arguments_fail_before_compiling(kwargs, error, message):
    with pytest.raises(error, match=message):
        fit(_loss, _init, _DATA, progress=False, **kwargs)


def test_bad_data_is_rejected():
    with pytest.raises(ValueError, match="leading dimension"):
        fit(_loss, _init, {"x": _X, "y": _X[:10]}, steps=1, batch_size=4, progress=False)
    with pytest.raises(ValueError, match="no arrays"):
        fit(_loss, _init, {}, steps=1, batch_size=4, progress=False)


def test_data_that_is_not_numeric_is_a_type_error_naming_the_leaf():
    """Object arrays reached JAX's staging ("Error interpreting argument to stage as a JAX value")."""
    for bad in (_DATA["y"].astype(object), np.array(["a"] * len(_X))):
        with pytest.raises(TypeError, match=r"^data\['y'\] must be a numeric array \(bool, integer or float\); got dtype"):
            fit(_loss, _init, {"x": _X, "y": bad}, steps=1, batch_size=4, progress=False)


@pytest.mark.parametrize("spoil", [np.nan, np.inf])
def test_nan_or_inf_in_float_data_is_refused_naming_the_leaf_and_the_index(spoil):
    """A NaN in x trained to finite parameters and a finite loss history, silently (the NaN row was
    simply never sampled, or its gradient was masked by tanh)."""
    x = _X.copy()
    x[7, 1] = spoil
    with pytest.raises(ValueError, match=r"^data\['x'\] must be finite; found 1 NaN/Inf value\(s\), first at index \(7, 1\)$"):
        fit(_loss, _init, {"x": x, "y": _DATA["y"]}, steps=1, batch_size=4, progress=False)
    with pytest.raises(ValueError, match=r"^data\['x'\] must be finite"):
        fit(_loss, _init, {"x": jnp.asarray(x), "y": _DATA["y"]}, steps=1, batch_size=4, progress=False)


def test_integer_and_bool_data_are_accepted():
    data = {"x": _X, "y": _DATA["y"], "label": np.arange(len(_X)), "mask": np.ones(len(_X), bool)}
    assert fit(_loss, _init, data, steps=2, batch_size=4, progress=False).losses.shape == (2,)
