"""A catalogue of hostile inputs against actlib's public API, each outcome classified.

Usage: python tools/reliability_probes.py [--class NAME ...] [--show unclear,silent,...] [--strict]

Every probe makes one small call (no training beyond a few steps, small arrays; the whole
catalogue runs in a few minutes on one core) in this process, catching every exception but
``KeyboardInterrupt`` and ``SystemExit``. Each probe runs with ``$ACTLIB_DATA`` and
``$ACTLIB_CACHE`` pointing at fresh temporary folders, so no probe reads or writes the
repository's ``data/`` or the user's cache. Warnings are silenced: only raising counts.

A probe names the *argument* that a clear refusal must name, and is of one of three kinds.

``refuse``: bad input, which must be refused.

* **clear**: the call raises ``ValueError``, ``TypeError``, ``KeyError``, ``FileNotFoundError``
  (a missing stored file) or an exception class defined in ``actlib`` (``ResultIntegrityError``,
  ``ManifestError``, ``TrainingDivergedError``...), and its message names the argument: the name
  as a whole word (or its plural; case counts), e.g. ``size`` in ``"size must be a positive
  integer; got True"`` or ``ACFConfig.noise_std`` (``[A-Za-z0-9_]`` must not touch it);
* **unclear**: the call raises, but the message does not name the argument, or the exception is
  of another type (NumPy's ``_ArrayMemoryError``, a Flax or Gymnasium error, ``ZeroDivisionError``,
  ``AttributeError``, ``IndexError``...), whatever its message;
* **silent**: the call returns without raising. A probe marked ``reports`` calls a function that
  returns its findings instead of raising (:func:`actlib.results.verify_manifest`): a non-empty
  list of problems that names the argument is clear, one that does not is unclear, an empty one
  is silent.

``accept``: valid input (a NumPy scalar for a size, a mode in capitals...), which must work.

* **ok**: the call returns (and, when the probe has a ``check``, the answer is right);
* **refused-valid**: the call raises;
* **silent**: the call returns a wrong answer (its ``check`` says why): nothing warns the caller.

``store``: a stored result, checkpoint or manifest under a fresh ``$ACTLIB_DATA`` is damaged by
the probe's ``prepare`` step (a file truncated, deleted, retyped, replaced by a symbolic link),
or a write is attempted that must fail; then the call (``load_result``, ``verify_manifest``,
``save_result``...) must refuse, as a ``refuse`` probe. Before the call every file and link under
the data folder is recorded; if any of them changes or vanishes during the call, the outcome is
**lost** (whatever the call did): refusing must keep the bytes it refuses, and a refused write
must keep the record it would have replaced. A usable manifest counts as changed only when it
loses or alters an entry it had: a write that is not refused adds its entry, and is **silent**.

The command prints one table per class of probes, with the probes whose outcome is listed by
``--show`` (default: everything but clear and ok) and their exception type and first message
line, then the total line (``tried 112: clear 98, unclear 6, silent 4, lost 0, refused-valid 0,
ok 4``). It exits 0 (it is a report), or with ``--strict`` 1 when any probe is unclear, silent,
lost or refused-valid.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import hashlib
import json
import math
import os
import re
import shutil
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

CLEAR = "clear"
UNCLEAR = "unclear"
SILENT = "silent"
LOST = "lost"
REFUSED = "refused-valid"
OK = "ok"
OUTCOMES = (CLEAR, UNCLEAR, SILENT, LOST, REFUSED, OK)
#: Outcomes that ``--strict`` fails on, and that are listed by default.
PROBLEMS = (UNCLEAR, SILENT, LOST, REFUSED)
KINDS = ("refuse", "accept", "store")
#: Exception types whose message is read for the argument's name (besides actlib's own classes).
REFUSAL_TYPES = (ValueError, TypeError, KeyError, FileNotFoundError)
#: The store's manifest, relative to the data folder.
MANIFEST = "manifest.json"


@dataclasses.dataclass(frozen=True)
class Probe:
    """One hostile (or valid) input and what must happen to it (see the module docstring).

    Attributes:
        name: how the call reads, e.g. ``"Grid2D(size=True)"``.
        argument: the name a clear refusal's message must contain.
        call: the zero-argument call.
        kind: ``"refuse"``, ``"accept"`` or ``"store"``.
        group: the class of probes it belongs to (``"envs"``, ``"store"``...).
        prepare: run first, inside the probe's temporary data folder (store probes).
        check: accept probes: given the returned value, why the answer is wrong, or None.
        reports: the call returns a list of problems instead of raising.
    """

    name: str
    argument: str
    call: Callable[[], Any]
    kind: str = "refuse"
    group: str = ""
    prepare: Callable[[], None] | None = None
    check: Callable[[Any], str | None] | None = None
    reports: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}; got {self.kind!r}")


@dataclasses.dataclass(frozen=True)
class Result:
    """A probe's outcome, and the exception type and first message line behind it."""

    probe: Probe
    outcome: str
    detail: str = ""


# -- the classifier ----------------------------------------------------------------------------


def names(message: str, argument: str) -> bool:
    """Whether ``message`` names ``argument``: as a whole word, or its plural (case counts)."""
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(argument)}s?(?![A-Za-z0-9_])", message) is not None


def _first_line(text: str, limit: int = 160) -> str:
    line = text.strip().splitlines()[0] if text.strip() else ""
    return line if len(line) <= limit else line[:limit - 3] + "..."


def _type_name(error: BaseException) -> str:
    cls = type(error)
    return cls.__name__ if cls.__module__ == "builtins" else f"{cls.__module__}.{cls.__name__}"


def _refusal(error: BaseException, argument: str) -> Result | str:
    """The outcome of a raised refusal: clear if its type is a refusal and it names ``argument``."""
    ours = type(error).__module__.split(".")[0] == "actlib"
    clear = (isinstance(error, REFUSAL_TYPES) or ours) and names(str(error), argument)
    return CLEAR if clear else UNCLEAR


def _snapshot(root: Path) -> dict[str, bytes | str]:
    """Every file (its bytes) and symbolic link (its target) below ``root``, by relative path."""
    found: dict[str, bytes | str] = {}
    for folder, dirs, files in os.walk(root):
        for entry in (*dirs, *files):
            path = Path(folder) / entry
            if path.is_symlink():
                found[path.relative_to(root).as_posix()] = f"-> {os.readlink(path)}"
            elif path.is_file():
                found[path.relative_to(root).as_posix()] = path.read_bytes()
    return found


def _manifest_entries(data: bytes | str | None) -> dict | None:
    """The ``files`` section of a manifest's bytes, or None if they are not a usable manifest."""
    try:
        files = json.loads(data)["files"] if isinstance(data, bytes) else None
    except (ValueError, TypeError, KeyError):
        return None
    return files if isinstance(files, dict) else None


def _changed(before: dict[str, bytes | str], after: dict[str, bytes | str]) -> list[str]:
    """What was in ``before`` and is changed or gone in ``after``. A usable manifest counts as
    changed only when it loses or alters an entry it had (a write may add entries)."""
    changed = []
    for key, value in before.items():
        entries = _manifest_entries(value) if key == MANIFEST else None
        if entries is not None:
            now = _manifest_entries(after.get(key)) or {}
            kept = all(now.get(path) == entry for path, entry in entries.items())
        else:
            kept = after.get(key) == value
        if not kept:
            changed.append(key)
    return changed


