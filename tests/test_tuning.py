"""Random search of Chapter 3's factorization runs (actlib.experiments.tuning): spaces, journal,
determinism, resuming, validation data, records.

The studies here are tiny (Markov on Grid2D, 512 transitions, 20 steps): their cost is mostly
compiling each trial's training step.
"""

from __future__ import annotations

import dataclasses
import fcntl
import importlib
import json
import shutil

import numpy as np
import optuna
import pytest

from actlib.experiments import tuning
from actlib.experiments.factorization import METHODS, FactorizationCell, make_cell

TINY = {"steps": 20, "n_train": 512, "n_eval": 256}
METHOD, DOMAIN = "markov", "grid2d"
CONFIGS = {"acf": "ACFConfig", "gcl": "GCLConfig", "markov": "MarkovConfig", "dms": "DMSConfig", "vae": "VAEConfig"}


def _config_class(method):
    return getattr(importlib.import_module(f"actlib.methods.{method}"), CONFIGS[method])


def _trials(directory):
    study = optuna.load_study(study_name=tuning.study_name(METHOD, DOMAIN),
                              storage=tuning._storage(tuning.journal_path(METHOD, DOMAIN, directory=directory)))
    return study.get_trials()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A finished 3-trial study, run in one sitting."""
    directory = tmp_path_factory.mktemp("reference")
    tuning.run_study(METHOD, DOMAIN, 3, directory=directory, progress=False, **TINY)
    return directory


def test_spaces_cover_every_method_and_name_only_real_fields():
    assert set(tuning.SEARCH_SPACES) == set(METHODS)
    cell_fields = {f.name for f in dataclasses.fields(FactorizationCell)}
    assert set(tuning.CELL_FIELDS) <= cell_fields
    for method, space in tuning.SEARCH_SPACES.items():
        fields = {f.name for f in dataclasses.fields(_config_class(method))}
        config_names = set(space) - set(tuning.CELL_FIELDS)
        assert config_names <= fields - {"n_factors", "n_actions"}, (method, config_names - fields)
        assert set(tuning.CELL_FIELDS) <= set(space), method  # every method tunes the optimiser and batch


@pytest.mark.parametrize("method", sorted(METHODS))
def test_sampled_configs_build_the_methods_config(method):
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1), direction="maximize")
    for _ in range(5):
        trial = study.ask()
        space = tuning.SEARCH_SPACES[method]
        overrides = tuning.config_from_params(method, {n: d.suggest(trial, n) for n, d in space.items()})
        config = _config_class(method)(n_factors=2, n_actions=5, **overrides["method_config"])
        cell = make_cell(DOMAIN, method, mode="quick", **overrides)
        assert cell.learning_rate == overrides["learning_rate"] and cell.batch_size == overrides["batch_size"]
        assert 1e-4 <= cell.learning_rate <= 3e-3
        assert isinstance(config.encoder_hidden, tuple) and all(isinstance(w, int) for w in config.encoder_hidden)
        study.tell(trial, 0.0)


def test_every_method_draws_the_same_shared_dimensions_in_a_slot():
    shared = list(tuning._COMMON)
    for slot in range(3):
        draws = set()
        for method, space in tuning.SEARCH_SPACES.items():
            assert list(space)[:len(shared)] == shared, method
            trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=tuning.slot_seed(0, slot))).ask()
            draws.add(tuple(space[name].suggest(trial, name) for name in shared))
        assert len(draws) == 1


def test_config_from_params_rejects_unknown_names():
    with pytest.raises(KeyError, match="not_a_field"):
        tuning.config_from_params("acf", {"not_a_field": 1.0})


def test_validation_data_differ_from_the_reported_evaluation_data():
    from actlib.envs import collect

    spec = tuning.study_spec(METHOD, DOMAIN, **TINY)
    cell = make_cell(DOMAIN, METHOD, mode="quick")
    assert spec.data_seed == cell.data_seed
    assert spec.validation_seed not in (cell.data_seed, cell.data_seed + 1)  # train, reported evaluation
    data = tuning.StudyData(spec)
    evaluation = collect(DOMAIN, spec.n_eval, seed=cell.data_seed + 1)
    train = collect(DOMAIN, spec.n_eval, seed=cell.data_seed)
    assert data.validation.obs.shape == evaluation.obs.shape
    assert not np.array_equal(data.validation.obs, evaluation.obs)
    assert not np.array_equal(data.validation.state, evaluation.state)
    assert not np.array_equal(data.validation.obs, train.obs)


def test_a_trial_trains_and_scores_as_its_cell(reference):
    """A complete trial's training is train_cell's (fit) on its cell; its value is that model's
    validation score."""
    from actlib.experiments.factorization import train_cell

    trial = next(t for t in _trials(reference) if t.state == optuna.trial.TrialState.COMPLETE)
    spec = tuning.study_spec(METHOD, DOMAIN, **TINY)
    cell = tuning._trial_cell(spec, tuning.config_from_params(METHOD, trial.params))
    assert cell.config_hash == trial.user_attrs["config"]["config_hash"]
    trained = train_cell(cell, progress=False)
    np.testing.assert_allclose(trained.losses[0].mean(), trial.user_attrs["final_loss"], rtol=1e-4)
    data = tuning.StudyData(spec)
    assert data.score(trained.encode(0, data.validation.obs))["value"] == pytest.approx(trial.value, abs=1e-3)


def test_configs_are_the_seeded_random_samplers(reference):
    """Trial k's configuration is what RandomSampler(slot_seed(0, k)) draws: fixed by the seed."""
    for slot, trial in enumerate(_trials(reference)):
        study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=tuning.slot_seed(0, slot)))
        draw = study.ask()
        assert {n: d.suggest(draw, n) for n, d in tuning.SEARCH_SPACES[METHOD].items()} == trial.params


