"""Resumable training (actlib.training_state with actlib.train.fit): a run cut short and resumed
ends exactly where an uninterrupted run ends; files of another training or damaged ones are refused."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib.train import fit
from actlib.training_state import TrainingState


class _MLP(nn.Module):
    @nn.compact
    def __call__(self, x):
        return nn.Dense(1)(nn.tanh(nn.Dense(16)(x)))


_MODEL = _MLP()
_X = np.random.default_rng(1).uniform(-2, 2, (256, 2)).astype(np.float32)
_DATA = {"x": _X, "y": np.sin(_X[:, :1]) * _X[:, 1:]}
_FIT = dict(steps=40, batch_size=32, seeds=[0, 3], chunk_size=10, progress=False)


def _loss(params, batch, key):
    mse = jnp.mean((_MODEL.apply(params, batch["x"]) - batch["y"]) ** 2)
    return mse, {"mse": mse}


def _init(key):
    return _MODEL.init(key, _X[:1])


class _Killed(Exception):
    """Stands for the process being killed right after a save."""


def _fit_killed_after(saves: int, state: TrainingState, monkeypatch) -> None:
    original, count = TrainingState.save, {"n": 0}

    def save_then_die(self, *args, **kwargs):
        path = original(self, *args, **kwargs)
        count["n"] += 1
        if count["n"] == saves:
            raise _Killed
        return path

    with monkeypatch.context() as patch:
        patch.setattr(TrainingState, "save", save_then_die)
        with pytest.raises(_Killed):
            fit(_loss, _init, _DATA, state=state, **_FIT)


def _same_params(a, b) -> bool:
    return jax.tree_util.tree_all(jax.tree_util.tree_map(np.array_equal, a, b))


def test_a_resumed_run_ends_exactly_like_an_uninterrupted_one(tmp_path, monkeypatch):
    straight = fit(_loss, _init, _DATA, **_FIT)
    state = TrainingState(tmp_path / "run.npz", tag="mlp", save_every_s=0)
    _fit_killed_after(2, state, monkeypatch)  # steps 0-19 done and saved, then "killed"
    resumed = fit(_loss, _init, _DATA, state=TrainingState(state.path, tag="mlp", save_every_s=0), **_FIT)
    assert resumed.resumed_from == 20 and straight.resumed_from == 0
    assert resumed.losses.shape == straight.losses.shape == (2, 40)
    assert np.array_equal(resumed.losses, straight.losses)
    assert np.array_equal(resumed.aux["mse"], straight.aux["mse"])
    assert _same_params(resumed.params, straight.params)
    assert resumed.wall_time_s > 0


def test_a_state_saved_with_vmapped_seeds_resumes_with_sequential_seeds(tmp_path, monkeypatch):
    straight = fit(_loss, _init, _DATA, **_FIT)
    state = TrainingState(tmp_path / "run.npz", tag="mlp", save_every_s=0)
    _fit_killed_after(2, state, monkeypatch)  # saved at step 20 by the vmapped run
    resumed = fit(_loss, _init, _DATA, state=TrainingState(state.path, tag="mlp", save_every_s=0),
                  seed_batching="sequential", **_FIT)
    assert resumed.resumed_from == 20
    np.testing.assert_array_equal(resumed.losses[:, :20], straight.losses[:, :20])
    np.testing.assert_allclose(resumed.losses, straight.losses, rtol=1e-5)


def test_a_finished_state_returns_without_training_and_counts_every_sitting(tmp_path):
    path = tmp_path / "run.npz"
    first = fit(_loss, _init, _DATA, state=TrainingState(path, tag="mlp", save_every_s=1e9), **_FIT)
    assert path.is_file()  # the final chunk is saved even when save_every_s has not passed
    again = fit(_loss, _init, _DATA, state=TrainingState(path, tag="mlp"), **_FIT)
    assert again.resumed_from == 40
    assert np.array_equal(again.losses, first.losses) and _same_params(again.params, first.params)
    assert again.wall_time_s >= first.wall_time_s  # the stored seconds of the first sitting carry over


@pytest.mark.parametrize("change", [{"steps": 50}, {"seeds": [0, 4]}, {"batch_size": 16},
                                    {"learning_rate": 3e-3}, {"tag": "other"}])
def test_a_state_of_another_training_is_not_resumed(tmp_path, change):
    path = tmp_path / "run.npz"
    fit(_loss, _init, _DATA, state=TrainingState(path, tag="mlp"), **_FIT)
    settings = {**_FIT, **change}
    tag = settings.pop("tag", "mlp")
    with pytest.warns(RuntimeWarning, match="belongs to another training"):
        result = fit(_loss, _init, _DATA, state=TrainingState(path, tag=tag), **settings)
    assert result.resumed_from == 0
    assert np.array_equal(result.losses, fit(_loss, _init, _DATA, **settings).losses)


def test_a_damaged_state_is_reported_and_training_starts_over(tmp_path):
    path = tmp_path / "run.npz"
    first = fit(_loss, _init, _DATA, state=TrainingState(path, tag="mlp"), **_FIT)
    data = bytearray(path.read_bytes())
    path.write_bytes(bytes(data[: len(data) // 2]))  # truncated
    with pytest.warns(RuntimeWarning, match="cannot be read"):
        result = fit(_loss, _init, _DATA, state=TrainingState(path, tag="mlp"), **_FIT)
    assert result.resumed_from == 0 and np.array_equal(result.losses, first.losses)
    again = fit(_loss, _init, _DATA, state=TrainingState(path, tag="mlp"), **_FIT)
    assert again.resumed_from == 40  # the new run rewrote the file whole


def test_the_file_holds_plain_arrays_and_remove_deletes_it(tmp_path):
    path = tmp_path / "sub" / "run.npz"
    state = TrainingState(path, tag="mlp")
    fit(_loss, _init, _DATA, state=state, **_FIT)
    with np.load(path, allow_pickle=False) as archive:  # nothing pickled
        assert {"losses", "aux_mse", "__meta__"} <= set(archive.files)
        assert archive["losses"].shape == (2, 40)
    assert [p.name for p in path.parent.iterdir()] == ["run.npz"]  # no temporary file left behind
    state.remove()
    assert not path.exists()
    state.remove()  # removing twice is fine


@pytest.mark.parametrize("kwargs, message", [
    ({"path": "run.json", "tag": "mlp"}, "an .npz file"),
    ({"path": "run.npz", "tag": ""}, "non-empty string"),
    ({"path": "run.npz", "tag": "mlp", "save_every_s": -1}, "non-negative"),
])
def test_bad_arguments_are_refused(kwargs, message):
    path = kwargs.pop("path")
    with pytest.raises(ValueError, match=message):
        TrainingState(path, **kwargs)


def test_fit_refuses_a_state_of_the_wrong_type(tmp_path):
    with pytest.raises(TypeError, match="TrainingState"):
        fit(_loss, _init, _DATA, state=str(tmp_path / "run.npz"), **_FIT)
