"""Experiment cells and the resumable reproduce CLI, on tiny budgets."""

import json

import jax
import numpy as np
import pytest

from actlib import reproduce
from actlib.experiments import chapter3, factorization, nash


def _only(monkeypatch, *cells, module=chapter3):
    """Make ``module``'s chapter plan list ``cells`` alone."""
    import dataclasses

    monkeypatch.setattr(module, "PLAN", dataclasses.replace(module.PLAN, runs=lambda mode, domains, methods: list(cells)))


def _tiny(**overrides):
    settings = dict(mode="quick", n_train=400, n_eval=300, steps=20, batch_size=32)
    settings.update(overrides)
    return factorization.make_cell("grid2d", "acf", **settings)


def test_cell_budgets_follow_the_mode():
    quick = factorization.make_cell("taxi", "acf", mode="quick")
    full = factorization.make_cell("taxi", "acf", mode="full")
    assert quick.seeds == (0,) and full.seeds == (0, 1, 2, 3, 4)
    assert full.steps > quick.steps and full.n_train > quick.n_train
    assert quick.config_hash != full.config_hash
    assert _tiny().config_hash == _tiny().config_hash
    with pytest.raises(KeyError, match="unknown domain"):
        factorization.make_cell("mars", "acf")
    with pytest.raises(KeyError, match="unknown method"):
        factorization.make_cell("grid2d", "magic")


def test_run_cell_scores_every_seed():
    values = factorization.run_cell(_tiny(seeds=(0, 1)), progress=False)
    assert [row["seed"] for row in values["per_seed"]] == [0, 1]
    for row in values["per_seed"]:
        assert len(row["r2"]) == 2 and all(0.0 <= v <= 1.0 for r in row["r2"] for v in r)
        assert 0.0 <= row["diag"] <= 1.0 and sorted(row["perm"]) == [0, 1]
    mean, half = values["summary"]["diag"]
    assert mean == pytest.approx(sum(r["diag"] for r in values["per_seed"]) / 2)
    assert half is not None and half >= 0
    on_cpu = jax.default_backend() == "cpu"
    assert values["execution"] == {"loop": "scan", "seed_batching": "sequential" if on_cpu else "vmap"}
    json.dumps(values)  # JSON-ready


def test_reproduce_resumes_and_reruns_on_config_change(monkeypatch, tmp_path):
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path))
    calls = []
    cell = _tiny()
    _only(monkeypatch, cell)
    real_run = factorization.run_cell

    def counting_run(c, progress=True, resume=False):
        calls.append((c.config_hash, resume))
        return real_run(c, progress=False, resume=resume)

    monkeypatch.setattr(factorization, "run_cell", counting_run)
    assert reproduce.run("ch3", mode="quick", progress=False) == ["ch3_grid2d_acf_quick"]
    assert reproduce.run("ch3", mode="quick", progress=False) == []          # up to date: skipped
    stored = json.loads((tmp_path / "results" / "ch3_grid2d_acf_quick.json").read_text())
    assert stored["config"]["config_hash"] == cell.config_hash and stored["seeds"] == [0]
    cell = _tiny(steps=21)                                                    # config changed
    _only(monkeypatch, cell)
    assert reproduce.run("ch3", mode="quick", progress=False) == ["ch3_grid2d_acf_quick"]
    assert [resume for _, resume in calls] == [False, False]  # only full-mode training is saved
    with pytest.raises(KeyError, match="unknown chapter"):
        reproduce.run("ch9", mode="quick")


def test_reproduce_runs_any_run_of_a_chapter_plan_and_all(monkeypatch, tmp_path):
    """reproduce knows runs only through the protocol (name, config hash, execute); "all" visits
    every chapter."""
    import dataclasses

    from actlib.experiments import camp
    from actlib.experiments.protocol import Run

    @dataclasses.dataclass(frozen=True)
    class FakeRun(Run):
        name: str = "ch5_fake"
        seeds: tuple = (0,)
        steps: int = 3

        def execute(self, *, progress=True, resume=False):
            return {"timing_s": {"total": 0.1}, "summary": {"success": [0.5, 0.1]}}

    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path))
    _only(monkeypatch, FakeRun(), module=camp)
    assert reproduce.run("ch5", mode="quick", progress=False) == ["ch5_fake_quick"]
    stored = json.loads((tmp_path / "results" / "ch5_fake_quick.json").read_text())
    assert stored["values"]["summary"]["success"] == [0.5, 0.1]
    assert stored["config"] == {"name": "ch5_fake", "seeds": [0], "steps": 3,
                                "config_hash": FakeRun().config_hash, "mode": "quick"}
    visited = []
    monkeypatch.setattr(reproduce, "_cells", lambda chapter, *args: visited.append(chapter) or [])
    assert reproduce.run("all", mode="quick", progress=False) == []
    assert visited == list(reproduce.CHAPTERS)