@contextlib.contextmanager
def _environment(**values: str) -> Iterator[None]:
    """Set environment variables for the duration of the block, then restore them."""
    saved = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def run_probe(probe: Probe) -> Result:
    """Run ``probe`` in fresh temporary data and cache folders and classify what it did."""
    with tempfile.TemporaryDirectory(prefix="actlib-scratch-") as scratch, \
            _environment(ACTLIB_DATA=str(Path(scratch) / "data"), ACTLIB_CACHE=str(Path(scratch) / "cache")), \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")
        data = Path(scratch) / "data"
        if probe.prepare is not None:
            probe.prepare()
        before = _snapshot(data) if probe.kind == "store" else {}
        try:
            value, error = probe.call(), None
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as raised:  # noqa: BLE001 (every failure is an outcome here)
            value, error = None, raised
        lost = _changed(before, _snapshot(data)) if probe.kind == "store" else []
    if lost:
        return Result(probe, LOST, f"changed or removed: {', '.join(lost)}"
                      + (f" ({_type_name(error)}: {_first_line(str(error))})" if error is not None else ""))
    if error is not None:
        detail = f"{_type_name(error)}: {_first_line(str(error))}"
        if probe.kind == "accept":
            return Result(probe, REFUSED, detail)
        return Result(probe, _refusal(error, probe.argument), detail)
    if probe.kind == "accept":
        problem = probe.check(value) if probe.check is not None else None
        return Result(probe, SILENT, f"wrong answer: {problem}") if problem else Result(probe, OK)
    if probe.reports and value:
        report = "; ".join(str(item) for item in value)
        return Result(probe, CLEAR if names(report, probe.argument) else UNCLEAR, f"reported: {_first_line(report)}")
    return Result(probe, SILENT, f"returned {_first_line(repr(value), 100)}")


# -- shared inputs -----------------------------------------------------------------------------

NAN, INF = math.nan, math.inf
_RNG = np.random.default_rng(0)
S = _RNG.normal(size=(200, 2))  # ground-truth factors for the metrics
Z = S @ np.array([[1.0, 0.2], [0.1, 1.0]])  # latents that mostly hold them
R = np.array([[0.9, 0.1], [0.05, 0.8]])  # an R² matrix
#: Cheap regressor settings for every r2_matrix call (a probe that is not refused still runs it).
FAST = {"regressor": "linear"}


def _spoiled(a: np.ndarray, value: float) -> np.ndarray:
    a = a.copy()
    a[3, 1] = value
    return a


def _objects(a: np.ndarray) -> np.ndarray:
    return a.astype(object)


# -- envs ------------------------------------------------------------------------------------


def _stepped(env_name: str, action: Any):
    from actlib import envs

    env = envs.make(env_name)
    env.reset(seed=0)
    return env.step(action)


def _reset(env_name: str, seed: Any):
    from actlib import envs

    return envs.make(env_name).reset(seed=seed)


def _env_probes() -> list[Probe]:
    from actlib import envs
    from actlib.envs import DoorKey, FourRooms, Grid2D, Lamp, Taxi

    p = functools.partial(Probe, group="envs")

    return [
        p("Grid2D(size=True)", "size", lambda: Grid2D(size=True)),
        p("Grid2D(size=6.0)", "size", lambda: Grid2D(size=6.0)),
        p("Grid2D(size='6')", "size", lambda: Grid2D(size="6")),
        p("Grid2D(size=-3)", "size", lambda: Grid2D(size=-3)),
        p("Grid2D(size=1)", "size", lambda: Grid2D(size=1)),
        p("Grid2D(size=10**5)", "size", lambda: Grid2D(size=10**5)),
        p("Grid2D(cell_px=True)", "cell_px", lambda: Grid2D(cell_px=True)),
        p("Grid2D(cell_px=10**4)", "cell_px", lambda: Grid2D(cell_px=10**4)),
        p("Grid2D(render_scale=10**6)", "render_scale", lambda: Grid2D(render_scale=10**6)),
        p("Grid2D(max_steps=0)", "max_steps", lambda: Grid2D(max_steps=0)),
        p("Grid2D(max_steps=True)", "max_steps", lambda: Grid2D(max_steps=True)),
        p("Grid2D(noise_std=inf)", "noise_std", lambda: Grid2D(noise_std=INF)),
        p("Grid2D(noise_std=nan)", "noise_std", lambda: Grid2D(noise_std=NAN)),
        p("Grid2D(noise_std=-0.1)", "noise_std", lambda: Grid2D(noise_std=-0.1)),
        p("Grid2D(blur_sigma='0.6')", "blur_sigma", lambda: Grid2D(blur_sigma="0.6")),
        p("Grid2D(render_mode='human')", "render_mode", lambda: Grid2D(render_mode="human")),
        p("Taxi(cell_px=10**4)", "cell_px", lambda: Taxi(cell_px=10**4)),
        p("Taxi(p_riding=1.5)", "p_riding", lambda: Taxi(p_riding=1.5)),
        p("Taxi(p_riding=True)", "p_riding", lambda: Taxi(p_riding=True)),
        p("Taxi(starts='everywhere')", "starts", lambda: Taxi(starts="everywhere")),
        p("Taxi(terminate_on_delivery='no')", "terminate_on_delivery", lambda: Taxi(terminate_on_delivery="no")),
        p("FourRooms(terminate_at_goal='no')", "terminate_at_goal", lambda: FourRooms(terminate_at_goal="no")),
        p("FourRooms(tile_size=True)", "tile_size", lambda: FourRooms(tile_size=True)),
        p("DoorKey(size=4)", "size", lambda: DoorKey(size=4)),
        p("DoorKey(exploring_starts='false')", "exploring_starts", lambda: DoorKey(exploring_starts="false")),
        p("DoorKey(stage_probs=(0.5, 0.5))", "stage_probs", lambda: DoorKey(stage_probs=(0.5, 0.5))),
        p("DoorKey(reclosable_door='no')", "reclosable_door", lambda: DoorKey(reclosable_door="no")),
        p("Lamp(n_colours=True)", "n_colours", lambda: Lamp(n_colours=True)),
        p("Lamp(n_colours=3.0)", "n_colours", lambda: Lamp(n_colours=3.0)),
        p("Lamp(p_flip=nan)", "p_flip", lambda: Lamp(p_flip=NAN)),
        p("Lamp(hue_drift=-1)", "hue_drift", lambda: Lamp(hue_drift=-1)),
        p("make('dbn_diagonal', sigma=0)", "sigma", lambda: envs.make("dbn_diagonal", sigma=0)),
        p("make('dbn_diagonal', rho=inf)", "rho", lambda: envs.make("dbn_diagonal", rho=INF)),
        p("make('dbn_diagonal', c=-1)", "c", lambda: envs.make("dbn_diagonal", c=-1)),
        p("make('dbn_diagonal', b=True)", "b", lambda: envs.make("dbn_diagonal", b=True)),
        p("make('gridd2')", "environment", lambda: envs.make("gridd2")),
        p("make(None)", "environment", lambda: envs.make(None)),
        p("describe('taxii')", "environment", lambda: envs.describe("taxii")),
        p("make('grid2d', colour=3)", "colour", lambda: envs.make("grid2d", colour=3)),
        p("grid2d.step(5)", "action", lambda: _stepped("grid2d", 5)),
        p("grid2d.step(-1)", "action", lambda: _stepped("grid2d", -1)),
        p("grid2d.step(1.0)", "action", lambda: _stepped("grid2d", 1.0)),
        p("grid2d.step(True)", "action", lambda: _stepped("grid2d", True)),
        p("taxi.step('up')", "action", lambda: _stepped("taxi", "up")),
        p("grid2d.reset(seed=1.5)", "seed", lambda: _reset("grid2d", 1.5)),
        p("grid2d.reset(seed=-1)", "seed", lambda: _reset("grid2d", -1)),
        p("Grid2D(size=np.int64(6))", "size", lambda: Grid2D(size=np.int64(6)), "accept"),
        p("Grid2D(noise_std=np.float32(0.1))", "noise_std", lambda: Grid2D(noise_std=np.float32(0.1)), "accept"),
        p("Taxi(cell_px=np.int64(4), border_px=np.int64(2))", "cell_px",
          lambda: Taxi(cell_px=np.int64(4), border_px=np.int64(2)), "accept"),
        p("grid2d.step(np.int64(1))", "action", lambda: _stepped("grid2d", np.int64(1)), "accept"),
    ]


