"""Chapter 3's diagnosis ladder: the reference protocols, its statistics, its rungs, a tiny run."""

import dataclasses
import json

import numpy as np
import pytest

from actlib.envs import _minigrid as mg
from actlib.envs import collect, make
from actlib.envs.taxi import DEPOTS, VISGRID_P_RIDING_GIVEN_ON, VISGRID_P_TAXI_ON_PASSENGER
from actlib.experiments import ladder


def _taxi_state(taxi, passenger, riding, goal):
    return {"taxi": np.array([taxi]), "passenger": np.array([passenger]), "riding": np.array([riding]),
            "goal": np.array([goal]), "delivered": np.zeros(1, bool)}


def test_visgrid_taxi_starts_ride_a_quarter_of_the_time_and_wait_anywhere():
    env = make("taxi", starts="visgrid")
    st = env.batch_reset(np.random.default_rng(0), 20_000)
    riding = st["riding"]
    on = np.all(st["taxi"] == st["passenger"], axis=1)
    # Before re-drawing solved starts P(riding) = 1/4 exactly; a waiting passenger sits on its goal
    # depot with probability 1/25, so re-drawing raises it to 1/4 / (1 - 3/4 * 1/25).
    p_riding = VISGRID_P_TAXI_ON_PASSENGER * VISGRID_P_RIDING_GIVEN_ON
    expected = p_riding / (1 - (1 - p_riding) / 25)
    assert abs(riding.mean() - expected) < 0.015
    assert np.all(on[riding])
    waiting = st["passenger"][~riding]
    assert len(np.unique(waiting[:, 0] * 5 + waiting[:, 1])) == 25
    solved = ~riding & np.all(st["passenger"] == DEPOTS[st["goal"]], axis=1)
    assert not solved.any()


def test_default_taxi_is_unchanged_by_the_new_options():
    default = collect("taxi", 300, seed=3)
    explicit = collect("taxi", 300, seed=3, starts="depots", dropoff="depot")
    for name, value in default.to_numpy().items():
        np.testing.assert_array_equal(value, explicit.to_numpy()[name])


def test_dropoff_anywhere_leaves_the_passenger_off_a_depot_and_images_show_it():
    env = make("taxi", dropoff="anywhere")
    st, reward, _ = env.batch_step(None, _taxi_state((2, 2), (2, 2), True, 0), np.array([5]))
    assert not st["riding"][0] and st["passenger"][0].tolist() == [2, 2] and reward[0] == 0
    depot_only, _, _ = make("taxi").batch_step(None, _taxi_state((2, 2), (2, 2), True, 0), np.array([5]))
    assert depot_only["riding"][0]
    moved, _, _ = env.batch_step(None, st, np.array([4]))
    assert not np.array_equal(env.batch_observe(None, st), env.batch_observe(None, moved))
    with pytest.raises(ValueError, match="dropoff"):
        make("taxi", dropoff="sometimes")
    with pytest.raises(ValueError, match="starts"):
        make("taxi", starts="random")


def test_navix_door_never_closes_again():
    env = make("doorkey", exploring_starts=False, reclosable_door=False)
    st = env.batch_reset(np.random.default_rng(0), 1)
    door = st["door"][0]
    st = dict(st, pos=np.array([door - mg.DIR_VEC[0]]), dir=np.array([0]), has_key=np.array([True]))
    opened, _, _ = env.batch_step(None, st, np.array([5]))
    assert opened["door_state"][0] == mg.DOOR_OPEN
    again, _, _ = env.batch_step(None, opened, np.array([5]))
    assert again["door_state"][0] == mg.DOOR_OPEN
    minigrid, _, _ = make("doorkey").batch_step(None, opened, np.array([5]))
    assert minigrid["door_state"][0] == mg.DOOR_CLOSED