def _tiny_nash(**overrides):
    from actlib.experiments import nash

    settings = dict(mode="quick", variants=("nash_at", "ws_t"), n_signal=256, adapter_steps=10,
                    adapter_batch_size=64,
                    pretrain_overrides=dict(n_train=400, n_eval=300, steps=20, batch_size=32))
    settings.update(overrides)
    return nash.make_nash_cell("dbn_diagonal", **settings)


def test_toy_dbn_cells_belong_to_chapter_4_and_add_the_corrected_scores():
    cell = factorization.make_cell("dbn_diagonal", "gcl", mode="quick", n_train=400, n_eval=300, steps=20,
                                   batch_size=32)
    assert cell.name == "ch4_dbn_diagonal_gcl"
    values = factorization.run_cell(cell, progress=False)
    row = values["per_seed"][0]
    assert set(row["corrected"]) >= {"r2", "diag", "off_mean", "off_max"}
    # Eq. 4.32 never raises an entry: corrected <= raw wherever the baseline is >= 0.
    assert all(c <= r + 1e-12 for cr, rr in zip(row["corrected"]["r2"], row["r2"], strict=True) for c, r in zip(cr, rr, strict=True))
    assert len(values["baseline_r2"]) == 4 and set(values["summary_corrected"]) == {"diag", "off_mean", "off_max"}


def test_nash_cell_trains_every_variant_on_one_pretraining():
    from actlib.experiments import nash

    values = nash.run_nash_cell(_tiny_nash(), progress=False)
    assert set(values["variants"]) == {"nash_at", "ws_t"}
    for block in (values["acf"], *values["variants"].values()):
        row = block["per_seed"][0]
        assert row["seed"] == 0 and 0.0 <= row["corrected"]["diag"] <= 1.0
        assert block["summary"]["diag"][0] == pytest.approx(row["corrected"]["diag"])
    row = values["variants"]["nash_at"]["per_seed"][0]
    assert set(row["utilities_before"]) == {"action", "row", "col"}
    assert all(0.0 <= u <= 8.0 for u in row["utilities_after"]["action"])     # |A| - 1 = 8 actions
    json.dumps(values)


def test_nash_cell_rejects_bad_settings():
    from actlib.experiments import nash

    with pytest.raises(KeyError, match="unknown or missing variants"):
        _tiny_nash(variants=("nash_everything",))
    with pytest.raises(ValueError, match="n_signal"):
        _tiny_nash(n_signal=10_000)
    with pytest.raises(ValueError, match="pretrains with ACF"):
        nash.NashCell(pretrain=factorization.make_cell("dbn_diagonal", "gcl", mode="quick"))


def test_chapter_4_cells_put_the_nash_cells_first_and_table_4_3_uses_the_full_adapter_only():
    cells = list(nash.runs("quick", None, None))
    names = [c.name for c in cells]
    assert names[:7] == [*(f"ch4_{d}_nash_reference" for d in factorization.TOY_DBN_DOMAINS),
                         "ch4_taxi_nash", "ch4_doorkey_nash"]
    assert len(names) == 5 * (1 + len(nash.BASELINES)) + 2  # Table 4.3: Nash cells only
    taxi = list(nash.runs("quick", ["taxi"], None))
    assert [c.name for c in taxi] == ["ch4_taxi_nash"] and taxi[0].variants == ("nash_at",)
    # Tables 4.1-4.2 on the reference generator, the baselines included
    assert all(c.generator == nash.TABLE_4_1_GENERATOR == "reference" for c in cells[:5] + cells[7:])
    assert nash.table_cell("dbn_diagonal", "gcl").name == "ch4_dbn_diagonal_gcl_reference"
    with pytest.raises(ValueError, match="method"):
        nash.table_cell("taxi", "gcl")
    with pytest.raises(ValueError, match="method"):
        nash.table_cell("dbn_diagonal", "acf")
    with pytest.raises(KeyError, match="domain"):
        nash.table_cell("grid2d")