def test_study_records_every_trial(reference):
    trials = _trials(reference)
    spec = tuning.study_spec(METHOD, DOMAIN, **TINY)
    assert len(trials) == 3
    for trial in trials:
        assert trial.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
        attrs = trial.user_attrs
        assert set(trial.params) == set(tuning.SEARCH_SPACES[METHOD])
        assert attrs["config"]["seeds"] == [tuning.TUNING_SEED] and attrs["config"]["steps"] == spec.steps
        assert attrs["config"]["method_config"]["lambda_inv"] == trial.params["lambda_inv"]
        # CPU time may exceed wall time when XLA uses several threads: both are only positive.
        assert np.isfinite(attrs["final_loss"]) and attrs["wall_s"] > 0 and attrs["cpu_s"] > 0
        assert attrs["diverged"] is False
        assert set(trial.intermediate_values) <= set(spec.report_steps)
        if trial.state == optuna.trial.TrialState.COMPLETE:
            assert attrs["steps"] == spec.steps
            assert sorted(trial.intermediate_values) == list(spec.report_steps)
            assert trial.value == attrs["validation"]["diag"] and 0 <= trial.value <= 1
        else:  # pruned at a report step, before the end
            assert attrs["steps"] == max(trial.intermediate_values) < spec.steps


def test_summary_and_best_config(reference):
    table = tuning.summary(METHOD, DOMAIN, directory=reference)
    json.dumps(table, allow_nan=False)
    assert sum(table["counts"].values()) == len(table["trials"]) == 3
    assert table["spec"]["validation_seed"] == table["spec"]["data_seed"] + 2
    assert table["spec"]["steps"] == TINY["steps"] and set(table["spec"]["space"]) == set(tuning.SEARCH_SPACES[METHOD])
    complete = [row for row in table["trials"] if row["state"] == "COMPLETE"]
    assert complete  # the first trial is always promoted
    best = max(complete, key=lambda row: row["value"])
    assert table["best_validation"]["number"] == best["number"]
    lowest = min(complete, key=lambda row: row["final_loss"])
    assert table["best_training_loss"]["number"] == lowest["number"]
    speed = table["throughput"]
    assert speed["finished"] == 3 and speed["trials_per_hour"] > 0
    assert speed["steps_share"] == pytest.approx(sum(r["steps"] for r in table["trials"]) / (3 * TINY["steps"]))
    chosen = tuning.best_config(METHOD, DOMAIN, directory=reference)
    assert chosen == tuning.config_from_params(METHOD, best["params"]) == table["best_validation"]["config"]
    cell = make_cell(DOMAIN, METHOD, mode="full", **chosen)
    assert cell.learning_rate == best["params"]["learning_rate"] and cell.steps == 20_000