# -- collect -----------------------------------------------------------------------------------


def _collect(*args, **kwargs):
    from actlib.envs import collect

    return collect(*args, **kwargs)


def _collect_probes() -> list[Probe]:
    from actlib.envs import Grid2D

    p = functools.partial(Probe, group="collect")

    return [
        p("collect('grid2d', 10, seed=1.5)", "seed", lambda: _collect("grid2d", 10, seed=1.5)),
        p("collect('grid2d', 10, seed='0')", "seed", lambda: _collect("grid2d", 10, seed="0")),
        p("collect('grid2d', 10, seed=True)", "seed", lambda: _collect("grid2d", 10, seed=True)),
        p("collect('grid2d', 10, seed=None)", "seed", lambda: _collect("grid2d", 10, seed=None)),
        p("collect('grid2d', True, seed=0)", "n_transitions", lambda: _collect("grid2d", True, seed=0)),
        p("collect('grid2d', 0, seed=0)", "n_transitions", lambda: _collect("grid2d", 0, seed=0)),
        p("collect('grid2d', 10.0, seed=0)", "n_transitions", lambda: _collect("grid2d", 10.0, seed=0)),
        p("collect('grid2d', 10**12, seed=0)", "n_transitions", lambda: _collect("grid2d", 10**12, seed=0)),
        p("collect('grid2d', 10, seed=0, episode_length=10**12)", "episode_length",
          lambda: _collect("grid2d", 10, seed=0, episode_length=10**12)),
        p("collect('grid2d', 10, seed=0, episode_length=0)", "episode_length",
          lambda: _collect("grid2d", 10, seed=0, episode_length=0)),
        p("collect('grid2d', 10, seed=0, episode_length=True)", "episode_length",
          lambda: _collect("grid2d", 10, seed=0, episode_length=True)),
        p("collect('grid2d', 10, seed=0, policy='greedy')", "policy",
          lambda: _collect("grid2d", 10, seed=0, policy="greedy")),
        p("collect('grid2d', 10, seed=0, policy=[0.5, 0.5])", "policy",
          lambda: _collect("grid2d", 10, seed=0, policy=[0.5, 0.5])),
        p("collect('grid2d', 10, seed=0, policy=[nan] * 5)", "policy",
          lambda: _collect("grid2d", 10, seed=0, policy=[NAN] * 5)),
        p("collect('grid2d', 10, seed=0, policy=<returns action 7>)", "policy",
          lambda: _collect("grid2d", 10, seed=0, policy=lambda rng, s: np.full(len(s), 7))),
        p("collect('grid2d', 10, seed=0, policy=<returns float actions>)", "policy",
          lambda: _collect("grid2d", 10, seed=0, policy=lambda rng, s: np.zeros(len(s)))),
        p("collect('grid2d', 10, seed=0, policy=<one action too many>)", "policy",
          lambda: _collect("grid2d", 10, seed=0, policy=lambda rng, s: np.zeros(len(s) + 1, int))),
        p("collect('nope', 10, seed=0)", "environment", lambda: _collect("nope", 10, seed=0)),
        p("collect(Grid2D(), 10, seed=0, noise_std=0.1)", "env_kwargs",
          lambda: _collect(Grid2D(), 10, seed=0, noise_std=0.1)),
        p("collect('grid2d', 10, seed=0, noise_std=inf)", "noise_std",
          lambda: _collect("grid2d", 10, seed=0, noise_std=INF)),
        p("collect('dbn_diagonal', 10, seed=0, sigma=nan)", "sigma",
          lambda: _collect("dbn_diagonal", 10, seed=0, sigma=NAN)),
        p("collect('grid2d', np.int64(20), seed=np.int64(0))", "n_transitions",
          lambda: _collect("grid2d", np.int64(20), seed=np.int64(0)), "accept"),
        p("collect('grid2d', 20, seed=0, episode_length=np.int64(5))", "episode_length",
          lambda: _collect("grid2d", 20, seed=0, episode_length=np.int64(5)), "accept"),
    ]


# -- method configs ----------------------------------------------------------------------------


def _acf_init(encoder: str):
    import jax

    from actlib.methods import ACFConfig, acf

    return acf(ACFConfig(2, 5, encoder=encoder, encoder_hidden=(8,)), (4,)).init(jax.random.key(0))


