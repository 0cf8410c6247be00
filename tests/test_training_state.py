"""Resumable training (actlib.training_state with actlib.train.fit): a run cut short and resumed
ends exactly where an uninterrupted run ends; files of another training or damaged ones are refused."""

import io
import json
import math
import tracemalloc
import zipfile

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
    ({"path": "run.json", "tag": "mlp"}, r"^path must name an \.npz file"),
    ({"path": "run.npz", "tag": ""}, "non-empty string"),
    ({"path": "run.npz", "tag": "mlp", "save_every_s": -1}, r"^save_every_s must be a finite number >= 0"),
    ({"path": "run.npz", "tag": "mlp", "save_every_s": True}, r"^save_every_s must be a finite number >= 0"),
    ({"path": "run.npz", "tag": "mlp", "save_every_s": math.nan}, r"^save_every_s must be"),
    ({"path": "run.npz", "tag": "mlp", "save_every_s": "60"}, r"^save_every_s must be"),
])
def test_bad_arguments_are_refused(kwargs, message):
    path = kwargs.pop("path")
    with pytest.raises(ValueError, match=message):
        TrainingState(path, **kwargs)


@pytest.mark.parametrize("path", [5, None, ["run.npz"]])
def test_a_path_that_is_not_a_path_is_a_type_error_naming_path(path):
    with pytest.raises(TypeError, match=r"^path must be a str or os\.PathLike"):
        TrainingState(path, tag="mlp")


def test_save_every_s_takes_numpy_scalars():
    assert TrainingState("run.npz", tag="mlp", save_every_s=np.float32(30)).save_every_s == 30.0


def test_fit_refuses_a_state_of_the_wrong_type(tmp_path):
    with pytest.raises(TypeError, match="TrainingState"):
        fit(_loss, _init, _DATA, state=str(tmp_path / "run.npz"), **_FIT)


# --------------------------------------------------------------------------------------------
# best-effort saving, and every file checked before it is trusted (issue 22)
# --------------------------------------------------------------------------------------------

_SHORT = dict(_FIT, steps=20)


def test_a_save_that_fails_warns_and_training_goes_on(tmp_path):
    folder_in_the_way = tmp_path / "run.npz"
    folder_in_the_way.mkdir()  # a directory where the state file should be
    not_a_folder = tmp_path / "cache"
    not_a_folder.write_text("a file where the cache folder should be")  # like a read-only cache
    for path in (folder_in_the_way, not_a_folder / "training" / "run.npz"):
        with pytest.warns(RuntimeWarning, match="could not be saved.*training goes on"):
            result = fit(_loss, _init, _DATA, state=TrainingState(path, tag="mlp", save_every_s=0), **_SHORT)
        assert result.losses.shape == (2, 20) and np.all(np.isfinite(result.losses))
    with pytest.warns(RuntimeWarning, match="could not be removed"):
        TrainingState(folder_in_the_way, tag="mlp").remove()


@pytest.fixture(scope="module")
def halfway(tmp_path_factory):
    """A state file saved at step 20 of 40 (then "killed"), and the fingerprint it was saved under."""
    state = TrainingState(tmp_path_factory.mktemp("halfway") / "run.npz", tag="mlp", save_every_s=0)
    with pytest.MonkeyPatch.context() as patch:
        _fit_killed_after(2, state, patch)
    with np.load(state.path, allow_pickle=False) as archive:
        return state.path, json.loads(str(archive["__meta__"]))["fingerprint"]


def _copy(halfway, tmp_path) -> TrainingState:
    path = tmp_path / "run.npz"
    path.write_bytes(halfway[0].read_bytes())
    return TrainingState(path, tag="mlp")