def test_cli_prints_the_summary(reference, capsys):
    assert tuning.main(["--method", METHOD, "--domain", DOMAIN, "--summary", "--directory", str(reference)]) == 0
    assert json.loads(capsys.readouterr().out)["study"] == tuning.study_name(METHOD, DOMAIN)


def test_resume_after_a_kill_gives_the_uninterrupted_search(reference, tmp_path):
    """The reference journal cut inside its last trial, mid-line (a process killed while
    appending), resumes to the same search: that trial is marked failed and run again."""
    lines = tuning.journal_path(METHOD, DOMAIN, directory=reference).read_bytes().splitlines(keepends=True)
    last_created = max(i for i, line in enumerate(lines) if json.loads(line)["op_code"] == 4)  # CREATE_TRIAL
    path = tuning.journal_path(METHOD, DOMAIN, directory=tmp_path)
    path.write_bytes(b"".join(lines[:last_created + 3]) + lines[last_created + 3][:25])
    assert [t.state.name for t in _trials(tmp_path)][-1] == "RUNNING"
    with pytest.warns(RuntimeWarning, match="unfinished last journal line"):
        tuning.run_study(METHOD, DOMAIN, 3, directory=tmp_path, progress=False, **TINY)
    resumed, uninterrupted = _trials(tmp_path), _trials(reference)
    assert [t.state.name for t in resumed] == [t.state.name for t in uninterrupted[:2]] + ["FAIL", uninterrupted[2].state.name]
    finished = resumed[:2] + resumed[3:]
    assert [t.params for t in finished] == [t.params for t in uninterrupted]
    assert [t.value for t in finished] == pytest.approx([t.value for t in uninterrupted], abs=1e-6)
    assert [t.user_attrs["steps"] for t in finished] == [t.user_attrs["steps"] for t in uninterrupted]
    journal = path.read_bytes()
    tuning.run_study(METHOD, DOMAIN, 3, directory=tmp_path, progress=False, **TINY)  # nothing missing
    assert path.read_bytes() == journal
    tuning.run_study(METHOD, DOMAIN, 2, directory=tmp_path, progress=False, **TINY)  # fewer wanted: no-op
    assert path.read_bytes() == journal


def test_unfinished_or_corrupt_last_line_is_dropped_as_optuna_ignores_it(reference, tmp_path):
    source = tuning.journal_path(METHOD, DOMAIN, directory=reference)
    original = source.read_bytes()
    path = tmp_path / source.name
    for tail in (b'{"op_code": 4, "tri', b"not json\n"):
        path.write_bytes(original + tail)
        assert len(_trials(tmp_path)) == 3  # Optuna's reader skips the line
        with pytest.warns(RuntimeWarning, match="unfinished last journal line"):
            tuning._drop_unfinished_last_line(path)
        assert path.read_bytes() == original
    tuning._drop_unfinished_last_line(path)  # a sound journal is left alone
    assert path.read_bytes() == original


def test_corrupt_line_inside_the_journal_raises(reference, tmp_path):
    lines = tuning.journal_path(METHOD, DOMAIN, directory=reference).read_bytes().splitlines(keepends=True)
    path = tuning.journal_path(METHOD, DOMAIN, directory=tmp_path)
    path.write_bytes(b"".join(lines[:3] + [b"{broken\n"] + lines[3:]))
    with pytest.raises(ValueError, match=r"journal line 4 of \d+ is not JSON"):
        tuning.run_study(METHOD, DOMAIN, 4, directory=tmp_path, progress=False, **TINY)


def test_a_journal_of_another_budget_is_refused(reference, tmp_path):
    shutil.copytree(reference, tmp_path, dirs_exist_ok=True)
    with pytest.raises(ValueError, match="another budget"):
        tuning.run_study(METHOD, DOMAIN, 4, directory=tmp_path, progress=False, **{**TINY, "steps": 30})
    with pytest.raises(ValueError, match="another budget"):
        tuning.run_study(METHOD, DOMAIN, 4, directory=tmp_path, seed=1, progress=False, **TINY)


