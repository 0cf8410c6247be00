import json

import jax
import numpy as np
import pytest

from actlib.data import (
    Transitions,
    cached_dataset,
    config_hash,
    dataset_cache_path,
    minibatches,
    random_mlp_mixing,
    train_test_split,
)


def _transitions(n=50, pixels=False):
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 255, (n, 4, 4, 3), dtype=np.uint8) if pixels else rng.standard_normal((n, 6)).astype(np.float32)
    state = rng.standard_normal((n, 2)).astype(np.float32)
    return Transitions(obs=obs, action=rng.integers(0, 5, n).astype(np.int32), next_obs=obs.copy(),
                       state=state, next_state=state + 1)


def test_transitions_is_a_pytree_and_takes_slices():
    data = _transitions()
    assert len(data) == 50
    leaves = jax.tree_util.tree_leaves(data)
    assert len(leaves) == 5  # optional None fields are not leaves
    sub = data.take(np.arange(10))
    assert len(sub) == 10 and np.array_equal(sub.state, data.state[:10])
    doubled = jax.tree_util.tree_map(lambda x: x, data)
    assert isinstance(doubled, Transitions)
    assert len(_transitions(pixels=True)) == 50


@pytest.mark.parametrize("change, message", [
    (dict(action=np.zeros(49, np.int32)), "leading dimension"),
    (dict(state=np.zeros((50, 2), np.int32), next_state=np.zeros((50, 2), np.int32)), "float"),
    (dict(next_obs=np.zeros((50, 7), np.float32)), "same shape"),
    (dict(obs=np.full((50, 6), np.nan, np.float32), next_obs=np.zeros((50, 6), np.float32)), "NaN"),
    (dict(action=-np.ones(50, np.int32)), "non-negative"),
    (dict(action=np.zeros((50, 2), np.int32)), r"int \[N\]"),
    (dict(action=np.zeros(50, np.float32)), r"float \[N, d_a\]"),
    (dict(phase=np.zeros(50, np.float32)), "integer"),
    (dict(done=np.zeros(50, np.int32)), "bool"),
])
def test_transitions_rejects_bad_fields(change, message):
    fields = _transitions().fields
    fields.update(change)
    with pytest.raises(ValueError, match=message):
        Transitions(**fields)


@pytest.mark.parametrize("field", ["obs", "action", "done"])
def test_transitions_refuses_python_sequences_that_would_skip_validation(field):
    fields = _transitions().fields
    fields["done"] = np.zeros(50, bool)
    fields[field] = fields[field].tolist()  # a list with NaN or the wrong length used to pass unchecked
    with pytest.raises(TypeError, match=f"{field} given as Python sequences"):
        Transitions(**fields)


def test_empty_and_unknown_fields_rejected():
    fields = {k: v[:0] for k, v in _transitions().fields.items()}
    with pytest.raises(ValueError, match="empty"):
        Transitions(**fields)
    with pytest.raises(ValueError, match="unknown"):
        Transitions.from_arrays({**_transitions().fields, "rewards": np.zeros(50)})


def test_split_is_a_seeded_partition():
    data = _transitions(100)
    train, test = train_test_split(data, 3, test_fraction=0.3)
    assert (len(train), len(test)) == (70, 30)
    rows = {tuple(r) for r in np.concatenate([train.obs, test.obs])}
    assert rows == {tuple(r) for r in data.obs}
    again, _ = train_test_split(data, 3, test_fraction=0.3)
    other, _ = train_test_split(data, 4, test_fraction=0.3)
    assert np.array_equal(again.obs, train.obs) and not np.array_equal(other.obs, train.obs)
    with pytest.raises(ValueError, match="test_fraction"):
        train_test_split(data, 0, test_fraction=1.0)


def test_minibatches_cover_an_epoch_once():
    data = _transitions(50)
    batches = list(minibatches(data, 16, jax.random.key(0)))
    assert [len(b) for b in batches] == [16, 16, 16]
    seen = np.concatenate([b.obs for b in batches])
    assert len({tuple(r) for r in seen}) == 48
    assert sum(len(b) for b in minibatches(data, 16, 0, drop_last=False)) == 50
    with pytest.raises(ValueError, match="positive"):
        next(minibatches(data, 0, 0))


@pytest.mark.parametrize("d_in, d_out, depth", [(2, 2, 1), (3, 10, 3), (6, 20, 4)])
def test_mixing_is_injective_nonlinear_and_variance_preserving(d_in, d_out, depth):
    mixing = random_mlp_mixing(jax.random.key(1), d_in, d_out, depth)
    s = np.random.default_rng(0).standard_normal((5000, d_in)).astype(np.float32)
    x = mixing(s)
    assert x.shape == (5000, d_out)
    np.testing.assert_allclose(mixing.invert(x), s, atol=1e-4)
    assert 0.5 < float(np.mean(x**2)) < 2.0  # second moment kept at the scale of the input
    if depth > 1:  # not affine: the best linear fit leaves a clear residual
        design = np.c_[s, np.ones(len(s))]
        residual = x - design @ np.linalg.lstsq(design, x, rcond=None)[0]
        assert np.mean(residual**2) > 0.01 * np.mean(x**2)
    for layer in mixing.weights:  # orthonormal columns
        np.testing.assert_allclose(layer.T @ layer, np.eye(layer.shape[1]), atol=1e-5)