def test_cell_mean_r2_sees_determined_and_independent_factors():
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 3, 4000), rng.integers(0, 3, 4000)
    states = np.stack([a, b, a + 3 * b], axis=1).astype(np.float32)  # the third is a function of the others
    r2 = ladder.cell_mean_r2(states, seed=0)
    assert r2[2] > 0.99 and r2[0] > 0.99  # a = c - 3b
    independent = ladder.cell_mean_r2(states[:, :2], seed=0)
    assert np.all(independent < 0.01)
    with pytest.raises(ValueError, match="states"):
        ladder.cell_mean_r2(np.zeros(5), seed=0)


def test_our_taxi_riding_is_nearly_determined_and_visgrid_s_is_not():
    ours = collect("taxi", 4000, seed=0).state
    theirs = ladder.collect_protocol("taxi", "visgrid", 4000, seed=0).state
    riding = 4
    assert ladder.cell_mean_r2(ours, seed=0)[riding] > 2 * ladder.cell_mean_r2(theirs, seed=0)[riding]
    assert ladder.marginals("taxi", ours)["waiting_on_depot"] == 1.0
    assert ladder.marginals("taxi", theirs)["waiting_on_depot"] < 0.5


def test_rung_configs_are_deterministic_and_checked():
    first, second = ladder.ladder(), ladder.ladder()
    assert list(first) == list(second)
    assert all(first[n].config_hash == second[n].config_hash for n in first)
    assert len({r.config_hash for r in first.values()}) == len(first)
    assert ladder.ladder((0,))["ch3_ladder_d_taxi_ours"].config_hash != first["ch3_ladder_d_taxi_ours"].config_hash
    cell = first["ch3_ladder_c_taxi_all_negatives"].cell("acf")
    assert dict(cell.method_config)["n_negatives"] is None
    json.dumps(first["ch3_ladder_a_taxi_visgrid"].as_config())
    with pytest.raises(ValueError, match="protocol"):
        ladder.Rung("d", "taxi", "x", protocol="navix")
    with pytest.raises(ValueError, match="budget"):
        ladder.Rung("d", "taxi", "x", budget=(("epochs", 3),))


def test_mixed_inputs_are_an_invertible_mixing_of_the_standardised_factors():
    data = collect("taxi", 500, seed=0)
    train, evaluation = ladder.mixed_inputs(data, data.take(np.arange(100)), seed=0)
    k = data.state.shape[1]
    assert train.obs.shape == (500, ladder.MIXING_WIDTH_PER_FACTOR * k) and train.obs.dtype == np.float32
    # the same states give the same inputs, up to float32 rounding (BLAS may block a 100-row and a
    # 500-row product differently on some CPUs)
    np.testing.assert_allclose(evaluation.obs, train.obs[:100], rtol=1e-5, atol=1e-6)
    from actlib.data import random_mlp_mixing

    mixing = random_mlp_mixing(0, k, ladder.MIXING_WIDTH_PER_FACTOR * k, depth=ladder.MIXING_DEPTH)
    sd = np.where(data.state.std(0) > 0, data.state.std(0), 1.0)
    np.testing.assert_allclose(mixing.invert(train.next_obs) * sd + data.state.mean(0), data.next_state, atol=1e-3)


def test_a_tiny_rung_runs_end_to_end(tmp_path, monkeypatch):
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(ladder, "BACKUP_DIR", tmp_path / "backup")
    rung = ladder.Rung("a", "taxi", "visgrid", protocol="visgrid", inputs="mixed_factors", seeds=(0,),
                       methods=(("acf", ()),), budget=(("n_train", 400), ("n_eval", 300), ("steps", 5), ("batch_size", 32)))
    values = ladder.run_rung(rung)
    assert set(values["methods"]) == {"acf"}
    for entry in values["methods"].values():
        row = entry["per_seed"][0]
        assert np.array(row["r2"]).shape == (6, 6) and 0.0 <= row["diag"] <= 1.0
    assert len(values["data"]["b_cell_mean"]) == 6
    ladder.store_rung(rung, values, wall_time_s=1.0, command="test", origin={})
    assert (tmp_path / "backup" / f"{rung.name}.json").is_file()
    assert ladder.stored_result(rung)["values"]["variant"] == "visgrid"
    other = ladder.Rung("a", "taxi", "visgrid", protocol="visgrid", inputs="mixed_factors", seeds=(1,),
                        methods=rung.methods, budget=rung.budget)
    assert ladder.stored_result(other) is None


