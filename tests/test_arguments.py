"""pygen.cli.arguments: the value checks every command shares read the same everywhere."""
from __future__ import annotations

import math

import pytest

from pygen.cli.arguments import MAX_SEED, choice, seconds, seed, whole, whole_number
from pygen.core.errors import BuildError, ConfigError


def test_choice_accepts_choices_and_extras():
    assert choice("b", ("a", "b")) == "b"
    assert choice("all", ("a", "b"), also=("all",)) == "all"


@pytest.mark.parametrize("kwargs,message", [
    ({}, "unknown value 'z'; choose one of a, b"),
    ({"flag": "--plant"}, "--plant: unknown value 'z'; choose one of a, b"),
    ({"noun": "target", "flag": "--target", "also": ("all",)}, "--target: unknown target 'z'; choose one of a, b, all"),
])
def test_choice_message(kwargs, message):
    with pytest.raises(ConfigError) as exc:
        choice("z", ("a", "b"), **kwargs)
    assert str(exc.value) == message


def test_choice_raises_the_callers_error_class_and_cuts_long_values():
    with pytest.raises(BuildError) as exc:
        choice("x" * 500, ("a",), "realisation", error=BuildError)
    assert "(500 characters)" in str(exc.value) and len(str(exc.value)) < 150


@pytest.mark.parametrize("text", ["1e5", "1.0", "ten", "", None])
def test_whole_number_refuses_what_int_refuses(text):
    with pytest.raises(ConfigError, match="--n: expected a whole number"):
        whole_number("--n", text)


def test_whole_bounds_are_inclusive_and_printed():
    assert whole("--mc", "1", 1, 10) == 1 and whole("--mc", "10", 1, 10) == 10
    with pytest.raises(ConfigError, match=r"--mc: must be in \[1, 10\], got 11"):
        whole("--mc", "11", 1, 10)


def test_seed_range_is_numpys():
    assert seed("--seed", "0") == 0
    assert seed("--seed", str(MAX_SEED)) == 2**128 - 1
    for bad in ("-1", str(2**128)):
        with pytest.raises(ConfigError, match=r"--seed: must be in \[0, 2\*\*128 - 1\]"):
            seed("--seed", bad)


def test_seconds_positive_and_finite():
    assert seconds("--dt", "1e-3") == 0.001
    assert math.isclose(seconds("--dt", " 0.01 "), 0.01)
    with pytest.raises(ConfigError, match="--dt: expected a number of seconds, got 'abc'"):
        seconds("--dt", "abc")
    for bad in ("0", "-1", "nan", "inf", "-inf"):
        with pytest.raises(ConfigError, match="--dt: must be a positive number of seconds"):
            seconds("--dt", bad)


@pytest.mark.parametrize("argv,needle", [
    (["sim", "--dt", "abc"], "--dt: expected a number of seconds"),
    (["bench", "--dt", "abc"], "--dt: expected a number of seconds"),
    (["sim", "--seed", str(2**128)], "--seed: must be in [0, 2**128 - 1]"),
    (["report", "--seed", str(2**128)], "--seed: must be in [0, 2**128 - 1]"),
    (["fil", "--transport", "x" * 300], "(300 characters)"),
])
def test_commands_share_the_wording(cli, argv, needle):
    cli(*argv).assert_one_line_error(argv[0], needle)