def test_a_cell_off_the_current_generator_is_named_hashed_and_collected_from_it():
    from actlib.envs.collect import collect_domain

    current = factorization.make_cell("dbn_diagonal", "gcl", mode="quick")
    assert factorization.make_cell("dbn_diagonal", "gcl", mode="quick", generator="current") == current
    assert "generator" not in current.as_config()  # the stored current-generator cells keep their hashes
    reference = factorization.make_cell("dbn_diagonal", "gcl", mode="quick", generator="reference")
    assert reference.name == "ch4_dbn_diagonal_gcl_reference" and reference.config_hash != current.config_hash
    data = factorization.cell_data(reference, 64, seed=3)
    expected = collect_domain("dbn_diagonal", 64, seed=3, generator="reference")
    np.testing.assert_array_equal(data.obs, expected.obs)
    assert not np.array_equal(factorization.cell_data(current, 64, seed=3).obs, data.obs)
    with pytest.raises(ValueError, match="generator"):
        factorization.make_cell("taxi", "gcl", mode="quick", generator="reference")
    with pytest.raises(ValueError, match="generator"):
        factorization.make_cell("dbn_diagonal", "gcl", mode="quick", generator="paper")
    with pytest.raises(ValueError, match="domain_overrides"):
        factorization.cell_data(factorization.make_cell("taxi", "gcl", mode="quick"), 8, seed=0,
                                domain_overrides=(("sigma", 0.1),))


def test_acf_ablations_are_named_cells_with_their_own_hash_and_match_table_3_3():
    from actlib.experiments import thesis_numbers

    full = factorization.make_cell("doorkey", "acf", mode="full")
    assert "ablation" not in full.as_config()            # plain cells keep their pre-ablation hashes
    seen = {full.config_hash}
    for ablation, settings in factorization.ACF_ABLATIONS.items():
        cell = factorization.make_cell("doorkey", "acf", mode="full", ablation=ablation)
        assert cell.name == f"ch3_doorkey_acf_{ablation}"
        assert all(dict(cell.method_config)[k] == v for k, v in settings.items())
        seen.add(cell.config_hash)
    assert len(seen) == 1 + len(factorization.ACF_ABLATIONS)
    assert set(thesis_numbers.TABLE_3_3) == {"full", *factorization.ACF_ABLATIONS}
    with pytest.raises(KeyError, match="unknown ablation"):
        factorization.make_cell("doorkey", "acf", ablation="no_everything")
    runs = chapter3.runs("full", ["doorkey"], ["acf"])
    names = [c.name for c in runs if isinstance(c, factorization.FactorizationCell) and not c.tuned]
    assert names == ["ch3_doorkey_acf", *[f"ch3_doorkey_acf_{a}" for a in factorization.ACF_ABLATIONS]]
    # tuned runs: test_protocol; the search's defaults scored as a trial sit beside them
    assert "ch3_doorkey_acf_quick_defaults" in [c.name for c in runs]


def test_checkpoint_cell_stores_an_encoder_that_reloads_bit_for_bit(monkeypatch, tmp_path):
    """A checkpoint cell run through reproduce stores seed 0's parameters and observation mean;
    loading them back gives the very latents the trained model gives, without retraining."""
    import numpy as np

    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path))
    cell = _tiny(mode="full", seeds=(0,), checkpoint=True)
    assert cell.name == "ch3_grid2d_acf_checkpoint"
    assert _tiny().config_hash == factorization.make_cell(  # plain cells keep their hashes
        "grid2d", "acf", mode="quick", n_train=400, n_eval=300, steps=20, batch_size=32,
        checkpoint=False).config_hash
    _only(monkeypatch, cell)
    assert reproduce.run("ch3", mode="full", progress=False) == ["ch3_grid2d_acf_checkpoint"]
    record = json.loads((tmp_path / "results" / "ch3_grid2d_acf_checkpoint.json").read_text())
    assert "checkpoint" not in record["values"] and record["values"]["n_actions"] >= 1
    trained = factorization.train_cell(cell, progress=False)
    restored = factorization.load_trained_checkpoint(cell)
    assert np.array_equal(restored.encode(0), trained.encode(0))
    with pytest.raises(ValueError, match="another configuration"):
        factorization.load_trained_checkpoint(_tiny(mode="full", seeds=(0,), checkpoint=True, steps=21))
    with pytest.raises(ValueError, match="not a checkpoint cell"):
        factorization.load_trained_checkpoint(_tiny())


def test_checkpoint_cells_are_full_mode_only_and_selected_by_name():
    names = [c.name for c in reproduce._cells("ch3", "full", ["taxi", "doorkey"], ["checkpoint"])]
    assert names == ["ch3_taxi_acf_checkpoint", "ch3_doorkey_acf_checkpoint"]
    assert all(c.seeds == (0,) for c in reproduce._cells("ch3", "full", ["taxi"], ["checkpoint"]))
    assert reproduce._cells("ch3", "quick", ["taxi"], ["checkpoint"]) == []
    assert not any(isinstance(c, factorization.FactorizationCell) and c.checkpoint
               for c in reproduce._cells("ch3", "full", ["taxi"], ["acf"]))


