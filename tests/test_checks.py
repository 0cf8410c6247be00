"""actlib.checks: every check accepts good input unchanged and refuses bad input naming the argument."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import pytest

from actlib import checks

BAD_INTS = [0.0, 3.0, "3", None, True, False, np.bool_(True), np.array([1]), 1 + 0j]


# -- integers ----------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [1, 7, np.int32(3), np.int64(10**12), np.uint8(2)])
def test_positive_int_accepts_ints_and_numpy_ints(value):
    out = checks.positive_int("steps", value)
    assert out == int(value) and type(out) is int


@pytest.mark.parametrize("value", [*BAD_INTS, 0, -1, np.int64(0)])
def test_positive_int_refuses(value):
    with pytest.raises(ValueError, match=r"^steps must be a positive integer; got "):
        checks.positive_int("steps", value)


def test_positive_int_message_shows_the_value():
    with pytest.raises(ValueError, match=r"^steps must be a positive integer; got 0$"):
        checks.positive_int("steps", np.int64(0))
    with pytest.raises(ValueError, match=r"^steps must be a positive integer; got True$"):
        checks.positive_int("steps", True)


def test_positive_int_minimum():
    assert checks.positive_int("k", 2, minimum=2) == 2
    assert checks.positive_int("gap", 0, minimum=0) == 0
    with pytest.raises(ValueError, match=r"^k must be an integer >= 2; got 1$"):
        checks.positive_int("k", 1, minimum=2)


def test_integer_bounds_and_error_type():
    assert checks.integer("seed", -3) == -3
    assert checks.integer("K", np.int16(4), minimum=1, maximum=4) == 4
    with pytest.raises(ValueError, match=r"^K must be an integer in \[1, 4\]; got 5$"):
        checks.integer("K", 5, minimum=1, maximum=4)
    with pytest.raises(ValueError, match=r"^n must be an integer <= 3; got 4$"):
        checks.integer("n", 4, maximum=3)
    with pytest.raises(TypeError, match=r"^seed must be an integer; got 1.5$"):
        checks.integer("seed", 1.5, wrong_type=TypeError)
    with pytest.raises(TypeError, match="seed must be an integer"):
        checks.integer("seed", True, wrong_type=TypeError)
    with pytest.raises(ValueError, match=r"^option must be an integer >= 0 \(left, right\); got -1$"):
        checks.integer("option", -1, minimum=0, wrong_type=TypeError, note="left, right")


@pytest.mark.parametrize("value", [0, 2, np.int64(1)])
def test_index_accepts(value):
    assert checks.index("target", value, 3) == int(value)


@pytest.mark.parametrize("value", [-1, 3, 1.0, True, None, "1"])
def test_index_refuses(value):
    with pytest.raises(ValueError, match=r"^target must be an integer in \[0, 3\); got "):
        checks.index("target", value, 3)


def test_is_int_and_is_real():
    assert checks.is_int(3) and checks.is_int(np.int8(3))
    assert not checks.is_int(True) and not checks.is_int(np.bool_(False)) and not checks.is_int(3.0)
    assert checks.is_real(3) and checks.is_real(2.5) and checks.is_real(np.float32(1)) and checks.is_real(np.nan)
    assert not checks.is_real(True) and not checks.is_real("1") and not checks.is_real(1j)
    assert not checks.is_real(np.array(1.0))


# -- real numbers ------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [0, 0.5, 1, np.float32(0.25), np.int64(1), np.array(0.75)])
def test_probability_accepts(value):
    out = checks.probability("p", value)
    assert out == float(value) and type(out) is float


@pytest.mark.parametrize("value", [-0.1, 1.01, np.nan, np.inf, True, "0.5", 0.5j])
def test_probability_refuses_with_value_error(value):
    with pytest.raises(ValueError, match=r"^p must be a probability in \[0, 1\]; got "):
        checks.probability("p", value)


@pytest.mark.parametrize("value", [None, [0.5], object(), np.array([0.5])])
def test_number_checks_refuse_non_numbers(value):
    for check in (checks.probability, checks.non_negative, checks.positive):
        with pytest.raises(ValueError, match="^p must be "):
            check("p", value)
    with pytest.raises(TypeError, match="^p must be a finite number; got "):
        checks.real("p", value, wrong_type=TypeError)


def test_non_negative_and_positive():
    assert checks.non_negative("noise_std", 0) == 0.0
    assert checks.non_negative("noise_std", np.float64(0.1)) == 0.1
    assert checks.positive("lr", 1e-3) == 1e-3
    with pytest.raises(ValueError, match=r"^noise_std must be a finite number >= 0; got -1$"):
        checks.non_negative("noise_std", -1)
    with pytest.raises(ValueError, match=r"^noise_std must be a finite number >= 0; got inf$"):
        checks.non_negative("noise_std", np.inf)
    with pytest.raises(ValueError, match=r"^lr must be a finite number > 0; got 0.0$"):
        checks.positive("lr", 0.0)
    with pytest.raises(ValueError, match="lr must be a finite number > 0; got nan"):
        checks.positive("lr", np.float32(np.nan))


def test_real_accepts_0d_arrays():
    import jax.numpy as jnp

    assert checks.real("x", jnp.float32(0.5)) == 0.5
    assert checks.real("x", jnp.asarray(2)) == 2.0
    assert checks.real("x", np.array(1.5)) == 1.5
    with pytest.raises(ValueError, match="x must be a finite number; got "):
        checks.real("x", jnp.asarray([1.0]))


def test_real_intervals():
    assert checks.real("x", -2.5) == -2.5
    assert checks.real("f", 0.5, low=0, high=1, low_open=True, high_open=True) == 0.5
    with pytest.raises(ValueError, match=r"^f must be a finite number in \(0, 1\); got 1$"):
        checks.real("f", 1, low=0, high=1, low_open=True, high_open=True)
    with pytest.raises(ValueError, match=r"^x must be a finite number <= 2; got 3$"):
        checks.real("x", 3, high=2)


def test_one_of():
    assert checks.one_of("loop", "scan", ("scan", "python")) == "scan"
    with pytest.raises(ValueError, match=r"^loop must be one of \('scan', 'python'\); got 'while'$"):
        checks.one_of("loop", "while", ("scan", "python"))
    with pytest.raises(ValueError, match="loop must be one of"):
        checks.one_of("loop", np.array([1, 2]), ("scan", "python"))
    with pytest.raises(ValueError, match="loop must be one of"):
        checks.one_of("loop", ["scan"], {"scan", "python"})


@pytest.mark.parametrize("value", [True, False, np.bool_(True), np.bool_(False)])
def test_flag_accepts_bools_as_python_bools(value):
    out = checks.flag("clip", value)
    assert out is bool(value)


@pytest.mark.parametrize("value", ["no", "false", "", 1, 0, 1.0, None, np.array([True])])
def test_flag_refuses_what_is_only_truthy(value):
    with pytest.raises(ValueError, match="^clip must be True or False; got "):
        checks.flag("clip", value)


@pytest.mark.parametrize("value", [0, 7, np.int64(3), np.uint32(2**32 - 1)])
def test_seed_accepts_non_negative_integers(value):
    assert checks.seed("seed", value) == int(value) and type(checks.seed("seed", value)) is int


def test_seed_refuses_non_integers_with_type_error_and_negatives_with_value_error():
    for value in (1.5, 0.0, "0", True, None):
        with pytest.raises(TypeError, match=r"^seed must be an integer >= 0; got "):
            checks.seed("seed", value)
    with pytest.raises(ValueError, match=r"^seed must be an integer >= 0; got -1$"):
        checks.seed("seed", -1)
    with pytest.raises(ValueError, match=r"^seed must be an integer in \[0, 4294967295\]; got 4294967296$"):
        checks.seed("seed", 2**32, maximum=2**32 - 1)


# -- arrays ------------------------------------------------------------------------------------


def test_finite_accepts_and_converts():
    x = np.arange(6, dtype=np.float32).reshape(3, 2)
    out = checks.finite("z", x)
    assert out.dtype == np.float64 and np.array_equal(out, x)
    assert checks.finite("z", x, dtype=np.float32).dtype == np.float32
    a = np.ones(3)
    assert checks.finite("z", a) is a  # no copy when already float64
    assert checks.as_float("z", [1, 2]).dtype == np.float64


def test_finite_locates_nan_and_inf():
    z = np.zeros((20, 2))
    z[12, 0] = np.nan
    z[15, 1] = np.inf
    z[19, 0] = -np.inf
    with pytest.raises(ValueError, match=r"^z must be finite; found 3 NaN/Inf value\(s\), first at index \(12, 0\)$"):
        checks.finite("z", z)
    with pytest.raises(ValueError, match=r"first at index \(1,\)"):
        checks.check_finite("v", np.array([0.0, np.nan]))


@pytest.mark.parametrize("bad", ["abc", b"ab", np.array([1j]), np.array([object()]), [[1], [1, 2]]])
def test_as_float_refuses_non_numbers(bad):
    with pytest.raises(ValueError, match="^z must be a "):
        checks.finite("z", bad)


@pytest.mark.parametrize("bad", [np.array([1.0, 2.0], dtype=object), np.array(["1.5", "2"]), ["1.5", "2"],
                                 np.array(["2020-01-01"], dtype="datetime64[D]")])
def test_as_float_refuses_object_and_text_arrays_even_when_their_items_are_numbers(bad):
    with pytest.raises(ValueError, match="^z must be a numeric array; got dtype "):
        checks.as_float("z", bad)
    with pytest.raises(ValueError, match="^R must be a numeric array"):
        checks.matrix("R", np.asarray(bad).reshape(1, -1))


def test_as_index():
    out = checks.as_index("a", np.array([0, 3], np.int32), 4)
    assert out.dtype == np.int64 and out.tolist() == [0, 3]
    assert checks.as_index("a", [5]).tolist() == [5]
    with pytest.raises(ValueError, match=r"^a must lie in \[0, 4\); got values in \[0, 7\]$"):
        checks.as_index("a", [0, 7], 4)
    with pytest.raises(ValueError, match=r"^a must lie in \[0, inf\)"):
        checks.as_index("a", [-1])
    for bad in ([0.0, 1.0], [True, False], "01", np.array([object()])):
        with pytest.raises(ValueError, match="^a must be an array of integer indices; got "):
            checks.as_index("a", bad, 4)


def test_vector_and_matrix():
    assert checks.vector("b", [0.1, 0.2]).shape == (2,)
    with pytest.raises(ValueError, match=r"^b must be a 1-D array; got shape \(1, 2\)$"):
        checks.vector("b", [[0.1, 0.2]])
    with pytest.raises(ValueError, match=r"^b must hold at least 2 value\(s\); got 1$"):
        checks.vector("b", [0.1], min_len=2)
    with pytest.raises(ValueError, match="b must be finite"):
        checks.vector("b", [np.nan])
    assert checks.matrix("R", np.eye(2)).shape == (2, 2)
    with pytest.raises(ValueError, match=r"^R must be a 2-D matrix"):
        checks.matrix("R", [1.0])
    with pytest.raises(ValueError, match=r"^R must be non-empty"):
        checks.matrix("R", np.zeros((0, 2)))
    with pytest.raises(ValueError, match=r"^importance must be non-negative"):
        checks.matrix("importance", [[0.5, -0.1]], nonneg=True)


def test_samples_same_n_nonconstant():
    z, blocks = checks.samples("z", np.zeros((4, 2, 3)), allow_blocks=True)
    assert z.shape == (4, 6) and [b.tolist() for b in blocks] == [[0, 1, 2], [3, 4, 5]]
    z, blocks = checks.samples("z", np.zeros((4, 2)), allow_blocks=False)
    assert z.shape == (4, 2) and blocks is None
    with pytest.raises(ValueError, match=r"^z must have shape \[N, K\]; got shape \(4, 2, 3\) \(rank 3\)$"):
        checks.samples("z", np.zeros((4, 2, 3)), allow_blocks=False)
    with pytest.raises(ValueError, match=r"at least one column \(K >= 1\)"):
        checks.samples("z", np.zeros((4, 0)), allow_blocks=False)
    with pytest.raises(ValueError, match=r"at least one sample \(N >= 1\)"):
        checks.samples("z", np.zeros((0, 2)), allow_blocks=False)
    with pytest.raises(ValueError, match=r"z must be finite; found 1 NaN/Inf value\(s\), first at index \(1, 1\)"):
        checks.samples("z", np.array([[0.0, 0.0], [0.0, np.nan]]), allow_blocks=False)
    assert checks.same_n(s=np.zeros((3, 1)), z=np.zeros((3, 2))) == 3
    with pytest.raises(ValueError, match=r"got s has N=3, z has N=2$"):
        checks.same_n(s=np.zeros((3, 1)), z=np.zeros((2, 2)))
    checks.nonconstant("s", np.array([[0.0, 1.0], [1.0, 1.0]])[:, :1])
    with pytest.raises(ValueError, match=r"every column of s must vary .*columns \[1\] are constant"):
        checks.nonconstant("s", np.array([[0.0, 1.0], [1.0, 1.0]]))


# -- actions -----------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [0, 4, np.int64(2), np.array(3)])
def test_action_accepts(value):
    assert checks.action(value, 5) == int(value)


def test_action_refuses():
    for bad in (1.0, True, None, "1", np.array([1])):
        with pytest.raises(ValueError, match=r"^action must be an integer in \[0, 5\); got "):
            checks.action(bad, 5)
    with pytest.raises(ValueError, match=r"^action 5 is out of range: this environment has 5 actions, 0..4"):
        checks.action(5, 5)


def test_actions():
    out = checks.actions(np.array([0, 4], np.int32), 5)
    assert out.dtype == np.int64 and out.tolist() == [0, 4]
    with pytest.raises(ValueError, match=r"^actions must be an integer array \[n\]; got dtype float64"):
        checks.actions(np.array([0.0]), 5)
    with pytest.raises(ValueError, match=r"^a must be an integer array \[n\]; got dtype int64 shape \(1, 1\)"):
        checks.actions(np.zeros((1, 1), np.int64), 5, name="a")
    with pytest.raises(ValueError, match=r"^actions must lie in \[0, 5\); got values in \[0, 9\]$"):
        checks.actions([0, 9], 5)


# -- R² values, configs, memory ----------------------------------------------------------------


def test_at_most_one_refuses_r2_above_one_and_allows_rounding_and_negatives():
    checks.at_most_one("R", np.array([[1.0 + 1e-12, -3.0], [0.5, 0.0]]))  # unclipped R² may be < 0
    with pytest.raises(ValueError, match=r"^R holds R² values, which are at most 1; found 2 above 1 "
                                         r"\(largest 1.7\), first at index \(0, 1\)$"):
        checks.at_most_one("R", np.array([[0.2, 1.5], [1.7, 0.1]]))


@dataclasses.dataclass(frozen=True)
class _Typed:
    n: int = 1
    rate: float = 0.5
    flag: bool = True
    maybe: int | None = None
    widths: Sequence[int] = (4, 4)
    name: str = "x"


@pytest.mark.parametrize("field, value", [("n", np.int64(3)), ("rate", np.float32(0.1)), ("rate", 2),
                                          ("flag", np.bool_(False)), ("maybe", None), ("maybe", np.int8(2)),
                                          ("widths", (np.int32(3),)), ("widths", 5), ("name", True)])
def test_fields_accept_numpy_scalars_and_what_the_annotation_allows(field, value):
    checks.fields(_Typed(**{field: value}))


@pytest.mark.parametrize("field, value", [("n", True), ("n", 2.0), ("rate", True), ("rate", "0.5"), ("flag", 1),
                                          ("flag", "no"), ("maybe", False), ("widths", (4, True)), ("widths", "ab")])
def test_fields_refuse_bools_for_numbers_and_numbers_for_flags(field, value):
    with pytest.raises(ValueError, match=rf"^_Typed\.{field} must be "):
        checks.fields(_Typed(**{field: value}))


def test_allocation_refuses_above_the_limit_naming_the_argument_and_the_size(monkeypatch):
    monkeypatch.delenv(checks.MAX_BYTES_ENV, raising=False)
    assert checks.max_bytes() == checks.MAX_BYTES == 16 * 2**30
    checks.allocation("n", checks.MAX_BYTES, what="rows")
    with pytest.raises(ValueError, match=r"^n=9 asks for about 3 TiB \(rows\), more than the limit of 16 GiB "
                                         r"\(\$ACTLIB_MAX_BYTES to change it\)$"):
        checks.allocation("n=9", 3 * 2**40, what="rows")
    with pytest.raises(ValueError, match=r"about 2\*\*1328 B"):
        checks.allocation("n", 10**400, what="rows")  # a Python int too large for a float
    checks.allocation("n", 3 * 2**40, what="rows", limit=4 * 2**40)


def test_allocation_limit_from_the_environment(monkeypatch):
    monkeypatch.setenv(checks.MAX_BYTES_ENV, "1e3")
    assert checks.max_bytes() == 1000
    with pytest.raises(ValueError, match=r"^n asks for about 1001 B \(rows\), more than the limit of 1000 B"):
        checks.allocation("n", 1001, what="rows")
    for bad in ("lots", "-1", "0", "nan", "inf"):
        monkeypatch.setenv(checks.MAX_BYTES_ENV, bad)
        with pytest.raises(ValueError, match=r"^\$ACTLIB_MAX_BYTES must be a positive number of bytes"):
            checks.max_bytes()