def test_mixing_is_seeded_and_validates():
    a = random_mlp_mixing(0, 3, 8).weights[0]
    assert np.array_equal(a, random_mlp_mixing(0, 3, 8).weights[0])
    assert not np.array_equal(a, random_mlp_mixing(1, 3, 8).weights[0])
    with pytest.raises(ValueError, match="d_out"):
        random_mlp_mixing(0, 5, 3)
    with pytest.raises(ValueError, match="depth"):
        random_mlp_mixing(0, 3, 3, 0)
    with pytest.raises(ValueError, match="3 features"):
        random_mlp_mixing(0, 3, 4)(np.zeros((2, 4)))


def test_cache_builds_once_and_reloads(tmp_path):
    calls = []

    def build():
        calls.append(1)
        return {"x": np.arange(10.0), "y": np.ones((2, 3), np.int32)}

    config = {"seed": 0, "n": 10}
    first = cached_dataset("toy", config, build, root=tmp_path)
    second = cached_dataset("toy", config, build, root=tmp_path)
    assert len(calls) == 1
    assert all(np.array_equal(first[k], second[k]) for k in first)
    cached_dataset("toy", {"seed": 1, "n": 10}, build, root=tmp_path)
    assert len(calls) == 2
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize("damage", ["truncate", "flip", "drop_meta", "edit_meta"])
def test_corrupted_cache_is_detected_and_rebuilt(tmp_path, damage):
    config = {"seed": 0}
    build = lambda: {"x": np.arange(1000.0)}  # noqa: E731
    cached_dataset("toy", config, build, root=tmp_path)
    path = dataset_cache_path("toy", config, root=tmp_path)
    meta = path.with_suffix(".json")
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "flip":
        path.write_bytes(raw[:-20] + bytes([raw[-20] ^ 0xFF]) + raw[-19:])
    elif damage == "drop_meta":
        meta.unlink()
    else:
        meta.write_text(json.dumps({**json.loads(meta.read_text()), "sha256": "0" * 64}))
    if damage == "drop_meta":
        rebuilt = cached_dataset("toy", config, build, root=tmp_path)
    else:
        with pytest.warns(RuntimeWarning, match="regenerating"):
            rebuilt = cached_dataset("toy", config, build, root=tmp_path)
    assert np.array_equal(rebuilt["x"], np.arange(1000.0))
    assert json.loads(meta.read_text())["sha256"] != "0" * 64


def test_cache_rejects_bad_names_configs_and_object_arrays(tmp_path):
    with pytest.raises(ValueError, match="name"):
        dataset_cache_path("../evil", {}, root=tmp_path)
    with pytest.raises(ValueError, match="JSON"):
        config_hash({"f": object()})
    with pytest.raises(TypeError, match="pickling"):
        cached_dataset("toy", {}, lambda: {"x": np.array([{}], dtype=object)}, root=tmp_path)


@pytest.mark.parametrize("change, message", [
    (dict(phase=np.full(50, -1)), r"^phase must be integers >= 0; got values in \[-1, -1\]"),
    (dict(kappa=np.full(50, -1)), r"^kappa must be integers >= 1; got values in \[-1, -1\]"),
    (dict(kappa=np.zeros(50, np.int32)), r"^kappa must be integers >= 1; got values in \[0, 0\]"),
])
def test_transitions_refuse_negative_phases_and_durations_below_one(change, message):
    with pytest.raises(ValueError, match=message):
        Transitions(**{**_transitions().fields, **change})
    Transitions(**{**_transitions().fields, "phase": np.zeros(50, np.int32), "kappa": np.ones(50, np.int32)})


def test_split_refuses_text_fractions_and_bool_keys():
    """``test_fraction='0.2'`` and ``key=True`` (a bool is an int) were taken."""
    with pytest.raises(ValueError, match=r"^test_fraction must be a finite number in \(0, 1\); got '0.2'"):
        train_test_split(_transitions(), 0, test_fraction="0.2")
    with pytest.raises(TypeError, match=r"^key must be a jax.random key or an integer seed; got bool True"):
        train_test_split(_transitions(), True)
    train, test = train_test_split(_transitions(), np.int64(0), test_fraction=np.float32(0.2))
    assert (len(train), len(test)) == (40, 10)


@pytest.mark.parametrize("build, message", [
    (lambda: 5, r"^build\(\) must return a mapping of arrays; got int 5"),
    (lambda: [np.arange(3)], r"^build\(\) must return a mapping of arrays; got list"),
    (lambda: {"x": np.array([None, 1])}, r"^build\(\) must return arrays that .npz stores without pickling"),
])
def test_cache_refuses_what_build_returns_naming_build_and_writes_nothing(tmp_path, build, message):
    with pytest.raises(TypeError, match=message):
        cached_dataset("toy", {}, build, root=tmp_path)
    assert list(tmp_path.iterdir()) == []