def _record(acf, markov=None, b=(0.5,) * 6):
    def seeds(values):
        return [{"seed": s, "diag": v, "r2_aligned": np.eye(6).tolist()} for s, v in enumerate(values)]

    methods = {"acf": {"per_seed": seeds(acf), "train_s": 1.0}}
    if markov is not None:
        methods["markov"] = {"per_seed": seeds(markov), "train_s": 1.0}
    return {"values": {"methods": methods, "data": {"factor_names": list(make("taxi").factor_names),
                                                     "b_cell_mean": list(b), "marginals": {"riding": 0.25}}}}


def test_report_compares_seed_ranges_and_says_what_is_missing():
    from actlib.experiments import ladder_report as report

    assert report.compare([0.5, 0.6], [0.3, 0.4]) == "beats"
    assert report.compare([0.3, 0.35], [0.4, 0.5]) == "loses"
    assert report.compare([0.3], [0.4, 0.5]) == "below" and report.compare([0.6], [0.5]) == "above"
    assert report.compare([0.3, 0.6], [0.4, 0.5]) == "ties"
    assert report.effect({0: 0.5, 1: 0.7}, {0: 0.1, 1: 0.3}) == pytest.approx((0.4, True, 2))
    assert report.effect({0: 0.5}, {0: 0.1, 1: 0.9}) == pytest.approx((0.4, False, 1))  # common seeds only
    assert report.effect({1: 0.5}, {0: 0.1}) is None
    with pytest.raises(ValueError, match="at least one"):
        report.compare([], [0.1])

    empty = {name: None for name in ladder.ladder()}
    assert all("not yet run" in sentence or "cannot" in sentence
               for sentence in report.verdicts(empty).values())
    assert all(row["source"].startswith("not yet run") for row in report.ladder_rows(empty))

    records = dict(empty, ch3_ladder_d_taxi_ours=_record([0.40, 0.42], [0.45, 0.47]),
                   ch3_ladder_d_taxi_visgrid=_record([0.60, 0.62], [0.50, 0.52]),
                   ch3_ladder_c_taxi_all_negatives=_record([0.45]))
    said = report.verdicts(records)
    assert "ACF loses to Markov" in said["ch03_ladder_d_taxi"] and "ACF beats Markov" in said["ch03_ladder_d_taxi"]
    assert "(d) visgrid moves ACF the most, by +0.200" in said["ch03_ladder_gap_taxi"]
    assert "of the 2 changes" in said["ch03_ladder_gap_taxi"]
    assert "(d) visgrid closes at least half of the gap" in said["ch03_ladder_conclusion_taxi"]
    rows = {(r["rung"], r["variant"], r.get("method")): r for r in report.ladder_rows(records)}
    assert rows[("d", "visgrid", "acf")]["effect"] == pytest.approx(0.2)
    assert rows[("c", "all_negatives", "acf")]["effect"] == pytest.approx(0.05)
    assert [r["protocol"] for r in report.statistics_rows(records)] == ["ours", "visgrid"]


def test_report_lists_the_factors_recovered_in_every_seed():
    from actlib.experiments import ladder_report as report

    record = _record([0.5, 0.5])
    names = record["values"]["data"]["factor_names"]
    good, bad = np.eye(6), np.eye(6)
    bad[1, 1] = report.RECOVERED_R2 / 2  # taxi_y is lost in one seed
    for row, matrix in zip(record["values"]["methods"]["acf"]["per_seed"], (good, bad), strict=True):
        row["r2_aligned"] = matrix.tolist()
    found = report.recovered({"x": record}, "x")
    assert found == [n for n in names if n != "taxi_y"]
    assert report.recovered({"x": record}, "x", "markov") is None


def _probe_record(diags):
    """A stored rung (h): the probe's seeds (the factor names of ``_record``)."""
    record = _record(diags)
    record["values"]["methods"] = {ladder.PROBE: record["values"]["methods"]["acf"]}
    return record