def test_a_second_process_on_the_same_study_is_refused(tmp_path):
    path = tuning.journal_path(METHOD, DOMAIN, directory=tmp_path)
    with tuning._exclusive(path), path.open("ab") as other:
        with pytest.raises(BlockingIOError):
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RuntimeError, match="another process"):
            tuning.run_study(METHOD, DOMAIN, 1, directory=tmp_path, progress=False, **TINY)


@pytest.mark.parametrize(("kwargs", "error", "name"), [
    ({"method": "pca"}, KeyError, "pca"),
    ({"domain": "atari"}, KeyError, "atari"),
    ({"trials": 0}, ValueError, "trials"),
    ({"trials": 2.5}, ValueError, "trials"),
    ({"steps": 0}, ValueError, "steps"),
    ({"seed": -1}, ValueError, "seed"),
    ({"mode": "slow"}, ValueError, "slow"),
])
def test_bad_arguments_raise_naming_them(kwargs, error, name, tmp_path):
    arguments = {"method": METHOD, "domain": DOMAIN, "trials": 1, **kwargs}
    with pytest.raises(error, match=name):
        tuning.run_study(arguments.pop("method"), arguments.pop("domain"), arguments.pop("trials"),
                         directory=tmp_path, progress=False, **arguments)
    assert not any(tmp_path.iterdir())  # refused before a journal is made


def test_missing_journal_names_the_command(tmp_path):
    with pytest.raises(FileNotFoundError, match="python -m actlib.experiments.tuning"):
        tuning.best_config(METHOD, DOMAIN, directory=tmp_path)


def test_slot_seeds_are_distinct():
    seeds = [tuning.slot_seed(seed, slot) for seed in range(4) for slot in range(64)]
    assert len(set(seeds)) == len(seeds)


def test_methods_advance_in_turn_never_more_than_a_step_apart(monkeypatch):
    calls = []
    monkeypatch.setattr(tuning, "run_study", lambda method, domain, trials, **kw: calls.append((method, trials)))
    tuning.run_in_turn(["acf", "markov"], DOMAIN, 5, step=2, mode="quick")
    assert calls == [("acf", 2), ("markov", 2), ("acf", 4), ("markov", 4), ("acf", 5), ("markov", 5)]


@pytest.mark.parametrize("methods, kwargs, error, name", [
    ([], {}, ValueError, "methods"),
    (["acf", "acf"], {}, ValueError, "twice"),
    (["acf", "atari"], {}, KeyError, "atari"),
    (["acf"], {"step": 0}, ValueError, "step"),
    (["acf"], {"trials": 0}, ValueError, "trials"),
])
def test_in_turn_bad_arguments_raise_naming_them(methods, kwargs, error, name, monkeypatch):
    monkeypatch.setattr(tuning, "run_study", lambda *a, **kw: pytest.fail("ran before checking"))
    arguments = {"trials": 4, **kwargs}
    with pytest.raises(error, match=name):
        tuning.run_in_turn(methods, DOMAIN, arguments.pop("trials"), **arguments)


def test_tuned_cell_trains_the_pick_of_a_finished_search_with_the_reported_seeds(reference, monkeypatch):
    monkeypatch.setattr(tuning, "TRIALS", 4)
    assert tuning.finished_trials(METHOD, DOMAIN, directory=reference) == 3
    assert tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference) is None  # the search is not over
    monkeypatch.setattr(tuning, "TRIALS", 3)
    cell = tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference)
    chosen = tuning.best_config(METHOD, DOMAIN, directory=reference)
    assert cell.name == f"ch3_{DOMAIN}_{METHOD}_tuned" and cell.tuned == tuning.study_name(METHOD, DOMAIN)
    assert cell.seeds == (0, 1) and cell.learning_rate == chosen["learning_rate"]
    assert dict(cell.method_config) == chosen["method_config"]
    untuned = make_cell(DOMAIN, METHOD, mode="quick", **TINY, **chosen)
    assert (cell.steps, cell.n_train, cell.n_eval) == (TINY["steps"], TINY["n_train"], TINY["n_eval"])  # the search's budget
    assert cell.data_seed == untuned.data_seed
    assert cell.config_hash != untuned.config_hash and "tuned" not in untuned.as_config()
    assert tuning.finished_trials(METHOD, "taxi", directory=reference) == 0  # no journal


