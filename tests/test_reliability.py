"""Reliability under misuse: generated bad inputs, no network, interrupted runs.

Property-based (hypothesis, bounded examples): every bad input below is bad *by construction*
(a NaN planted at a drawn index, a wrong rank, a mismatched length, a complex dtype, an
out-of-range action...), and each public function must refuse it with a ``ValueError`` /
``TypeError`` / ``KeyError`` naming the argument, before any expensive work and without a
warning. The last tests block sockets while the library runs, and kill a reproduce run mid-cell.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import actlib
from actlib import checks, envs, metrics
from actlib.data import Transitions
from actlib.methods import (
    ACFConfig,
    CAMPConfig,
    DMSConfig,
    GCLConfig,
    MarkovConfig,
    NashACFConfig,
    NMSACFConfig,
    PhaseNashConfig,
    VAEConfig,
)
from actlib.training_state import TrainingState

ROOT = Path(__file__).resolve().parents[1]
#: The bad-input suites' settings: 25 examples per property, drawn from a fixed seed so that CI
#: tries the same inputs on every run (``derandomize``). To hunt for new failures, draw fresh
#: random inputs, more of them: ``ACTLIB_FUZZ_EXAMPLES=400 ACTLIB_FUZZ_RANDOM=1 pytest tests/test_reliability*.py``.
FUZZ = settings(max_examples=int(os.environ.get("ACTLIB_FUZZ_EXAMPLES", "25")), deadline=None,
                derandomize=os.environ.get("ACTLIB_FUZZ_RANDOM", "0") != "1",
                suppress_health_check=[HealthCheck.too_slow])
REFUSALS = (ValueError, TypeError, KeyError)


def _refused(call, *names: str) -> None:
    """``call()`` must raise a refusal whose message names one of ``names``, with no warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(REFUSALS) as info:
            call()
    message = str(info.value)
    assert any(n in message for n in names), f"message {message!r} names none of {names}"


# --------------------------------------------------------------------------------------------
# bad arrays, by construction
# --------------------------------------------------------------------------------------------


@st.composite
def spoiled(draw, n: int = 40, k: int = 2):
    """A ``[n, k]`` float array spoiled in one drawn way; returns ``(array, how)``."""
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    good = rng.normal(size=(n, k))
    how = draw(st.sampled_from(["nan", "inf", "rank1", "rank4", "empty_rows", "empty_cols",
                                "complex", "text"]))
    if how in ("nan", "inf"):
        bad = good.copy()
        bad[draw(st.integers(0, n - 1)), draw(st.integers(0, k - 1))] = np.nan if how == "nan" else -np.inf
    elif how == "rank1":
        bad = good[:, 0]
    elif how == "rank4":
        bad = good.reshape(n, k, 1, 1)
    elif how == "empty_rows":
        bad = good[:0]
    elif how == "empty_cols":
        bad = good[:, :0]
    elif how == "complex":
        bad = good + 1j
    else:
        bad = "not an array"
    return bad, how


_GOOD = np.random.default_rng(1).normal(size=(40, 2))

METRIC_CALLS = {
    "r2_matrix(z)": (lambda x: metrics.r2_matrix(x, _GOOD, regressor="linear"), "z"),
    "r2_matrix(s)": (lambda x: metrics.r2_matrix(_GOOD, x, regressor="linear"), "s"),
    "baseline_r2": (lambda x: metrics.baseline_r2(x, regressor="linear"), "s"),
    "mi_matrix(s)": (lambda x: metrics.mi_matrix(x, _GOOD), "s"),
    "mi_matrix(z)": (lambda x: metrics.mi_matrix(_GOOD, x), "z"),
    "nmse(pred)": (lambda x: metrics.nmse(x, _GOOD), "pred"),
}


@pytest.mark.parametrize("name", METRIC_CALLS)
@FUZZ
@given(case=spoiled())
def test_metrics_refuse_spoiled_samples(name, case):
    call, arg = METRIC_CALLS[name]
    bad, how = case
    _refused(lambda: call(bad), arg)