def _config_probes() -> list[Probe]:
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

    p = functools.partial(Probe, group="configs")

    return [
        p("ACFConfig(n_factors=True, n_actions=5)", "n_factors", lambda: ACFConfig(True, 5)),
        p("ACFConfig(n_factors=2.0, n_actions=5)", "n_factors", lambda: ACFConfig(2.0, 5)),
        p("ACFConfig(n_factors='2', n_actions=5)", "n_factors", lambda: ACFConfig("2", 5)),
        p("ACFConfig(2, n_actions=1)", "n_actions", lambda: ACFConfig(2, 1)),
        p("ACFConfig(2, 5, encoder_hidden=(10**12,))", "encoder_hidden", lambda: ACFConfig(2, 5, encoder_hidden=(10**12,))),
        p("ACFConfig(2, 5, encoder_hidden=(64, 0))", "encoder_hidden", lambda: ACFConfig(2, 5, encoder_hidden=(64, 0))),
        p("ACFConfig(2, 5, encoder_hidden=(True,))", "encoder_hidden", lambda: ACFConfig(2, 5, encoder_hidden=(True,))),
        p("ACFConfig(2, 5, energy_width=0)", "energy_width", lambda: ACFConfig(2, 5, energy_width=0)),
        p("ACFConfig(2, 5, noise_std=nan)", "noise_std", lambda: ACFConfig(2, 5, noise_std=NAN)),
        p("ACFConfig(2, 5, noise_std=inf)", "noise_std", lambda: ACFConfig(2, 5, noise_std=INF)),
        p("ACFConfig(2, 5, noise_std=-0.1)", "noise_std", lambda: ACFConfig(2, 5, noise_std=-0.1)),
        p("ACFConfig(2, 5, lambda_align=nan)", "lambda_align", lambda: ACFConfig(2, 5, lambda_align=NAN)),
        p("ACFConfig(2, 5, lambda_fwd=-1)", "lambda_fwd", lambda: ACFConfig(2, 5, lambda_fwd=-1.0)),
        p("ACFConfig(2, 5, policy_correction='no')", "policy_correction", lambda: ACFConfig(2, 5, policy_correction="no")),
        p("ACFConfig(2, 5, noop_action=5)", "noop_action", lambda: ACFConfig(2, 5, noop_action=5)),
        p("ACFConfig(2, 5, n_negatives=1)", "n_negatives", lambda: ACFConfig(2, 5, n_negatives=1)),
        p("ACFConfig(2, 5, encoder='transformer')", "encoder", lambda: ACFConfig(2, 5, encoder="transformer")),
        p("acf(ACFConfig(2, 5, encoder='transformer'), (4,)).init(key)", "encoder", lambda: _acf_init("transformer")),
        p("GCLConfig(2, 5, n_negatives=True)", "n_negatives", lambda: GCLConfig(2, 5, n_negatives=True)),
        p("GCLConfig(2, 5, encoder='rnn')", "encoder", lambda: GCLConfig(2, 5, encoder="rnn")),
        p("MarkovConfig(2, 5, encoder_bounded='yes')", "encoder_bounded", lambda: MarkovConfig(2, 5, encoder_bounded="yes")),
        p("MarkovConfig(2, 5, lambda_inv=-1)", "lambda_inv", lambda: MarkovConfig(2, 5, lambda_inv=-1.0)),
        p("MarkovConfig(2, 5, smooth_threshold=inf)", "smooth_threshold", lambda: MarkovConfig(2, 5, smooth_threshold=INF)),
        p("DMSConfig(2, 5, beta=nan)", "beta", lambda: DMSConfig(2, 5, beta=NAN)),
        p("DMSConfig(2, 5, likelihood='poisson')", "likelihood", lambda: DMSConfig(2, 5, likelihood="poisson")),
        p("DMSConfig(2, 5, straight_through='no')", "straight_through", lambda: DMSConfig(2, 5, straight_through="no")),
        p("DMSConfig(2, 5, gumbel_temperature=0)", "gumbel_temperature", lambda: DMSConfig(2, 5, gumbel_temperature=0.0)),
        p("VAEConfig(True)", "n_factors", lambda: VAEConfig(True)),
        p("VAEConfig(2, beta=inf)", "beta", lambda: VAEConfig(2, beta=INF)),
        p("VAEConfig(2, decoder='gan')", "decoder", lambda: VAEConfig(2, decoder="gan")),
        p("NashACFConfig(1, 5)", "n_factors", lambda: NashACFConfig(1, 5)),
        p("NashACFConfig(2, 5, players='everyone')", "players", lambda: NashACFConfig(2, 5, players="everyone")),
        p("NashACFConfig(2, 5, log_eps=0)", "log_eps", lambda: NashACFConfig(2, 5, log_eps=0.0)),
        p("NashACFConfig(2, 5, adapter_layers=-1)", "adapter_layers", lambda: NashACFConfig(2, 5, adapter_layers=-1)),
        p("PhaseNashConfig(2, 2, 2, phase_weights=(0.5, 0.6))", "phase_weights",
          lambda: PhaseNashConfig(2, 2, 2, phase_weights=(0.5, 0.6))),
        p("PhaseNashConfig(2, 2, 2, phase_weights=(nan, nan))", "phase_weights",
          lambda: PhaseNashConfig(2, 2, 2, phase_weights=(NAN, NAN))),
        p("PhaseNashConfig(2, 2, 2, (0.5, 0.5), objective='best')", "objective",
          lambda: PhaseNashConfig(2, 2, 2, (0.5, 0.5), objective="best")),
        p("NMSACFConfig(2, 3, 5, heads=True)", "heads", lambda: NMSACFConfig(2, 3, 5, heads=True)),
        p("NMSACFConfig(2, 3, max_steps=0)", "max_steps", lambda: NMSACFConfig(2, 3, 0)),
        p("NMSACFConfig(2, 3, 5, lambda_fwd=-1)", "lambda_fwd", lambda: NMSACFConfig(2, 3, 5, lambda_fwd=-1.0)),
        p("CAMPConfig(noise_std=0)", "noise_std", lambda: CAMPConfig(noise_std=0.0)),
        p("CAMPConfig(encoder='vit')", "encoder", lambda: CAMPConfig(encoder="vit")),
        p("CAMPConfig(min_log_std=nan)", "min_log_std", lambda: CAMPConfig(min_log_std=NAN)),
        p("CAMPConfig(model_hidden=(10**12,))", "model_hidden", lambda: CAMPConfig(model_hidden=(10**12,))),
        p("CAMPConfig(cnn_strides=(2, 0, 2))", "cnn_strides", lambda: CAMPConfig(cnn_strides=(2, 0, 2))),
        p("ACFConfig(np.int64(2), np.int64(5))", "n_factors", lambda: ACFConfig(np.int64(2), np.int64(5)), "accept"),
        p("ACFConfig(2, 5, noise_std=np.float32(0.1))", "noise_std",
          lambda: ACFConfig(2, 5, noise_std=np.float32(0.1)), "accept"),
        p("ACFConfig(2, 5, policy_correction=np.bool_(False))", "policy_correction",
          lambda: ACFConfig(2, 5, policy_correction=np.bool_(False)), "accept"),
        p("CAMPConfig(latent_dim=np.int64(4))", "latent_dim", lambda: CAMPConfig(latent_dim=np.int64(4)), "accept"),
    ]


# -- fit ---------------------------------------------------------------------------------------


def _loss(params, batch, key):
    return jnp.mean((batch["x"] @ params["w"] - batch["y"]) ** 2)


def _vector_loss(params, batch, key):
    return batch["x"] @ params["w"] - batch["y"]


def _init(key):
    return {"w": jnp.zeros(3)}


def _huge_init(key):
    return {"w": jnp.zeros((10**6, 10**6))}


_FIT_DATA = {"x": np.ones((16, 3), np.float32), "y": np.zeros(16, np.float32)}


def _fit(*, loss_fn=_loss, init_fn=_init, data=None, **changes):
    from actlib import fit

    kwargs = {"steps": 2, "batch_size": 4, "progress": False, **changes}
    return fit(loss_fn, init_fn, _FIT_DATA if data is None else data, **kwargs)


def _fit_with_damaged_state():
    from actlib._io import cache_root
    from actlib.training_state import TrainingState

    path = cache_root() / "state.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"PK\x03\x04 not a zip archive")
    return _fit(state=TrainingState(path, tag="probe"))


