"""Table 3.1's definitions checked against the thesis's own Table 3.2 (actlib.experiments.table_3_1)."""

from __future__ import annotations

import numpy as np
import pytest

from actlib.experiments import table_3_1
from actlib.metrics import compactness, factorization_scores, hungarian_align, modularity


def test_the_batch_definitions_agree_with_the_library_on_random_matrices():
    rng = np.random.default_rng(0)
    m = rng.uniform(0, 1, (200, 2, 2))
    m[:10, 1] = 0.0  # dead latents
    ours_m = table_3_1.DEFINITIONS["R&M modularity over latents (ours, M)"](m)
    ours_c = table_3_1.DEFINITIONS["DCI completeness (columns; ours, C)"](m)
    np.testing.assert_allclose(ours_m, [modularity(x) for x in m], atol=1e-9)
    np.testing.assert_allclose(ours_c, [compactness(x) for x in m], atol=1e-9)


def test_the_grid_holds_aligned_matrices_and_their_table_3_2_scores():
    m = table_3_1.aligned_matrices(0.25)
    assert m.shape[1:] == (2, 2) and not m.flags.writeable
    assert any(np.array_equal(x, np.eye(2)) for x in m)
    got = table_3_1.scores(m)
    for i in range(0, len(m), 37):
        aligned, perm = hungarian_align(m[i])
        assert list(perm) == [0, 1] or np.trace(m[i]) == np.trace(m[i][::-1])  # already aligned
        ref = factorization_scores(m[i], align=False)
        assert got["diag"][i] == pytest.approx(ref["diag"]) and got["off_max"][i] == pytest.approx(ref["off_max"])
        assert got["off_ch3"][i] == pytest.approx(ref["off_ch3"])


def test_dms_table_3_1_row_cannot_come_from_its_table_3_2_matrix():
    found = table_3_1.consistent_ranges("dms")
    assert found["n"] > 0
    for definition, (low, _high) in found["ranges"].items():
        assert low > 0.45, definition  # every definition scores these nearly diagonal matrices high
    assert found["thesis"]["M"][0] < 0.3 and found["thesis"]["C"][0] < 0.3
    assert "outside every candidate's" in table_3_1.verdicts(methods=("dms",))["dms"]
    assert "outside" not in table_3_1.verdicts(methods=("markov",))["markov"]


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="domain"):
        table_3_1.consistent_ranges("dms", "taxi")
    with pytest.raises(KeyError, match="vae"):
        table_3_1.consistent_ranges("vae")
    with pytest.raises(ValueError, match="step"):
        table_3_1.aligned_matrices(0)