def test_tuned_cell_trains_the_defaults_only_when_they_beat_the_search_s_best(reference, monkeypatch):
    monkeypatch.setattr(tuning, "TRIALS", 3)
    search = tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference)
    best = tuning.summary(METHOD, DOMAIN, directory=reference)["best_validation"]["value"]
    below = tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference, defaults=best - 0.01)
    diverged = tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference, defaults=-np.inf)
    tie = tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference, defaults=best)
    assert below == search and diverged == search and tie == search  # the search's pick unless beaten
    above = tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference, defaults=best + 0.01)
    defaults = make_cell(DOMAIN, METHOD, mode="quick", **TINY)
    assert above.name == search.name and above.tuned == search.tuned and above.seeds == (0, 1)
    assert above.learning_rate == defaults.learning_rate and above.batch_size == defaults.batch_size
    assert dict(above.method_config) == dict(defaults.method_config)
    assert (above.steps, above.n_train, above.n_eval) == (search.steps, search.n_train, search.n_eval)
    assert above.config_hash != search.config_hash


def test_stored_defaults_score_reads_the_defaults_trial_s_validation_score():
    from actlib.results import load_result

    trial = tuning.DefaultsTrial("acf", "dbn_diagonal", generator="reference")
    stored = load_result(trial.result_name("full"))["values"]["validation"]["value"]
    assert tuning.stored_defaults_score("acf", "dbn_diagonal", generator="reference") == stored
    assert tuning.stored_defaults_score("acf", "dbn_diagonal", generator="current") is None  # never run


@pytest.mark.parametrize("method, source", [("acf", "defaults"), ("markov", "search")])
def test_chapter_3_s_pick_is_the_better_of_the_search_and_the_defaults_trial(method, source, monkeypatch):
    # committed Taxi journals and defaults trials: ACF's defaults (validation diag 0.528) beat its
    # 16 random trials' best (0.463); Markov's search beats its defaults
    monkeypatch.setattr(tuning, "TRIALS", 16)
    best = tuning.summary(method, "taxi")["best_validation"]["value"]
    defaults = tuning.stored_defaults_score(method, "taxi")
    picked = tuning.picked_source(method, "taxi")
    assert picked == (source, max(best, defaults))
    pick, search = tuning.picked_cell(method, "taxi", (0, 1)), tuning.tuned_cell(method, "taxi", (0, 1))
    untuned = make_cell("taxi", method, mode="quick")
    assert pick.name == search.name == f"ch3_taxi_{method}_tuned" and pick.seeds == (0, 1)
    assert (pick == search) == (source == "search")
    assert (dict(pick.method_config) == dict(untuned.method_config)
            and pick.learning_rate == untuned.learning_rate) == (source == "defaults")


def test_a_pick_waits_for_its_defaults_trial(monkeypatch):
    monkeypatch.setattr(tuning, "TRIALS", 16)
    monkeypatch.setattr(tuning, "stored_defaults_score", lambda *args, **kwargs: None)
    assert tuning.tuned_cell("acf", "taxi", (0,)) is not None  # the search has finished...
    assert tuning.picked_cell("acf", "taxi", (0,)) is None  # ...but its defaults have not been scored
    assert tuning.picked_source("acf", "taxi") is None


def test_a_learning_curve_retrains_the_pick_and_scores_validation(reference, monkeypatch):
    """The curve's last checkpoint at the search's budget is the pick's own validation score."""
    from actlib.experiments import learning_curves

    monkeypatch.setattr(tuning, "TRIALS", 3)
    study = optuna.load_study(study_name=tuning.study_name(METHOD, DOMAIN),
                              storage=tuning._storage(tuning.journal_path(METHOD, DOMAIN, directory=reference)))
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = max(complete, key=lambda t: t.value)
    values = learning_curves.run_curve(DOMAIN, METHOD, steps=(10, TINY["steps"]), directory=reference)
    assert values["steps"] == [10, TINY["steps"]]
    assert values["validation"][-1]["value"] == pytest.approx(best.value, abs=1e-3)
    assert values["final_loss"][-1] == pytest.approx(best.user_attrs["final_loss"], rel=1e-4)
    assert learning_curves.plateau_step(values, tolerance=1.0) == 10
    assert learning_curves.plateau_step({"steps": [1, 2, 3], "validation": [{"diag": d} for d in (0.1, 0.5, 0.51)]}) == 2
    assert learning_curves.plateau_step({}) is None
    with pytest.raises(ValueError, match="steps must be positive"):
        learning_curves.run_curve(DOMAIN, METHOD, steps=(0, 5), directory=reference)
    monkeypatch.setattr(tuning, "TRIALS", 99)
    with pytest.raises(LookupError, match="has not finished"):
        learning_curves.run_curve(DOMAIN, METHOD, directory=reference)