def _fit_probes() -> list[Probe]:
    from actlib.training_state import TrainingState

    p = functools.partial(Probe, group="fit")

    nan_data = {"x": _spoiled(np.ones((16, 3), np.float32), NAN), "y": np.zeros(16, np.float32)}
    return [
        p("fit(steps=True)", "steps", lambda: _fit(steps=True)),
        p("fit(steps=0)", "steps", lambda: _fit(steps=0)),
        p("fit(steps=2.0)", "steps", lambda: _fit(steps=2.0)),
        p("fit(batch_size=True)", "batch_size", lambda: _fit(batch_size=True)),
        p("fit(batch_size=17) on N=16", "batch_size", lambda: _fit(batch_size=17)),
        p("fit(seed=1.5)", "seed", lambda: _fit(seed=1.5)),
        p("fit(seed='0')", "seed", lambda: _fit(seed="0")),
        p("fit(seed=True)", "seed", lambda: _fit(seed=True)),
        p("fit(seeds=[0, 0])", "seeds", lambda: _fit(seeds=[0, 0])),
        p("fit(seeds='01')", "seeds", lambda: _fit(seeds="01")),
        p("fit(seeds=[0, 1.5])", "seeds", lambda: _fit(seeds=[0, 1.5])),
        p("fit(seeds=[])", "seeds", lambda: _fit(seeds=[])),
        p("fit(learning_rate=nan)", "learning_rate", lambda: _fit(learning_rate=NAN)),
        p("fit(learning_rate=inf)", "learning_rate", lambda: _fit(learning_rate=INF)),
        p("fit(learning_rate=-1e-3)", "learning_rate", lambda: _fit(learning_rate=-1e-3)),
        p("fit(learning_rate='1e-3')", "learning_rate", lambda: _fit(learning_rate="1e-3")),
        p("fit(weight_decay=-1)", "weight_decay", lambda: _fit(weight_decay=-1.0)),
        p("fit(loop='while')", "loop", lambda: _fit(loop="while")),
        p("fit(seed_batching='pmap')", "seed_batching", lambda: _fit(seed_batching="pmap")),
        p("fit(chunk_size=0)", "chunk_size", lambda: _fit(chunk_size=0)),
        p("fit(data=<object arrays>)", "data", lambda: _fit(data={k: _objects(v) for k, v in _FIT_DATA.items()})),
        p("fit(data=<N 16 and 15>)", "data", lambda: _fit(data={"x": _FIT_DATA["x"], "y": np.zeros(15)})),
        p("fit(data={})", "data", lambda: _fit(data={})),
        p("fit(data=<NaN in x>)", "data", lambda: _fit(data=nan_data)),
        p("fit(state='state.npz')", "state", lambda: _fit(state="state.npz")),
        p("fit(init_fn=<10**12 parameters>)", "init_fn", lambda: _fit(init_fn=_huge_init)),
        p("fit(loss_fn=<returns a vector>)", "loss_fn", lambda: _fit(loss_fn=_vector_loss)),
        p("TrainingState('s.npz', tag='')", "tag", lambda: TrainingState("s.npz", tag="")),
        p("TrainingState('s.npz', tag='t', save_every_s=True)", "save_every_s",
          lambda: TrainingState("s.npz", tag="t", save_every_s=True)),
        p("TrainingState('s.npz', tag='t', save_every_s=nan)", "save_every_s",
          lambda: TrainingState("s.npz", tag="t", save_every_s=NAN)),
        p("TrainingState('s.txt', tag='t')", "path", lambda: TrainingState("s.txt", tag="t")),
        p("TrainingState(5, tag='t')", "path", lambda: TrainingState(5, tag="t")),
        p("fit(learning_rate=np.float32(1e-3))", "learning_rate", lambda: _fit(learning_rate=np.float32(1e-3)), "accept"),
        p("fit(steps=np.int64(3), batch_size=np.int64(4))", "steps",
          lambda: _fit(steps=np.int64(3), batch_size=np.int64(4)), "accept"),
        p("fit(seeds=[np.int64(0), np.int64(1)])", "seeds", lambda: _fit(seeds=[np.int64(0), np.int64(1)]), "accept"),
        p("fit(state=<damaged file>) trains from step 0", "state", _fit_with_damaged_state, "accept"),
    ]


# -- metrics -----------------------------------------------------------------------------------


def _r2(z=Z, s=S, **kwargs):
    from actlib import r2_matrix

    return r2_matrix(z, s, **{**FAST, **kwargs})


def _scale_invariance(regressor: str, **kwargs) -> Probe:
    """``r2_matrix(s * 1e200, s)`` must equal ``r2_matrix(s, s)``: R² does not depend on units."""
    def call():
        return _r2(S * 1e200, S, regressor=regressor, **kwargs), _r2(S, S, regressor=regressor, **kwargs)

    def check(answers):
        scaled, plain = answers
        if np.allclose(scaled, plain, atol=0.02):
            return None
        return f"diagonal {np.round(np.diag(scaled), 3).tolist()} for s*1e200, {np.round(np.diag(plain), 3).tolist()} for s"

    return Probe(f"r2_matrix(s*1e200, s, regressor={regressor!r}) == r2_matrix(s, s)", "z", call, "accept", "metrics",
                 check=check)


def _metric_probes() -> list[Probe]:
    from actlib import (
        axis_leak,
        compactness,
        corrected_r2,
        factorization_scores,
        hungarian_align,
        iqm_iqr,
        mean_ci95,
        mi_matrix,
        modularity,
        nmse,
        seed_spread,
    )
    from actlib.metrics import off_ch3_lower_bound

    p = functools.partial(Probe, group="metrics")

    b = np.array([0.1, 0.2])
    return [
        p("r2_matrix(z, s, regressor='svm')", "regressor", lambda: _r2(regressor="svm")),
        p("r2_matrix(z[:, :, None, None], s)", "z", lambda: _r2(Z[:, :, None, None])),
        p("r2_matrix(<object z>, s)", "z", lambda: _r2(_objects(Z))),
        p("r2_matrix(<z with NaN>, s)", "z", lambda: _r2(_spoiled(Z, NAN))),
        p("r2_matrix(z, <s with Inf>)", "s", lambda: _r2(s=_spoiled(S, INF))),
        p("r2_matrix(<complex z>, s)", "z", lambda: _r2(Z + 1j)),
        p("r2_matrix(z[:100], s)", "z", lambda: _r2(Z[:100])),
        p("r2_matrix(z, <constant s column>)", "s", lambda: _r2(s=np.c_[S[:, 0], np.ones(200)])),
        p("r2_matrix(z, s, test_fraction=1.5)", "test_fraction", lambda: _r2(test_fraction=1.5)),
        p("r2_matrix(z, s, test_fraction=True)", "test_fraction", lambda: _r2(test_fraction=True)),
        p("r2_matrix(z, s, steps=True)", "steps", lambda: _r2(steps=True)),
        p("r2_matrix(z, s, seed=1.5)", "seed", lambda: _r2(seed=1.5)),
        p("r2_matrix(z, s, clip='no')", "clip", lambda: _r2(clip="no")),
        p("r2_matrix(z, s, learning_rate=nan)", "learning_rate", lambda: _r2(learning_rate=NAN)),
        p("r2_matrix(z, s, activation='gelu')", "activation", lambda: _r2(activation="gelu")),
        p("r2_matrix(z, s, z_blocks=5)", "z_blocks", lambda: _r2(z_blocks=5)),
        p("r2_matrix(z, s, s_blocks=[[0], [7]])", "s_blocks", lambda: _r2(s_blocks=[[0], [7]])),
        p("corrected_r2(<R above 1>, baseline=b)", "R", lambda: corrected_r2(R + 0.5, baseline=b)),
        p("corrected_r2(R, baseline=[0.5, 1.5])", "baseline", lambda: corrected_r2(R, baseline=[0.5, 1.5])),
        p("corrected_r2(R, baseline=[0.1])", "baseline", lambda: corrected_r2(R, baseline=[0.1])),
        p("corrected_r2(R, s=s, baseline=b)", "baseline", lambda: corrected_r2(R, S, baseline=b)),
        p("corrected_r2(R, baseline=b, eps=-1)", "eps", lambda: corrected_r2(R, baseline=b, eps=-1.0)),
        p("corrected_r2(R, baseline=b, eps=nan)", "eps", lambda: corrected_r2(R, baseline=b, eps=NAN)),
        p("factorization_scores(<R with NaN>)", "R", lambda: factorization_scores(_spoiled(np.tile(R, (2, 1)), NAN))),
        p("factorization_scores(<negative R>)", "R", lambda: factorization_scores(R - 0.5)),
        p("factorization_scores(R[0])", "R", lambda: factorization_scores(R[0])),
        p("factorization_scores(R, align='no')", "align", lambda: factorization_scores(R, align="no")),
        p("hungarian_align(<R with Inf>)", "R", lambda: hungarian_align(_spoiled(np.tile(R, (2, 1)), INF))),
        p("compactness(<object matrix>)", "importance", lambda: compactness(_objects(R))),
        p("compactness(<negative matrix>)", "importance", lambda: compactness(-R)),
        p("modularity(np.zeros((0, 2)))", "importance", lambda: modularity(np.zeros((0, 2)))),
        p("modularity('R')", "importance", lambda: modularity("R")),
        p("axis_leak(z, z_next[:100], s, s_next)", "z_next", lambda: axis_leak(Z, Z[:100], S, S + 1)),
        p("axis_leak(z, z_next, s, s_next, atol=-1)", "atol", lambda: axis_leak(Z, Z + 1, S, S + 1, atol=-1.0)),
        p("axis_leak(z, z_next, s, s_next, atol=nan)", "atol", lambda: axis_leak(Z, Z + 1, S, S + 1, atol=NAN)),
        p("mi_matrix(s, z, n_neighbors=0)", "n_neighbors", lambda: mi_matrix(S, Z, n_neighbors=0)),
        p("mi_matrix(s, z, n_neighbors=True)", "n_neighbors", lambda: mi_matrix(S, Z, n_neighbors=True)),
        p("mi_matrix(s, z, n_neighbors=10**6)", "n_neighbors", lambda: mi_matrix(S, Z, n_neighbors=10**6)),
        p("mi_matrix(s, z, seed=1.5)", "seed", lambda: mi_matrix(S, Z, seed=1.5)),
        p("iqm_iqr([])", "x", lambda: iqm_iqr([])),
        p("iqm_iqr([1, nan])", "x", lambda: iqm_iqr([1.0, NAN])),
        p("mean_ci95('abc')", "x", lambda: mean_ci95("abc")),
        p("seed_spread([[1, 2]])", "x", lambda: seed_spread([[1.0, 2.0]])),
        p("nmse(pred[:100], target)", "pred", lambda: nmse(S[:100], S)),
        p("nmse(pred, <constant target>)", "target", lambda: nmse(S, np.ones_like(S))),
        p("nmse(pred, target, per_column='yes')", "per_column", lambda: nmse(S, S + 0.1, per_column="yes")),
        p("off_ch3_lower_bound(0.5, k=1)", "k", lambda: off_ch3_lower_bound(0.5, 1)),
        p("off_ch3_lower_bound(nan, k=2)", "off_max", lambda: off_ch3_lower_bound(NAN, 2)),
        _scale_invariance("linear"),
        _scale_invariance("knn"),
        _scale_invariance("mlp", steps=200),
        p("r2_matrix(np.float32 z, s)", "z", lambda: _r2(Z.astype(np.float32)), "accept"),
        p("corrected_r2(R, baseline=np.float32 b)", "baseline",
          lambda: corrected_r2(R, baseline=b.astype(np.float32)), "accept"),
    ]