MATRIX_CALLS = {
    "hungarian_align": lambda m: metrics.hungarian_align(m),
    "factorization_scores": lambda m: metrics.factorization_scores(m),
    "modularity": lambda m: metrics.modularity(m),
    "compactness": lambda m: metrics.compactness(m),
    "corrected_r2": lambda m: metrics.corrected_r2(m, baseline=np.zeros(2)),
}


@pytest.mark.parametrize("name", MATRIX_CALLS)
@FUZZ
@given(case=spoiled(n=2, k=2))
def test_matrix_metrics_refuse_spoiled_matrices(name, case):
    bad, how = case
    if how == "rank4":
        bad = np.asarray(bad).reshape(2, 2, 1)
    _refused(lambda: MATRIX_CALLS[name](bad), "R", "importance", "must")


_SCORE = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.nan, math.inf, -math.inf]))


@FUZZ
@given(values=st.lists(_SCORE, min_size=1, max_size=20))
def test_summary_statistics_refuse_non_finite_and_accept_finite(values):
    finite = all(math.isfinite(v) for v in values)
    for stat in (metrics.iqm_iqr, metrics.mean_ci95):
        if not finite:
            _refused(lambda s=stat: s(values), "finite")
            continue
        centre, spread = stat(values)
        assert min(values) - 1e-9 <= centre <= max(values) + 1e-9
        if stat is metrics.mean_ci95 and len(values) == 1:
            assert math.isnan(spread)  # documented: one value has no known spread
        else:
            assert math.isfinite(spread) and spread >= 0


# --------------------------------------------------------------------------------------------
# containers and configs
# --------------------------------------------------------------------------------------------


def _transition_fields(n=12):
    rng = np.random.default_rng(0)
    return dict(obs=rng.normal(size=(n, 3)).astype(np.float32), action=np.zeros(n, np.int32),
                next_obs=rng.normal(size=(n, 3)).astype(np.float32),
                state=np.zeros((n, 2), np.float32), next_state=np.zeros((n, 2), np.float32))


@FUZZ
@given(field=st.sampled_from(["obs", "next_obs", "state", "next_state", "action"]),
       spoil=st.sampled_from(["short", "nan", "object"]), index=st.integers(0, 11))
def test_transitions_refuse_spoiled_fields(field, spoil, index):
    fields = _transition_fields()
    value = fields[field]
    if spoil == "short":
        value = value[1:]
    elif spoil == "nan":
        if field == "action":
            value = value.astype(np.float32) + np.nan  # float NaN actions are never valid
        else:
            value = value.copy()
            value.reshape(len(value), -1)[index, 0] = np.nan
    else:
        value = np.array([object()] * len(value))
    fields[field] = value
    _refused(lambda: Transitions(**fields), field, "N", "action", "object", "dtype")


CONFIGS = {
    ACFConfig: dict(n_factors=2, n_actions=3),
    GCLConfig: dict(n_factors=2, n_actions=3),
    DMSConfig: dict(n_factors=2, n_actions=3),
    MarkovConfig: dict(n_factors=2, n_actions=3),
    NashACFConfig: dict(n_factors=2, n_actions=3),
    VAEConfig: dict(n_factors=2),
    CAMPConfig: dict(),
    NMSACFConfig: dict(n_factors=2, action_dim=2, max_steps=4),
    PhaseNashConfig: dict(n_factors=2, n_action_columns=2, n_phases=2, phase_weights=(0.5, 0.5)),
}
# Integer fields that must be positive in each config (beyond n_factors / n_actions).
_POSITIVE_INTS = ("n_factors", "n_actions", "latent_dim", "n_options", "action_dim", "max_steps",
                  "n_phases", "n_action_columns", "block", "energy_width", "adapter_hidden",
                  "summary_features", "heads", "head_dim", "phase_dim")