def test_report_concludes_perception_when_the_mixed_factors_close_the_gap():
    from actlib.experiments import ladder_report as report

    records = {name: None for name in ladder.ladder()}
    records.update(ch3_ladder_a_doorkey_ours=_record([0.47, 0.48], [0.35, 0.36]),
                   ch3_ladder_d_doorkey_ours=_record([0.17, 0.18], [0.20, 0.21]))
    assert "the gap is in perception" in report.verdicts(records)["ch03_ladder_conclusion_doorkey"]
    # rung (h) splits perception: the encoder taught the true factors reaches the thesis's 0.494, or not
    records["ch3_ladder_h_doorkey_supervised"] = _probe_record([0.98, 0.97])
    assert "the images and the encoder suffice" in report.verdicts(records)["ch03_ladder_conclusion_doorkey"]
    records["ch3_ladder_h_doorkey_supervised"] = _probe_record([0.98, 0.40])
    assert "the images as this encoder sees them" in report.verdicts(records)["ch03_ladder_conclusion_doorkey"]
    records["ch3_ladder_a_doorkey_ours"] = _record([0.30, 0.31], [0.35, 0.36])
    assert "not in the encoder of pixels" in report.verdicts(records)["ch03_ladder_conclusion_doorkey"]
    # half of the gap closed without perception, yet no lead over Markov: both carry it
    records["ch3_ladder_a_doorkey_ours"] = _record([0.40, 0.42], [0.40, 0.45])
    said = report.verdicts(records)["ch03_ladder_conclusion_doorkey"]
    assert "removing perception closes at least half of it (+0.235" in said and "ties with Markov" in said
    assert "perception carries part of the gap and the objective" in said


def test_fourrooms_has_no_reference_protocol_and_its_verdicts_say_so():
    from actlib.experiments import ladder_report as report

    rungs = {(r.rung, r.domain) for r in ladder.ladder().values()}
    assert {("a", "fourrooms"), ("d", "fourrooms"), ("h", "fourrooms")} <= rungs
    assert set(ladder.PROTOCOLS["fourrooms"]) == {"ours", "fixed_layout"}
    assert "fourrooms" not in ladder.REFERENCE_PROTOCOL
    records = {name: None for name in ladder.ladder()}
    records.update(ch3_ladder_a_fourrooms_ours=_record([0.80, 0.85], [0.30, 0.35]),
                   ch3_ladder_d_fourrooms_ours=_record([0.05, 0.06], [0.04, 0.05]))
    said = report.verdicts(records)
    assert "with our data ACF beats Markov (diag 0.800/0.850" in said["ch03_ladder_a_fourrooms"]
    assert "under the" not in said["ch03_ladder_a_fourrooms"]  # no reference protocol to compare
    assert said["ch03_ladder_d_fourrooms"].startswith("on FourRooms' pixels, with our data ACF ties with Markov")
    assert "removing perception does" in said["ch03_ladder_conclusion_fourrooms"]
    assert "ch03_ladder_b_fourrooms" not in said and "ch03_ladder_combo_fourrooms" not in said
    assert said["ch03_ladder_unbounded_fourrooms"].endswith("is not yet run")
    assert said["ch03_ladder_layout_fourrooms"].endswith("is not yet run")
    assert said["ch03_ladder_cnn_fourrooms"].endswith("(a CNN encoder for ACF and Markov) is not yet run")
    assert "a CNN reads the factors" not in said["ch03_ladder_conclusion_fourrooms"]  # no CNN rungs stored
    probe = _record([0.99, 0.98])
    probe["values"]["methods"] = {"supervised": probe["values"]["methods"]["acf"]}
    as_stored = {**records, "ch3_ladder_a_fourrooms_ours": _record([0.44, 0.43], [0.42, 0.65]),  # ACF ties there
                 "ch3_ladder_h_fourrooms_supervised_cnn": probe,
                 "ch3_ladder_b_fourrooms_cnn": _record([0.10, 0.12], [0.05, 0.06])}
    conclusion = report.verdicts(as_stored)["ch03_ladder_conclusion_fourrooms"]
    assert "perception carries part of the gap" in conclusion
    assert conclusion.endswith("a CNN reads the factors off these pixels (diag 0.990/0.980, rung h), yet ACF trained "
                               "with that CNN reaches 0.100/0.120 (rung b): with an encoder that can see the factors, "
                               "what remains of the gap is in what the objective makes it learn")
    records["ch3_ladder_b_fourrooms_cnn"] = _record([0.70, 0.75], [0.20, 0.25])
    cnn = report.verdicts(records)["ch03_ladder_cnn_fourrooms"]
    assert cnn.startswith("with a CNN encoder on FourRooms' pixels, ACF beats Markov")
    assert "the CNN moves ACF's diag against the MLP encoder by +0.670" in cnn
    records["ch3_ladder_d_fourrooms_fixed_layout"] = _record([0.60, 0.70], [0.10, 0.12])
    said = report.verdicts(records)
    layout = said["ch03_ladder_layout_fourrooms"]
    assert layout.startswith("with one fixed layout for every episode, ACF beats Markov")
    assert "moves ACF's diag against our protocol by +0.595 (outside the seed spread)" in layout
    assert "moves Markov's diag against our protocol by +0.065 (outside the seed spread)" in layout
    assert "(d) fixed_layout closes at least half of the gap" in said["ch03_ladder_conclusion_fourrooms"]