# -- data --------------------------------------------------------------------------------------


def _fields(n: int = 8, **changes) -> dict[str, Any]:
    base = {"obs": np.zeros((n, 4), np.float32), "action": np.zeros(n, np.int32),
            "next_obs": np.zeros((n, 4), np.float32), "state": np.zeros((n, 2), np.float32),
            "next_state": np.zeros((n, 2), np.float32)}
    return {**base, **changes}


def _transitions(**changes):
    from actlib import Transitions

    return Transitions(**_fields(**changes))


def _cached(name: Any = "probe", config: Any = None, build: Callable[[], Any] = lambda: {"x": np.arange(3)}):
    from actlib import cached_dataset

    return cached_dataset(name, {"seed": 0} if config is None else config, build)


def _rebuilt_after_damage():
    """A damaged cache entry is rebuilt (with a warning), never used: the answer is build()'s."""
    from actlib.data import dataset_cache_path

    _cached()
    dataset_cache_path("probe", {"seed": 0}).write_bytes(b"damaged")
    return _cached(build=lambda: {"x": np.arange(3) + 10})


def _data_probes() -> list[Probe]:
    from actlib import minibatches, random_mlp_mixing, train_test_split

    p = functools.partial(Probe, group="data")

    n = 8
    return [
        p("Transitions(action=[-1, ...])", "action", lambda: _transitions(action=np.full(n, -1, np.int32))),
        p("Transitions(action=<float [N]>)", "action", lambda: _transitions(action=np.zeros(n, np.float32))),
        p("Transitions(action=<bool [N]>)", "action", lambda: _transitions(action=np.zeros(n, bool))),
        p("Transitions(action=<int [N, 2]>)", "action", lambda: _transitions(action=np.zeros((n, 2), np.int32))),
        p("Transitions(obs=<object array>)", "obs", lambda: _transitions(obs=_objects(np.zeros((n, 4))))),
        p("Transitions(obs=<int64 pixels>)", "obs", lambda: _transitions(obs=np.zeros((n, 4), np.int64))),
        p("Transitions(obs=<Python list>)", "obs", lambda: _transitions(obs=np.zeros((n, 4)).tolist())),
        p("Transitions(next_obs=<[N, 5]>)", "next_obs", lambda: _transitions(next_obs=np.zeros((n, 5), np.float32))),
        p("Transitions(state=<NaN>)", "state", lambda: _transitions(state=_spoiled(np.zeros((n, 2)), NAN))),
        p("Transitions(state=<[N]>)", "state", lambda: _transitions(state=np.zeros(n), next_state=np.zeros(n))),
        p("Transitions(reward=<Inf>)", "reward", lambda: _transitions(reward=np.full(n, INF))),
        p("Transitions(done=<int>)", "done", lambda: _transitions(done=np.zeros(n, np.int32))),
        p("Transitions(phase=<float>)", "phase", lambda: _transitions(phase=np.zeros(n))),
        p("Transitions(phase=[-1, ...])", "phase", lambda: _transitions(phase=np.full(n, -1))),
        p("Transitions(kappa=[-1, ...])", "kappa", lambda: _transitions(kappa=np.full(n, -1))),
        p("Transitions(kappa=[0, ...])", "kappa", lambda: _transitions(kappa=np.zeros(n, int))),
        p("Transitions(<N 8 and 7>)", "action", lambda: _transitions(action=np.zeros(7, np.int32))),
        p("train_test_split(data, 0, test_fraction=1.5)", "test_fraction",
          lambda: train_test_split(_transitions(), 0, test_fraction=1.5)),
        p("train_test_split(data, 0, test_fraction=nan)", "test_fraction",
          lambda: train_test_split(_transitions(), 0, test_fraction=NAN)),
        p("train_test_split(data, 0, test_fraction='0.2')", "test_fraction",
          lambda: train_test_split(_transitions(), 0, test_fraction="0.2")),
        p("train_test_split(data, key=1.5)", "key", lambda: train_test_split(_transitions(), 1.5)),
        p("train_test_split(data, key=True)", "key", lambda: train_test_split(_transitions(), True)),
        p("list(minibatches(data, True, 0))", "batch_size", lambda: list(minibatches(_transitions(), True, 0))),
        p("list(minibatches(data, 9, 0))", "batch_size", lambda: list(minibatches(_transitions(), 9, 0))),
        p("random_mlp_mixing(0, d_in=4, d_out=2)", "d_out", lambda: random_mlp_mixing(0, 4, 2)),
        p("random_mlp_mixing(0, d_in=True, d_out=4)", "d_in", lambda: random_mlp_mixing(0, True, 4)),
        p("random_mlp_mixing(0, 2, 4, depth=0)", "depth", lambda: random_mlp_mixing(0, 2, 4, depth=0)),
        p("random_mlp_mixing(key=1.5, 2, 4)", "key", lambda: random_mlp_mixing(1.5, 2, 4)),
        p("cached_dataset('bad/name', ...)", "name", lambda: _cached("bad/name")),
        p("cached_dataset(None, ...)", "name", lambda: _cached(None)),
        p("cached_dataset(..., config={'x': nan})", "config", lambda: _cached(config={"x": NAN})),
        p("cached_dataset(..., build=<object array>)", "build", lambda: _cached(build=lambda: {"x": np.array([None, 1])})),
        p("cached_dataset(..., build=<returns 5>)", "build", lambda: _cached(build=lambda: 5)),
        p("Transitions(<valid, int64 actions>)", "action", lambda: _transitions(action=np.zeros(n, np.int64)), "accept"),
        p("random_mlp_mixing(np.int64(0), np.int64(2), np.int64(4))", "d_in",
          lambda: random_mlp_mixing(np.int64(0), np.int64(2), np.int64(4)), "accept"),
        p("cached_dataset after its file is damaged: rebuilt", "build", _rebuilt_after_damage, "accept",
          check=lambda arrays: None if np.array_equal(arrays["x"], np.arange(3) + 10)
          else f"returned {arrays['x'].tolist()}, not the rebuilt arrays"),
    ]