def _numeric_fields(cls, required):
    default = cls(**required)
    floats, ints = [], []
    for f in dataclasses.fields(cls):
        v = getattr(default, f.name)
        if isinstance(v, float):
            floats.append(f.name)
        elif isinstance(v, int) and not isinstance(v, bool) and f.name in _POSITIVE_INTS:
            ints.append(f.name)
    return floats, ints


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
@FUZZ
@given(data=st.data())
def test_method_configs_refuse_non_finite_numbers_and_bad_sizes(cls, data):
    required = CONFIGS[cls]
    floats, ints = _numeric_fields(cls, required)
    field = data.draw(st.sampled_from(floats + ints))
    if field in floats:
        bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf, True, False, np.bool_(True)]))
    else:
        bad = data.draw(st.one_of(st.integers(-5, 0), st.sampled_from([True, False, np.bool_(True)])))
    _refused(lambda: cls(**{**required, field: bad}), field)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
@FUZZ
@given(data=st.data())
def test_method_configs_take_numpy_scalars_as_the_numbers_they_hold(cls, data):
    required = CONFIGS[cls]
    floats, ints = _numeric_fields(cls, required)
    field = data.draw(st.sampled_from(floats + ints))
    value = getattr(cls(**required), field)
    kind = data.draw(st.sampled_from([np.float32, np.float64] if field in floats else [np.int32, np.int64, np.uint16]))
    assert getattr(cls(**{**required, field: kind(value)}), field) == pytest.approx(value, rel=1e-6)


def _names(message: str, name: str) -> bool:
    """Whether ``message`` names ``name`` as a whole word (as tools/reliability_probes.py reads it)."""
    import re

    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", message) is not None


def _loss_weights(cls):
    return [f.name for f in dataclasses.fields(cls) if f.name.startswith("lambda_")]


@pytest.mark.parametrize("cls", [c for c in CONFIGS if _loss_weights(c)], ids=lambda c: c.__name__)
def test_method_configs_name_the_negative_loss_weight_and_refuse_all_zero(cls):
    """``ACFConfig(lambda_fwd=-1)`` named no field ("loss weights must be >= 0 ...; got (1.0, -1.0, ...)")."""
    required = CONFIGS[cls]
    for field in _loss_weights(cls):
        with pytest.raises(ValueError) as info:
            cls(**{**required, field: -1.0})
        assert _names(str(info.value), field), str(info.value)
    if cls in (ACFConfig, MarkovConfig, NMSACFConfig):  # their losses are sums of the weighted terms only
        with pytest.raises(ValueError, match=rf"^{cls.__name__}'s loss weights \(.*\) must not all be 0"):
            cls(**{**required, **dict.fromkeys(_loss_weights(cls), 0.0)})


@pytest.mark.parametrize("cls", [c for c in CONFIGS if "encoder" in {f.name for f in dataclasses.fields(c)}],
                         ids=lambda c: c.__name__)
def test_method_configs_refuse_an_unknown_encoder_in_the_config(cls):
    """``ACFConfig(encoder='transformer')`` was accepted, and refused only by ``.init()``."""
    with pytest.raises(ValueError) as info:
        cls(**{**CONFIGS[cls], "encoder": "transformer"})
    assert _names(str(info.value), "encoder"), str(info.value)


def _width_fields(cls, required):
    """The layer-width fields of a config: ``*_hidden`` sequences, ``*_width`` and ``*_channels``."""
    return [f.name for f in dataclasses.fields(cls) if f.name.endswith(("hidden", "width", "channels"))
            and getattr(cls(**required), f.name) is not None]


@pytest.mark.parametrize("cls", [c for c in CONFIGS if _width_fields(c, CONFIGS[c])], ids=lambda c: c.__name__)
@FUZZ
@given(data=st.data())
def test_method_configs_refuse_widths_whose_parameters_cannot_be_trained_in_memory(cls, data):
    required = CONFIGS[cls]
    field = data.draw(st.sampled_from(_width_fields(cls, required)))
    wide = data.draw(st.integers(10**9, 10**30))
    default = getattr(cls(**required), field)
    bad = wide if checks.is_int(default) else (*default, wide)
    _refused(lambda: cls(**{**required, field: bad}), f"{cls.__name__}.{field}")