def test_stored_cells_says_when_cells_are_missing(tmp_path, monkeypatch):
    from actlib.experiments import ladder_report as report

    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path / "data"))
    said = report.stored_cells()
    assert "on taxi the stored cells are not both current" in said and "doorkey" in said


def test_report_names_the_factor_most_determined_by_the_others():
    from actlib.experiments import ladder_report as report

    records = {name: None for name in ladder.ladder()}
    records.update(ch3_ladder_a_taxi_ours=_record([0.4], [0.5], b=(0.1, 0.1, 0.1, 0.1, 0.9, 0.0)),
                   ch3_ladder_a_taxi_visgrid=_record([0.4], [0.5], b=(0.1, 0.1, 0.1, 0.1, 0.3, 0.0)))
    said = report.verdicts(records)["ch03_ladder_b_taxi"]
    assert "is riding (b = 0.900), against b = 0.300 under the visgrid protocol" in said


def test_markov_rung_changes_one_setting_of_the_grid2d_and_taxi_cells():
    rungs = ladder.ladder()
    for domain in ("grid2d", "taxi"):
        reference = rungs[f"ch3_ladder_d_{domain}_ours"].cell("markov")
        for variant, changed in (("unbounded", {"encoder_bounded": False}), ("no_smooth", {"lambda_smooth": 0.0})):
            cell = rungs[f"ch3_ladder_g_{domain}_{variant}"].cell("markov")
            assert dict(cell.method_config) == {**dict(reference.method_config), **changed}
            assert (cell.steps, cell.batch_size, cell.learning_rate) == (reference.steps, reference.batch_size,
                                                                         reference.learning_rate)
    msa = rungs["ch3_ladder_g_grid2d_msa_gridworld"].cell("markov")
    assert (msa.batch_size, msa.learning_rate) == (2048, 3e-3)
    assert dict(msa.method_config)["encoder_hidden"] == (32,)


def test_an_unbounded_markov_encoder_leaves_the_unit_box():
    import jax
    import jax.numpy as jnp

    from actlib.methods.markov import MarkovConfig, markov

    obs = 50.0 * jax.random.normal(jax.random.key(0), (64, 8))
    for bounded in (True, False):
        method = markov(MarkovConfig(n_factors=2, n_actions=3, encoder_bounded=bounded), (8,))
        z = method.encode(method.init(jax.random.key(1)), obs)
        assert (float(jnp.abs(z).max()) <= 1.0) == bounded