# -- run modes ---------------------------------------------------------------------------------


def _mode_from(value: str):
    from actlib import mode

    with _environment(ACTBOOK_MODE=value):
        return mode()


def _mode_probes() -> list[Probe]:
    from actlib import by_mode, seeds

    p = functools.partial(Probe, group="modes")

    return [
        p("by_mode(1, 2, current='fast')", "mode", lambda: by_mode(1, 2, current="fast")),
        p("by_mode(1, 2, current=1)", "mode", lambda: by_mode(1, 2, current=1)),
        p("by_mode(1, 2, current=True)", "mode", lambda: by_mode(1, 2, current=True)),
        p("seeds(current='')", "mode", lambda: seeds(current="")),
        p("mode() with ACTBOOK_MODE='fulll'", "ACTBOOK_MODE", lambda: _mode_from("fulll")),
        p("mode() with ACTBOOK_MODE='0'", "ACTBOOK_MODE", lambda: _mode_from("0")),
        p("seeds(current='FULL')", "mode", lambda: seeds(current="FULL"), "accept",
          check=lambda s: None if s == (0, 1, 2, 3, 4) else f"returned {s}"),
        p("mode() with ACTBOOK_MODE=' quick '", "ACTBOOK_MODE", lambda: _mode_from(" quick "), "accept",
          check=lambda m: None if m == "quick" else f"returned {m!r}"),
    ]


# -- the results store -------------------------------------------------------------------------

#: The stored result and checkpoint the store probes damage: names that no message can hold by
#: chance (the temporary folders' paths included), so naming them means naming the file.
STORED = "ch9_cell"
CHECKPOINT = "ch9_encoder"


def _save(name: str = STORED, values: Any = None, **changes):
    from actlib import results

    kwargs = {"config": {"probe": True}, "seeds": [0], "wall_time_s": 1.0, "command": "probe", "origin": {}, **changes}
    return results.save_result(name, {"x": 1.0} if values is None else values, **kwargs)


def _saved_both() -> None:
    _save()
    _save("other", {"x": 2.0})


def _file(name: str = STORED) -> Path:
    from actlib import results

    return results.result_path(name)


def _manifest() -> Path:
    from actlib import results

    return results.data_dir() / MANIFEST


def _edit_manifest(edit: Callable[[dict], None]) -> None:
    document = json.loads(_manifest().read_text())
    edit(document)
    _manifest().write_text(json.dumps(document))