def _linear_loss(params, batch, key):
    return jnp.mean((batch["x"] @ params["w"]) ** 2)


@FUZZ
@given(data=st.data())
def test_fit_takes_numpy_scalars_as_the_numbers_they_hold(tmp_path_factory, data):
    """``fit(learning_rate=np.float32(1e-3))`` trains (it failed saving its state: float32 is not JSON)."""
    def scalar(value, kinds):
        return data.draw(st.sampled_from(kinds))(value)

    state = TrainingState(tmp_path_factory.mktemp("state") / "s.npz", tag="numpy-scalars")
    x = {"x": np.random.default_rng(0).normal(size=(16, 3)).astype(np.float32)}
    result = actlib.fit(_linear_loss, lambda key: {"w": jnp.ones((3, 1))}, x, progress=False, state=state,
                        steps=scalar(3, [np.int32, np.int64]), batch_size=scalar(8, [np.int64, np.uint8]),
                        seed=scalar(1, [np.int32, np.int64]), learning_rate=scalar(1e-3, [np.float32, np.float64]),
                        weight_decay=scalar(1e-4, [np.float32, np.float64]))
    assert result.losses.shape == (3,) and np.all(np.isfinite(result.losses))


@FUZZ
@given(rows=st.integers(10**5, 10**9), seeds=st.integers(1, 4))
def test_fit_refuses_parameters_beyond_the_memory_limit_before_allocating(rows, seeds):
    x = {"x": np.zeros((8, 3), np.float32)}
    _refused(lambda: actlib.fit(_linear_loss, lambda key: {"w": jnp.ones((3, rows)), "v": jnp.ones((rows, 10**5))},
                                x, steps=1, batch_size=4, seeds=list(range(seeds)), progress=False), "init_fn")


# --------------------------------------------------------------------------------------------
# wrongly typed records: a sidecar or a stored result whose JSON is not what it should be
# --------------------------------------------------------------------------------------------

_JSON_VALUES = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False),
                                      st.text(max_size=5)),
                            lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                    st.dictionaries(st.text(max_size=5), inner, max_size=3)),
                            max_leaves=6)


@FUZZ
@given(data=st.data())
def test_a_wrongly_typed_dataset_sidecar_is_a_corrupt_entry_rebuilt_with_a_warning(tmp_path_factory, data):
    from actlib.data import cached_dataset, dataset_cache_path

    root = tmp_path_factory.mktemp("datasets")
    config, built = {"seed": 0}, []

    def build():
        built.append(1)
        return {"x": np.arange(4)}

    cached_dataset("toy", config, build, root=root)
    sidecar = dataset_cache_path("toy", config, root=root).with_suffix(".json")
    stored = json.loads(sidecar.read_text())
    if data.draw(st.booleans()):  # the whole sidecar replaced
        bad = data.draw(_JSON_VALUES.filter(lambda v: not isinstance(v, dict)))
    else:  # one of its fields retyped
        field = data.draw(st.sampled_from(["format", "sha256"]))
        bad = {**stored, field: data.draw(_JSON_VALUES.filter(lambda v: v != stored[field]))}
    sidecar.write_text(json.dumps(bad))
    with pytest.warns(RuntimeWarning, match=r"dataset cache .*toy-.*\.npz failed verification"):
        again = cached_dataset("toy", config, build, root=root)
    assert np.array_equal(again["x"], np.arange(4)) and len(built) == 2
    assert json.loads(sidecar.read_text()) == stored  # rebuilt, the entry is whole again