def _rewrite(path, change) -> None:
    """Rewrite the state file's members: ``change(arrays, meta)`` edits them in place."""
    with np.load(path, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    meta = json.loads(str(arrays.pop("__meta__")))
    change(arrays, meta)
    np.savez(path, **arrays, __meta__=np.array(json.dumps(meta)))


def _refused(state: TrainingState, fingerprint, match: str) -> None:
    with pytest.warns(RuntimeWarning, match=f"{match}.*training from step 0"):
        assert state.load(fingerprint) is None


def test_the_untouched_copy_resumes(halfway, tmp_path):  # what every refusal below departs from
    progress = _copy(halfway, tmp_path).load(halfway[1])
    assert progress.done == 20 and progress.losses.shape == (2, 20)


def test_a_state_with_nan_weights_is_refused_not_resumed(halfway, tmp_path):
    state = _copy(halfway, tmp_path)

    def poison(arrays, meta):
        arrays["leaf_0000"] = np.full_like(arrays["leaf_0000"], np.nan)

    _rewrite(state.path, poison)
    with pytest.warns(RuntimeWarning, match=r"non-finite values \(NaN or Inf\).*diverged"):
        result = fit(_loss, _init, _DATA, state=TrainingState(state.path, tag="mlp", save_every_s=1e9), **_FIT)
    assert result.resumed_from == 0 and np.all(np.isfinite(result.losses))


def _with_member(path, name: str, data: bytes, compress_type=zipfile.ZIP_STORED) -> None:
    with zipfile.ZipFile(path) as archive:
        members = {member: archive.read(member) for member in archive.namelist()}
    with zipfile.ZipFile(path, "w") as archive:
        for member, content in members.items():
            archive.writestr(member, data if member == name else content,
                             compress_type=compress_type if member == name else zipfile.ZIP_STORED)


def test_a_crafted_header_is_refused_without_allocating_it(halfway, tmp_path):
    """A header declaring 4 TiB used to escape as MemoryError from the "cannot be read" path."""
    state = _copy(halfway, tmp_path)
    header = b"{'descr': '<f4', 'fortran_order': False, 'shape': (1099511627776,), }"
    header += b" " * (117 - len(header)) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + b"\0" * 64
    _with_member(state.path, "leaf_0000.npy", npy)
    assert state.saved_steps() == 20  # the listing reads the metadata alone
    _refused(state, halfway[1], "cannot be read.*leaf_0000")


def test_a_compressed_member_is_refused_before_it_is_inflated(halfway, tmp_path):
    """A small file whose losses inflate to 128 MiB: refused from its header, never decompressed."""
    state = _copy(halfway, tmp_path)
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((2, 1 << 24), np.float32))
    _with_member(state.path, "losses.npy", buffer.getvalue(), zipfile.ZIP_DEFLATED)
    assert state.path.stat().st_size < 1 << 20
    tracemalloc.start()
    try:
        _refused(state, halfway[1], "cannot be read.*'losses' is compressed")
        assert tracemalloc.get_traced_memory()[1] < 16 << 20  # nowhere near the 128 MiB inside
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("field, value, match", [
    ("done", 10**9, "records 1000000000 steps done of 40"),
    ("done", 0, "records 0 steps done"),
    ("done", True, "records True steps done"),
    ("elapsed_s", -1.0, "records -1.0 seconds"),
    ("sittings", "two", "records 'two' sittings"),
    ("aux", ["mse", "mse"], "names its auxiliary losses"),
])
def test_a_state_with_impossible_progress_is_refused(halfway, tmp_path, field, value, match):
    state = _copy(halfway, tmp_path)
    _rewrite(state.path, lambda arrays, meta: meta.update({field: value}))
    _refused(state, halfway[1], f"cannot be resumed.*{match}")


@pytest.mark.parametrize("change, match", [
    (lambda arrays, meta: meta["fingerprint"].update(tag="other"), "another training"),
    (lambda arrays, meta: arrays.update(losses=arrays["losses"][:, :5]), r"'losses' is float32\[2, 5\]"),
    (lambda arrays, meta: arrays.pop("aux_mse"), "holds arrays"),
    (lambda arrays, meta: arrays.update(leaf_0000=arrays["leaf_0000"].astype(np.float64)), "leaf_0000.*float64"),
    (lambda arrays, meta: arrays.update(losses=np.full_like(arrays["losses"], np.inf)), "non-finite losses"),
])
def test_a_state_whose_arrays_do_not_fit_its_training_is_refused(halfway, tmp_path, change, match):
    state = _copy(halfway, tmp_path)
    _rewrite(state.path, change)
    _refused(state, halfway[1], match)


def test_a_state_whose_metadata_is_not_an_object_is_refused(halfway, tmp_path):
    state = _copy(halfway, tmp_path)
    with np.load(state.path, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    np.savez(state.path, **{**arrays, "__meta__": np.array("[1, 2]")})
    assert state.saved_steps() is None
    _refused(state, halfway[1], "cannot be read.*is a list, not an object")


def test_an_empty_file_is_refused(halfway, tmp_path):
    """An empty file used to escape load() as EOFError."""
    state = _copy(halfway, tmp_path)
    state.path.write_bytes(b"")
    assert state.saved_steps() is None
    _refused(state, halfway[1], "cannot be read")