def test_plateau_cell_trains_the_pick_to_its_stored_curves_plateau(reference, monkeypatch, tmp_path):
    """A curve that plateaus past the search's budget gives the tuned cell at the plateau's steps;
    one that plateaus within it, or no stored curve, gives None."""
    from actlib.experiments import learning_curves
    from actlib.results import save_result

    monkeypatch.setattr(tuning, "TRIALS", 3)
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path))
    monkeypatch.setattr(learning_curves, "CURVE_STEPS", (10, 40, 80))
    assert learning_curves.plateau_cell(DOMAIN, METHOD, (0, 1), directory=reference) is None  # no curve stored
    one_seed = learning_curves.curve_cell(DOMAIN, METHOD, (10, 40, 80), directory=reference)

    def store(diags):
        values = {"steps": [10, 40, 80], "validation": [{"diag": d} for d in diags]}
        save_result(learning_curves.result_name(DOMAIN, METHOD), values,
                    config=learning_curves._config(one_seed, (10, 40, 80)), seeds=(tuning.TUNING_SEED,),
                    wall_time_s=1.0, command="test")

    store((0.2, 0.6, 0.61))  # plateau at 40 steps, past the search's 20
    cell = learning_curves.plateau_cell(DOMAIN, METHOD, (0, 1), directory=reference)
    tuned = tuning.tuned_cell(METHOD, DOMAIN, (0, 1), directory=reference)
    assert cell.name == f"ch3_{DOMAIN}_{METHOD}_tuned_plateau" and cell.budget == "plateau"
    assert cell.steps == 40 and cell.seeds == (0, 1)
    assert dataclasses.replace(cell, steps=tuned.steps, budget="") == tuned  # only the budget differs
    assert cell.config_hash != tuned.config_hash and "budget" not in tuned.as_config()
    store((0.6, 0.6, 0.61))  # plateau at 10 steps: the search's budget is already past it
    assert learning_curves.plateau_cell(DOMAIN, METHOD, (0, 1), directory=reference) is None
    with pytest.raises(ValueError, match="budget"):
        make_cell(DOMAIN, METHOD, mode="quick", budget="plateau")  # an untuned cell has no curve


def test_toy_domain_curves_follow_the_reference_generators_search(monkeypatch, tmp_path):
    """On a toy DBN domain the curve retrains the pick of the reference generator's search (its last
    checkpoint is that trial's validation score), is a Chapter 4 result, and its plateau cell (and the
    Nash cell pretrained for it) are named for the budget and the generator."""
    from actlib.experiments import learning_curves, nash
    from actlib.results import save_result

    domain, tiny = "dbn_diagonal", {"steps": 20, "n_train": 256, "n_eval": 128}
    directory = tmp_path / "tuning"
    tuning.run_study(METHOD, domain, 2, directory=directory, progress=False, generator="reference", **tiny)
    monkeypatch.setattr(tuning, "TRIALS", 2)
    assert learning_curves.curve_generator(domain) == nash.TABLE_4_1_GENERATOR == "reference"
    assert learning_curves.curve_generator("taxi") == "current"
    assert learning_curves.result_name(domain, METHOD) == f"ch4_curve_{domain}_{METHOD}"
    study = optuna.load_study(study_name=tuning.study_name(METHOD, domain, generator="reference"),
                              storage=tuning._storage(tuning.journal_path(METHOD, domain, directory=directory,
                                                                          generator="reference")))
    best = max((t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE), key=lambda t: t.value)
    values = learning_curves.run_curve(domain, METHOD, steps=(10, tiny["steps"]), directory=directory)
    assert values["validation"][-1]["value"] == pytest.approx(best.value, abs=1e-3)

    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(learning_curves, "CURVE_STEPS", (10, 40))
    one_seed = learning_curves.curve_cell(domain, METHOD, (10, 40), directory=directory)
    save_result(learning_curves.result_name(domain, METHOD), {"steps": [10, 40], "validation": [{"diag": 0.1}, {"diag": 0.5}]},
                config=learning_curves._config(one_seed, (10, 40)), seeds=(tuning.TUNING_SEED,),
                wall_time_s=1.0, command="test")
    cell = learning_curves.plateau_cell(domain, METHOD, (0, 1), directory=directory)
    assert cell.name == f"ch4_{domain}_{METHOD}_tuned_plateau_reference" and cell.steps == 40
    tuned = nash.make_nash_cell(domain, mode="quick", generator="reference", tuned="ch4_x")
    assert tuned.name == f"ch4_{domain}_nash_tuned_reference"
    longer = dataclasses.replace(tuned, pretrain=dataclasses.replace(tuned.pretrain, tuned="ch4_x", budget="plateau"))
    assert longer.name == f"ch4_{domain}_nash_tuned_plateau_reference"
    with pytest.raises(KeyError, match="domain"):
        nash.plateau_table_cell("grid2d")
    with pytest.raises(ValueError, match="method"):
        nash.plateau_table_cell(domain, "ppo")