@FUZZ
@given(data=st.data())
def test_a_wrongly_typed_stored_result_is_refused_naming_the_file_and_kept(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("data")
    with mock.patch.dict(os.environ, {"ACTLIB_DATA": str(folder)}):
        _check_retyped_result(folder, data)


def _check_retyped_result(folder: Path, data) -> None:
    import hashlib

    from actlib import results

    path = results.save_result("ch0_typed", {"diag": 0.5}, config={"steps": 1}, seeds=[0], wall_time_s=1.0,
                               command="python -m actlib.reproduce ch0", origin={"git_commit": "test"})
    record = json.loads(path.read_text())
    if data.draw(st.booleans()):
        bad = data.draw(_JSON_VALUES.filter(lambda v: not isinstance(v, dict)))
    else:
        field = data.draw(st.sampled_from(sorted(record)))
        kind = type(record[field])
        bad = {**record, field: data.draw(_JSON_VALUES.filter(lambda v: isinstance(v, bool) or not isinstance(v, kind)))}
        if field == "wall_time_s" and type(bad[field]) is int and bad[field] >= 0:
            return  # an integer wall time is a valid number of seconds
    payload = json.dumps(bad).encode()
    path.write_bytes(payload)  # registered as it is now: the checksum matches, the record does not
    manifest_path = folder / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["files"]["results/ch0_typed.json"] = {"sha256": hashlib.sha256(payload).hexdigest(), "size": len(payload)}
    manifest_path.write_text(json.dumps(manifest))
    _refused(lambda: results.load_result("ch0_typed"), "ch0_typed.json")
    assert path.read_bytes() == payload  # refused, not removed or rewritten


# --------------------------------------------------------------------------------------------
# environments and names
# --------------------------------------------------------------------------------------------

_ENVS = {}


def _env(name):
    if name not in _ENVS:
        env = envs.make(name)
        env.reset(seed=0)
        _ENVS[name] = env
    return _ENVS[name]


@pytest.mark.parametrize("name", envs.ALL_ENV_NAMES)
@FUZZ
@given(data=st.data())
def test_environments_refuse_out_of_range_and_non_integer_actions(name, data):
    env = _env(name)
    n = int(env.action_space.n)
    bad = data.draw(st.one_of(st.integers(max_value=-1), st.integers(min_value=n),
                              st.floats(allow_nan=True).filter(lambda x: not float(x).is_integer()),
                              st.sampled_from(["up", None, [1, 2]])))
    _refused(lambda: env.step(bad), "action")


@FUZZ
@given(name=st.text(min_size=1, max_size=12).filter(
    lambda s: s not in envs.ALL_ENV_NAMES and s not in actlib.assets.REGISTRY))
def test_unknown_names_are_key_errors_that_list_the_known_ones(name):
    with pytest.raises(KeyError, match="known"):
        envs.make(name)
    with pytest.raises(KeyError, match="known"):
        actlib.assets.resolve(name, download=False)


@FUZZ
@given(n=st.integers(max_value=0))
def test_collectors_refuse_non_positive_sizes(n):
    _refused(lambda: envs.collect("grid2d", n, seed=0), "n_transitions")


# each constructor argument that sets an image or table size, and an argument it is named with
_SIZED = {"grid2d": ("size", "cell_px", "render_scale"), "taxi": ("cell_px", "border_px", "render_cell_px"),
          "fourrooms": ("tile_size", "render_tile_size"), "doorkey": ("size", "tile_size", "render_tile_size"),
          "lamp": ("render_scale",)}


@pytest.mark.parametrize("name", _SIZED)
@FUZZ
@given(data=st.data())
def test_environments_refuse_huge_or_boolean_sizes_before_allocating(name, data):
    field = data.draw(st.sampled_from(_SIZED[name]))
    bad = data.draw(st.one_of(st.integers(10**5, 10**40), st.sampled_from([True, np.bool_(True)])))
    _refused(lambda: envs.make(name, **{field: bad}), field)


@FUZZ
@given(name=st.sampled_from(["grid2d", "taxi", "dbn_diagonal"]),
       sizes=st.one_of(st.tuples(st.integers(10**11, 10**40), st.integers(1, 10**40)),  # many transitions
                       st.tuples(st.integers(1, 1000), st.integers(10**11, 10**40))))  # one huge episode
def test_collectors_refuse_arrays_beyond_the_memory_limit_before_allocating(name, sizes):
    n, length = sizes  # at least 10**11 steps of at least 100 bytes: far above the 16 GiB limit
    _refused(lambda: envs.collect(name, n, seed=0, episode_length=length), "n_transitions")


@FUZZ
@given(text=st.text(min_size=1, max_size=8).filter(lambda s: s.strip() not in actlib.config.MODES))
def test_unknown_modes_are_refused(text):
    _refused(lambda: actlib.by_mode(1, 2, current=text), "mode")


# --------------------------------------------------------------------------------------------
# offline: the library never opens a socket
# --------------------------------------------------------------------------------------------


def test_quick_library_pipeline_runs_with_sockets_blocked(monkeypatch):
    """Collect, train ACF, score, read a cached result and resolve an asset with no network."""
    attempts = []

    def refuse(*args, **kwargs):
        attempts.append(args)
        raise OSError("network access attempted while sockets are blocked")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)

    from actlib.methods import acf

    data = envs.collect("grid2d", 512, seed=0)
    method = acf(ACFConfig(n_factors=2, n_actions=5, encoder_hidden=(32,)), data.obs.shape[1:])
    result = actlib.fit(method.loss, method.init, data, steps=20, batch_size=64, seed=0,
                        progress=False)
    z = np.asarray(method.encode(result.params, data.obs))
    R = metrics.r2_matrix(z, data.state, regressor="linear")
    assert R.shape == (2, 2) and np.all(np.isfinite(R))
    names = [p.stem for p in (ROOT / "data" / "results").glob("*.json")]
    assert actlib.results.load_result(sorted(names)[0])["values"]
    assert actlib.assets.resolve("pinball_simple_single", download=False).is_file()
    assert attempts == []