def test_dry_run_plan_tells_stored_stale_and_missing_cells_apart(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path))
    cell = _tiny()
    _only(monkeypatch, cell)
    assert [r["status"] for r in reproduce.plan("ch3", mode="quick")] == ["missing"]
    reproduce.run("ch3", mode="quick", progress=False)
    (row,) = reproduce.plan("ch3", mode="quick")
    assert row["status"] == "stored" and row["wall_time_s"] > 0 and row["name"] == "ch3_grid2d_acf_quick"
    cell = _tiny(steps=21)
    _only(monkeypatch, cell)
    assert [r["status"] for r in reproduce.plan("ch3", mode="quick")] == ["stale"]
    assert reproduce.main(["ch3", "--mode", "quick", "--dry-run"]) == 0
    assert "0/1 cell(s) stored and current" in capsys.readouterr().out
    assert (tmp_path / "results" / "ch3_grid2d_acf_quick.json").is_file()  # a dry run writes nothing new
    with pytest.raises(KeyError, match="unknown chapter"):
        reproduce.plan("ch9", mode="quick")


def test_an_interrupted_full_run_resumes_its_training_and_stores_what_an_uninterrupted_one_does(
        monkeypatch, tmp_path, capsys):
    """reproduce in full mode saves a cell's training part-way; killed after a save, a rerun lists the
    saved step, resumes from it, stores the same scores as a run in one go and deletes the state."""
    from actlib.training_state import TrainingState

    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path / "data"))
    states = tmp_path / "training"
    monkeypatch.setattr(factorization, "training_state", lambda cell: TrainingState(
        states / f"{cell.name}.npz", tag=cell.config_hash, save_every_s=0))  # save after every chunk
    cell = _tiny(mode="full", seeds=(0, 1))
    _only(monkeypatch, cell)

    original, saves = TrainingState.save, []

    def save_then_die(self, *args, **kwargs):
        original(self, *args, **kwargs)
        saves.append(kwargs["done"])
        if len(saves) == 8:
            raise KeyboardInterrupt  # the sitting ends after step 8 of 20 was saved

    monkeypatch.setattr(TrainingState, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        reproduce.run("ch3", mode="full", progress=False)
    monkeypatch.setattr(TrainingState, "save", original)
    (row,) = reproduce.plan("ch3", mode="full")
    assert row["status"] == "missing" and (row["saved_step"], row["steps"]) == (8, 20)
    reproduce.main(["ch3", "--mode", "full", "--dry-run"])
    assert "training saved at step 8/20" in capsys.readouterr().out

    assert reproduce.run("ch3", mode="full", progress=False) == [cell.name]
    assert not any(states.iterdir())  # the stored result replaces the saved training
    values = json.loads((tmp_path / "data" / "results" / f"{cell.name}.json").read_text())["values"]
    assert values["resumed_from_step"] == 8
    in_one_go = factorization.run_cell(cell, progress=False)
    assert "resumed_from_step" not in in_one_go
    for resumed, straight in zip(values["per_seed"], in_one_go["per_seed"], strict=True):
        assert resumed["final_loss"] == straight["final_loss"]
        assert resumed["r2"] == straight["r2"]


def test_training_execution_follows_the_backend(monkeypatch):
    """On CPU: VAE and DMS on images and any CNN encoder use fit(loop="python") (convolutions are
    slow inside a lax.scan body there), everything else scans, and seeds train one after another. On an
    accelerator every method scans with its seeds in one vmap."""
    pixels, features = (18, 18, 1), (8,)
    on_cpu = jax.default_backend() == "cpu"
    for name in ("acf", "gcl", "markov", "dms", "vae"):
        method = factorization.METHODS[name](factorization.n_factors("grid2d"), 5, pixels)
        expected = {"loop": "python" if name in ("dms", "vae") and on_cpu else "scan",
                    "seed_batching": "sequential" if on_cpu else "vmap"}
        assert factorization.training_execution(method, pixels) == expected, name
    vector_vae = factorization.METHODS["vae"](factorization.n_factors("dbn_diagonal"), 5, features)
    assert factorization.training_execution(vector_vae, features)["loop"] == "scan"
    for name in ("acf", "markov"):  # a CNN encoder is a convolution too
        cnn = factorization.METHODS[name](factorization.n_factors("grid2d"), 5, pixels, encoder="cnn")
        assert factorization.training_execution(cnn, pixels)["loop"] == ("python" if on_cpu else "scan"), name
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    pixel_vae = factorization.METHODS["vae"](factorization.n_factors("grid2d"), 5, pixels)
    assert factorization.training_execution(pixel_vae, pixels) == {"loop": "scan", "seed_batching": "vmap"}