def _register(name: str = STORED) -> None:
    """Make the manifest entry of result ``name`` match the bytes its file holds now."""
    data = _file(name).read_bytes()

    def edit(document):
        document["files"][f"results/{name}.json"] = {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
    _edit_manifest(edit)


def _then(*steps: Callable[[], None]) -> Callable[[], None]:
    def prepare():
        for step in steps:
            step()
    return prepare


def _truncate():
    _file().write_bytes(_file().read_bytes()[:40])


def _edit_value():
    _file().write_text(_file().read_text().replace('"x": 1.0', '"x": 0.5'))


def _link_to_other():
    _file().unlink()
    _file().symlink_to(_file("other"))


def _link_results_folder():
    folder = _file().parent
    moved = folder.parent.parent / "elsewhere"
    shutil.move(folder, moved)
    folder.symlink_to(moved)


def _as_folder():
    _file().unlink()
    _file().mkdir()


def _write(path: Callable[[], Path], data: bytes) -> Callable[[], None]:
    return lambda: path().write_bytes(data)


def _set_entry(field: str, value: Any) -> Callable[[], None]:
    def edit(document):
        document["files"][f"results/{STORED}.json"][field] = value
    return lambda: _edit_manifest(edit)


def _move_entry(key: str) -> Callable[[], None]:
    def edit(document):
        document["files"][key] = document["files"].pop(f"results/{STORED}.json")
    return lambda: _edit_manifest(edit)


def _link_manifest():
    real = _manifest().parent / "manifest-copy.json"
    _manifest().rename(real)
    _manifest().symlink_to(real)


def _checkpoint():
    from actlib import results

    results.save_checkpoint(CHECKPOINT, {"w": np.zeros(3, np.float32)}, config={}, command="probe", origin={})


def _load_checkpoint(like):
    from actlib import results

    return results.load_checkpoint(CHECKPOINT, like)


def _store_probes() -> list[Probe]:
    from actlib import results

    def load(name=STORED):
        return lambda: results.load_result(name)

    def p(name, argument, call, prepare=_save, reports=False):
        return Probe(name, argument, call, "store", "store", prepare=prepare, reports=reports)

    verify = results.verify_manifest
    checkpoint_leaf = {"w": np.zeros(3, np.float32)}
    return [
        p("load_result after the result is truncated", STORED, load(), _then(_save, _truncate)),
        p("verify_manifest after the result is truncated", STORED, verify, _then(_save, _truncate), reports=True),
        p("load_result after a value is edited", STORED, load(), _then(_save, _edit_value)),
        p("load_result after the result is deleted", STORED, load(), _then(_save, lambda: _file().unlink())),
        p("verify_manifest after the result is deleted", STORED, verify, _then(_save, lambda: _file().unlink()),
          reports=True),
        p("load_result of a result linked to another", STORED, load(), _then(_saved_both, _link_to_other)),
        p("verify_manifest with a result linked to another", STORED, verify, _then(_saved_both, _link_to_other),
          reports=True),
        p("load_result through a linked results/ folder", "results", load(), _then(_save, _link_results_folder)),
        p("load_result of a registered JSON list", STORED, load(),
          _then(_save, _write(_file, b"[1, 2]\n"), _register)),
        p("load_result of another result's record, registered", STORED, load(),
          _then(_saved_both, lambda: _file().write_bytes(_file("other").read_bytes()), _register)),
        p("load_result of registered bytes that are not UTF-8", STORED, load(),
          _then(_save, _write(_file, b"\xff\xfe{}"), _register)),
        p("load_result of a registered record with NaN", STORED, load(),
          _then(_save, lambda: _file().write_text(_file().read_text().replace("1.0", "NaN")), _register)),
        p("load_result of a result replaced by a folder", STORED, load(), _then(_save, _as_folder)),
        p("load_result of an unregistered file", "extra", load("extra"),
          _then(_save, lambda: _file("extra").write_bytes(_file().read_bytes()))),
        p("verify_manifest with an unregistered file", "extra", verify,
          _then(_save, lambda: _file("extra").write_bytes(_file().read_bytes())), reports=True),
        p("verify_manifest with a temporary file left behind", f".{STORED}.json.x.tmp", verify,
          _then(_save, lambda: (_file().parent / f".{STORED}.json.x.tmp").write_bytes(b"half")), reports=True),
        p("load_result after the manifest is deleted", "manifest", load(), _then(_save, lambda: _manifest().unlink())),
        p("verify_manifest after the manifest is deleted", "manifest", verify,
          _then(_save, lambda: _manifest().unlink()), reports=True),
        p("load_result with a manifest of garbage bytes", "manifest", load(), _then(_save, _write(_manifest, b"\x00{{"))),
        p("load_result with a manifest that is a JSON list", "manifest", load(), _then(_save, _write(_manifest, b"[]"))),
        p("load_result with manifest format 2", "manifest", load(),
          _then(_save, lambda: _edit_manifest(lambda d: d.update(format=2)))),
        p("load_result with another sha256 in the manifest", STORED, load(), _then(_save, _set_entry("sha256", "0" * 64))),
        p("load_result with the manifest size as text", "manifest", load(), _then(_save, _set_entry("size", "12"))),
        p("load_result with a manifest entry '../x'", "manifest", load(), _then(_save, _move_entry("../x"))),
        p("load_result through a linked manifest", "manifest", load(), _then(_save, _link_manifest)),
        p("load_result(5)", "name", lambda: results.load_result(5)),
        p("save_result over a record with values {'x': nan}", "values", lambda: _save(values={"x": NAN})),
        p("save_result over a record with values {'x': object()}", "values", lambda: _save(values={"x": object()})),
        p("save_result with a manifest of garbage bytes", "manifest", lambda: _save("new"),
          _then(_save, _write(_manifest, b"\x00{{"))),
        p("clean_stale_temporaries with a manifest of garbage bytes", "manifest", results.clean_stale_temporaries,
          _then(_save, _write(_manifest, b"\x00{{"), _write(lambda: _file().parent / f".{STORED}.json.x.tmp", b"half"))),
        p("save_result('../escape', ...)", "name", lambda: _save("../escape")),
        p("save_result('new', ..., seeds=[1.5])", "seeds", lambda: _save("new", seeds=[1.5])),
        p("save_result('new', ..., seeds=[True])", "seeds", lambda: _save("new", seeds=[True])),
        p("save_result('new', ..., seeds=['a'])", "seeds", lambda: _save("new", seeds=["a"])),
        p("save_result('new', ..., wall_time_s=-1)", "wall_time_s", lambda: _save("new", wall_time_s=-1.0)),
        p("save_result('new', ..., wall_time_s='1')", "wall_time_s", lambda: _save("new", wall_time_s="1")),
        p("save_result('new', ..., wall_time_s=nan)", "wall_time_s", lambda: _save("new", wall_time_s=NAN)),
        p("save_result('new', ..., command=5)", "command", lambda: _save("new", command=5)),
        p("save_result('new', ..., config='abc')", "config", lambda: _save("new", config="abc")),
        p("save_result('new', values=[1, 2])", "values", lambda: _save("new", values=[1, 2])),
        p("load_checkpoint after the checkpoint is truncated", CHECKPOINT, lambda: _load_checkpoint(checkpoint_leaf),
          _then(_checkpoint, lambda: results.checkpoint_path(CHECKPOINT).write_bytes(b"PK\x03\x04"))),
        p("load_checkpoint into a model of another shape", "like",
          lambda: _load_checkpoint({"w": np.zeros(4, np.float32)}), _checkpoint),
        p("save_checkpoint over a checkpoint with a NaN leaf", "params",
          lambda: results.save_checkpoint(CHECKPOINT, {"w": np.full(3, NAN)}, config={}, command="probe", origin={}),
          _checkpoint),
    ]


# -- the catalogue and the command -------------------------------------------------------------

#: The classes of probes, in the order they are run and printed.
CLASSES: dict[str, Callable[[], list[Probe]]] = {
    "envs": _env_probes,
    "collect": _collect_probes,
    "configs": _config_probes,
    "fit": _fit_probes,
    "metrics": _metric_probes,
    "data": _data_probes,
    "modes": _mode_probes,
    "store": _store_probes,
}


def catalogue(classes: list[str] | None = None) -> list[Probe]:
    """The probes of ``classes`` (default: every class), in catalogue order."""
    unknown = sorted(set(classes or ()) - set(CLASSES))
    if unknown:
        raise ValueError(f"unknown probe class(es) {unknown}; known: {', '.join(CLASSES)}")
    return [probe for name, build in CLASSES.items() if not classes or name in classes for probe in build()]


def counts(found: list[Result]) -> str:
    """``"tried N: clear a, unclear b, silent c, lost d, refused-valid e, ok f"``."""
    tally = {outcome: sum(r.outcome == outcome for r in found) for outcome in OUTCOMES}
    return f"tried {len(found)}: " + ", ".join(f"{outcome} {tally[outcome]}" for outcome in OUTCOMES)


def report(found: list[Result], show: tuple[str, ...]) -> str:
    """One table per class (its counts, then its probes whose outcome is in ``show``), and the total line."""
    lines = []
    for group in dict.fromkeys(r.probe.group for r in found):
        rows = [r for r in found if r.probe.group == group]
        lines.append(f"{group}: {counts(rows)}")
        listed = [r for r in rows if r.outcome in show]
        width = max((len(r.probe.name) for r in listed), default=0)
        lines += [f"  {r.outcome:<13} {r.probe.name:<{width}}  [{r.probe.argument}] {r.detail}".rstrip() for r in listed]
        lines.append("")
    lines.append(counts(found))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--class", dest="classes", action="append", choices=list(CLASSES),
                        help="run only this class of probes (repeatable)")
    parser.add_argument("--show", default=",".join(PROBLEMS),
                        help=f"comma-separated outcomes to list probe by probe, or 'all' (default: "
                             f"{','.join(PROBLEMS)}; outcomes: {', '.join(OUTCOMES)})")
    parser.add_argument("--strict", action="store_true", help="exit 1 if any probe is unclear, silent, lost or "
                                                              "refused-valid")
    args = parser.parse_args(argv)
    show = OUTCOMES if args.show == "all" else tuple(s.strip() for s in args.show.split(",") if s.strip())
    bad = sorted(set(show) - set(OUTCOMES))
    if bad:
        parser.error(f"--show: unknown outcome(s) {bad}; choose from {', '.join(OUTCOMES)} or 'all'")
    found = [run_probe(probe) for probe in catalogue(args.classes)]
    print(report(found, show))
    return 1 if args.strict and any(r.outcome in PROBLEMS for r in found) else 0


if __name__ == "__main__":
    sys.exit(main())