# --------------------------------------------------------------------------------------------
# interrupted runs lose at most the cell in progress
# --------------------------------------------------------------------------------------------

_FAKE_CHAPTER = textwrap.dedent('''
    """A two-run chapter whose second run blocks until killed (for the interruption test)."""
    import dataclasses, os, time
    from actlib.experiments.protocol import ChapterPlan, Run

    @dataclasses.dataclass(frozen=True)
    class FakeRun(Run):
        name: str
        seeds: tuple = (0,)
        steps: int = 1

        def as_config(self):
            return {"name": self.name}

        def execute(self, *, progress=True, resume=False):
            if self.name == "ch5_second" and os.environ.get("FAKE_BLOCK") == "1":
                print("SECOND-STARTED", flush=True)
                time.sleep(600)
            return {"timing_s": {"total": 0.0}, "summary": {"x": 1.0}}

    PLAN = ChapterPlan("ch5", domains=("pinball",), methods=("camp",),
                       runs=lambda mode, domains=None, methods=None: [FakeRun("ch5_first"), FakeRun("ch5_second")])
''')

_DRIVER = textwrap.dedent('''
    import sys
    from actlib import reproduce
    from actlib.experiments import protocol
    protocol.CHAPTER_MODULES["ch5"] = "fake_chapter"
    backend = sys.argv[2] if len(sys.argv) > 2 else "local"
    reproduce.run("ch5", mode="quick", progress=False, workers=int(sys.argv[1]), backend=backend)
''')