def test_markov_verdict_reads_each_setting_against_the_reference():
    from actlib.experiments import ladder_report as report

    records = {name: None for name in ladder.ladder()}
    records.update(ch3_ladder_d_grid2d_ours=_record([0.90, 0.92], [0.95, 0.97]),
                   ch3_ladder_g_grid2d_unbounded={"values": {"methods": {"markov": {"per_seed": [
                       {"seed": 0, "diag": 0.55}, {"seed": 1, "diag": 0.60}]}}}})
    text = report.markov_verdict(records, "grid2d")
    assert "averages a diag of 0.960" in text and "unbounded moves it to 0.575, by -0.385 (outside" in text
    assert "no_smooth is not yet run" in text
    assert "unbounded goes furthest, 88% of the way to the thesis's Markov, so this one change carries" in text
    assert "cannot be read yet" in report.markov_verdict({}, "taxi")


def test_cnn_verdict_reads_both_methods_against_the_mlp_encoder():
    from actlib.experiments import ladder_report as report

    records = {name: None for name in ladder.ladder()}
    assert "not yet run" in report.cnn_verdict(records, "doorkey")
    records.update(ch3_ladder_d_doorkey_ours=_record([0.14, 0.17], [0.21, 0.12]),
                   ch3_ladder_b_doorkey_cnn=_record([0.45], [0.30]))
    text = report.verdicts(records)["ch03_ladder_cnn_doorkey"]
    assert "ACF is above Markov (diag 0.450 against 0.300; one seed, no spread)" in text
    assert "moves ACF's diag against the MLP encoder by +0.310 (one seed, no spread)" in text
    assert "moves Markov's diag against the MLP encoder by +0.090 (one seed, no spread)" in text
    assert "(b) cnn" in report.verdicts(records)["ch03_ladder_gap_doorkey"]


def test_the_probe_learns_the_factors_it_is_given_and_its_rung_keeps_acf_s_budget(tmp_path, monkeypatch):
    """Rung (h): ACF's encoder trained on the true factors of rung (a)'s mixing, a task it can
    solve, recovers them; the rung's cell is ACF's quick cell with the probe's encoder fields."""
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path / "data"))
    budget = (("n_train", 2000), ("n_eval", 1000), ("steps", 400))
    rung = ladder.Rung("h", "taxi", "supervised", inputs="mixed_factors", seeds=(0,),
                       methods=((ladder.PROBE, ()),), budget=budget)
    acf = ladder.Rung("d", "taxi", "ours", seeds=(0,), budget=budget).cell("acf")
    probe = rung.cell(ladder.PROBE)
    assert (probe.n_train, probe.steps, probe.batch_size, probe.learning_rate, probe.data_seed) == (
        acf.n_train, acf.steps, acf.batch_size, acf.learning_rate, acf.data_seed)
    assert dict(probe.method_config) == {"encoder": "mlp", "encoder_hidden": (256, 256)}
    assert rung.as_config()["cells"][ladder.PROBE]["method"] == ladder.PROBE
    row = ladder.run_rung(rung)["methods"][ladder.PROBE]["per_seed"][0]
    assert row["diag"] > 0.8 and row["final_loss"] < 0.1
    with pytest.raises(ValueError, match="unknown method"):
        ladder.Rung("h", "taxi", "x", methods=(("oracle", ()),))


def test_ceiling_verdict_says_whether_the_probe_reaches_the_thesis():
    from actlib.experiments import ladder_report as report
    from actlib.experiments.thesis_numbers import TABLE_3_2

    records = {name: None for name in ladder.ladder()}
    assert "not yet run" in report.ceiling_verdict(records, "taxi")
    thesis = TABLE_3_2["acf"]["taxi"]["diag"][0]
    probe = _probe_record([thesis + 0.1] * 2)
    for row in probe["values"]["methods"][ladder.PROBE]["per_seed"]:
        row["r2_aligned"] = np.diag([0.9, 0.9, 0.9, 0.9, 0.9, 0.2]).tolist()
    records.update(ch3_ladder_h_taxi_supervised=probe, ch3_ladder_d_taxi_ours=_record([0.40, 0.37], [0.39, 0.44]))
    text = report.verdicts(records)["ch03_ladder_h_taxi"]
    assert "ACF 0.400/0.370; Markov 0.390/0.440" in text and "but not goal" in text
    assert "what falls short is what the objectives make it learn" in text
    for row in probe["values"]["methods"][ladder.PROBE]["per_seed"]:
        row["diag"] = thesis - 0.2
    assert "perception bounds every objective" in report.ceiling_verdict(records, "taxi")