def test_a_study_on_the_reference_generator_is_its_own_and_trains_on_its_data(tmp_path):
    # Chapter 4's Tables 4.1-4.2 use the reference generator of the toy domains: its search is a
    # study of its own (name, journal, record), its data are the reference generator's, and its
    # pick is trained on that generator; the current generator's studies keep their names and records.
    domain, tiny = "dbn_diagonal", {"steps": 20, "n_train": 256, "n_eval": 128}
    path = tuning.run_study("markov", domain, 1, directory=tmp_path, progress=False, generator="reference", **tiny)
    assert path.name == "ch4_dbn_diagonal_markov_reference_quick.jsonl"
    assert not tuning.journal_path("markov", domain, directory=tmp_path).exists()
    spec = tuning.study_spec("markov", domain, generator="reference", **tiny)
    assert spec.attrs()["generator"] == "reference"
    assert "generator" not in tuning.study_spec("markov", domain, **tiny).attrs()
    reference_data = tuning.StudyData(spec)
    current_data = tuning.StudyData(tuning.study_spec("markov", domain, **tiny))
    assert not np.allclose(reference_data.train.obs, current_data.train.obs)
    from actlib.envs.collect import collect_domain

    expected = collect_domain(domain, tiny["n_train"], seed=spec.data_seed, generator="reference")
    np.testing.assert_array_equal(reference_data.train.obs, expected.obs)
    assert tuning.finished_trials("markov", domain, directory=tmp_path, generator="reference") == 1
    assert tuning.summary("markov", domain, directory=tmp_path, generator="reference")["study"] == path.stem
    with pytest.raises(ValueError, match="toy DBN domains only"):
        tuning.study_spec("markov", "grid2d", generator="reference")


def test_the_defaults_trial_trains_the_untuned_settings_at_the_search_budget(monkeypatch):
    run = tuning.DefaultsTrial("markov", "dbn_diagonal", generator="reference")
    assert run.name == "ch4_dbn_diagonal_markov_reference_quick_defaults" and run.seeds == (tuning.TUNING_SEED,)
    spec = run.spec
    cell = tuning._trial_cell(spec, {})
    untuned = make_cell("dbn_diagonal", "markov", mode="quick", generator="reference")
    assert (cell.learning_rate, cell.batch_size, cell.method_config) == (
        untuned.learning_rate, untuned.batch_size, untuned.method_config)
    assert (cell.steps, cell.n_train, cell.seeds) == (spec.steps, spec.n_train, (tuning.TUNING_SEED,))
    assert run.as_config()["spec"] == spec.attrs()
    assert run.config_hash != tuning.DefaultsTrial("markov", "dbn_diagonal").config_hash  # the generator counts
    tiny = tuning.study_spec("markov", "dbn_diagonal", generator="reference", steps=20, n_train=256, n_eval=128)
    monkeypatch.setattr(tuning.DefaultsTrial, "spec", property(lambda self: tiny))
    values = run.execute(progress=False)
    assert values["diverged"] is False and 0.0 <= values["validation"]["value"] <= 1.0
    json.dumps(values)