def test_killed_reproduce_keeps_finished_cells_and_resumes(tmp_path):
    (tmp_path / "fake_chapter.py").write_text(_FAKE_CHAPTER)
    env = {**os.environ, "ACTLIB_DATA": str(tmp_path / "data"), "FAKE_BLOCK": "1",
           "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen([sys.executable, "-c", _DRIVER, "1"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    for line in proc.stdout:
        if "SECOND-STARTED" in line or time.monotonic() > deadline:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    results = tmp_path / "data" / "results"
    assert sorted(p.name for p in results.iterdir()) == ["ch5_first_quick.json"]  # no partial file
    manifest = json.loads((tmp_path / "data" / "manifest.json").read_text())
    assert list(manifest["files"]) == ["results/ch5_first_quick.json"]

    env["FAKE_BLOCK"] = "0"
    rerun = subprocess.run([sys.executable, "-c", _DRIVER, "1"], env=env, capture_output=True,
                           text=True, timeout=120, check=True)
    assert "ch5_first_quick: up to date, skipped" in rerun.stdout
    assert "ch5_second_quick: running" in rerun.stdout
    assert sorted(p.name for p in results.iterdir()) == ["ch5_first_quick.json", "ch5_second_quick.json"]


def test_parallel_workers_store_every_cell_in_one_manifest(tmp_path, monkeypatch):
    """Two worker processes finish cells concurrently; the locked manifest keeps both entries."""
    (tmp_path / "fake_chapter.py").write_text(_FAKE_CHAPTER)
    env = {**os.environ, "ACTLIB_DATA": str(tmp_path / "data"), "FAKE_BLOCK": "0",
           "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    out = subprocess.run([sys.executable, "-c", _DRIVER, "2"], env=env, capture_output=True,
                         text=True, timeout=300, check=True).stdout
    assert "2 cell(s) on 2 worker process(es)" in out
    manifest = json.loads((tmp_path / "data" / "manifest.json").read_text())
    assert sorted(manifest["files"]) == ["results/ch5_first_quick.json", "results/ch5_second_quick.json"]
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path / "data"))
    assert actlib.results.verify_manifest() == []


def _stored(data: Path) -> dict:
    """Each stored result's values, seeds and config (what must not depend on the backend)."""
    return {path.name: {key: json.loads(path.read_text())[key] for key in ("values", "seeds", "config")}
            for path in sorted((data / "results").iterdir())}


def test_ray_backend_stores_the_same_results_as_the_local_run(tmp_path):
    """``--backend ray`` on a local Ray cluster: the cells run as Ray tasks, and the driver stores
    exactly the records the local run stores (values, seeds, config) in one valid manifest."""
    pytest.importorskip("ray")
    (tmp_path / "fake_chapter.py").write_text(_FAKE_CHAPTER)
    runs = {}
    for backend in ("local", "ray"):
        env = {**os.environ, "ACTLIB_DATA": str(tmp_path / backend), "FAKE_BLOCK": "0",
               "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        env.pop("RAY_ADDRESS", None)  # a local cluster, never a user's running one
        runs[backend] = subprocess.run([sys.executable, "-c", _DRIVER, "2", backend], env=env,
                                       capture_output=True, text=True, timeout=300, check=True).stdout
    assert "2 cell(s) as Ray tasks on 2 CPU(s)" in runs["ray"]
    assert _stored(tmp_path / "ray") == _stored(tmp_path / "local")
    manifest = json.loads((tmp_path / "ray" / "manifest.json").read_text())
    assert sorted(manifest["files"]) == ["results/ch5_first_quick.json", "results/ch5_second_quick.json"]


def test_bad_backend_arguments_are_refused_before_any_work():
    from actlib import reproduce

    _refused(lambda: reproduce.run("ch5", mode="quick", backend="slurm"), "backend")
    _refused(lambda: reproduce.run("ch5", mode="quick", address="10.0.0.1:6379"), "address")


def test_jax_keys_are_not_silently_reused_across_seeds():
    """Different seeds give different parameters; the same seed gives identical ones."""
    from actlib.methods import acf

    method = acf(ACFConfig(n_factors=2, n_actions=3, encoder_hidden=(8,)), (4,))
    a, b, c = (method.init(jax.random.key(s)) for s in (0, 0, 1))
    leaves = [jax.tree_util.tree_leaves(p) for p in (a, b, c)]
    assert all(np.array_equal(x, y) for x, y in zip(leaves[0], leaves[1], strict=True))
    assert any(not np.array_equal(x, y) for x, y in zip(leaves[0], leaves[2], strict=True))