def test_unbounded_verdict_reads_linear_latents_against_tanh():
    from actlib.experiments import ladder_report as report

    records = {name: None for name in ladder.ladder()}
    assert "not yet run" in report.acf_variant_verdict(records, "doorkey", "b", "unbounded", "with linear latents")
    records.update(ch3_ladder_d_doorkey_ours=_record([0.14, 0.17], [0.21, 0.12]),
                   ch3_ladder_b_doorkey_unbounded=_record([0.40, 0.45]))
    text = report.verdicts(records)["ch03_ladder_unbounded_doorkey"]
    assert "0.400/0.450 against 0.140/0.170 with the Table 3.2 cell's settings" in text
    assert "moves ACF's diag by +0.270 (outside the seed spread)" in text
    assert "not yet run" in report.verdicts(records)["ch03_ladder_combo_doorkey"]
    rung = ladder.ladder()["ch3_ladder_b_doorkey_unbounded"]
    assert dict(rung.cell("acf").method_config)["encoder_bounded"] is False


def test_a_tuned_rung_is_the_stored_tuned_cell_with_one_change_and_pairs_with_it():
    from actlib.experiments import ladder_report as report
    from actlib.experiments.tuning import picked_cell
    from actlib.results import load_result

    rung = ladder.ladder()["ch3_ladder_f_taxi_zeta_as_written_tuned"]
    cell, tuned = rung.cell("acf"), picked_cell("acf", "taxi", rung.seeds)
    assert dict(cell.method_config)["zeta"] == "as_written"
    without = dataclasses.replace(cell, method_config=tuple(i for i in cell.method_config if i[0] != "zeta"))
    assert without.as_config() == {k: v for k, v in tuned.as_config().items() if k != "tuned"}
    stored = {row["seed"]: row["diag"] for row in load_result("ch3_taxi_acf_tuned")["values"]["per_seed"]}
    records = {name: None for name in ladder.ladder()}
    records["ch3_ladder_f_taxi_zeta_as_written_tuned"] = _record([stored[0] + 0.2, stored[1] + 0.2])
    said = report.verdicts(records)["ch03_ladder_zeta_tuned_taxi"]
    assert f"against {stored[0]:.3f}/{stored[1]:.3f} as tuned" in said
    assert "the change moves its diag by +0.200" in said and "the tuned Markov (diag" in said
    assert rung.tuned_reference == "ch3_taxi_acf_tuned"  # read against the tuned cell, not rung (d)
    (row,) = [r for r in report.ladder_rows(records) if r.get("variant") == "zeta_as_written_tuned"
              and r["domain"] == "taxi"]
    assert row["reference"] == "ch3_taxi_acf_tuned" and row["effect"] == pytest.approx(0.2)
    records["ch3_ladder_d_taxi_ours"] = _record([0.10, 0.10], [0.10, 0.10])  # a gap to conclude on
    # the gap is the untuned cell's: a change to a tuned pick is not one of its changes
    assert "(0 so far)" in report.verdicts(records)["ch03_ladder_conclusion_taxi"]


def test_rung_e_has_a_verdict_per_variant_on_taxi():
    from actlib.experiments import ladder_report as report

    records = {name: None for name in ladder.ladder()}
    said = report.verdicts(records)
    assert said["ch03_ladder_e_noise0_taxi"] == "rung (e) on taxi with no latent noise (σ = 0 in line 3) is not yet run"
    records["ch3_ladder_d_taxi_ours"] = _record([0.40, 0.37], [0.39, 0.44])
    records["ch3_ladder_e_taxi_align5"] = _record([0.50, 0.47])
    said = report.verdicts(records)["ch03_ladder_e_align5_taxi"]
    assert said.startswith("with λ_align = 5, ACF on taxi reaches a diag of 0.500/0.470 against 0.400/0.370")
    assert "moves ACF's diag by +0.100 (outside the seed spread)" in said
