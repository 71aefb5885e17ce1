"""The C printer: sums, signs, literals and bit patterns, checked against independent rules."""
import numpy as np
import pytest

from pygen.codegen.c_printer import bits_literal, float_literal, horner, signed_sum, sum_expr
from pygen.codegen.float32 import f32_hex, f32_key, parse_c_literal
from pygen.codegen.realise import Term


@pytest.mark.parametrize("parts, text", [
    ([], ""),
    ([(False, "a")], "a"),
    ([(True, "a")], "-a"),
    ([(True, "a"), (False, "b"), (True, "c")], "-a + b - c"),
    ([(False, "a"), (True, "b")], "a - b"),
])
def test_signed_sum(parts, text):
    assert signed_sum(parts) == text


def test_horner_nests_from_the_constant_term():
    assert horner("z", (2.0,)) == "2.0f"
    assert horner("z", (1.0, -0.5, 0.25)) == "(1.0f + (z * (-0.5f + (z * 0.25f))))"
    # every coefficient is the float32 literal: 0.1 prints as the float32 nearest to it
    assert horner("w", (0.1, 3.0)) == f"({float_literal(0.1)} + (w * 3.0f))"


def test_horner_evaluates_like_numpy_polyval_in_float32():
    coefs = (0.75, -0.125, 0.03125, -1.0e-3)
    text = horner("z", coefs)
    for z in (-1.5, 0.0, 0.3, 2.0):
        value = eval(text.replace("f", "").replace("z", repr(z)))  # the C text as arithmetic
        assert value == pytest.approx(np.polyval(coefs[::-1], z), rel=1e-12)


def test_sum_expr_prints_coefficients_and_variables_in_order():
    tables = {"C": np.array([[-1.5, 0.25]]), "D": np.array([[3.0e-7]])}
    terms = (Term("C", 0, 0, "x"), Term("C", 0, 1, "x"), Term("D", 0, 0, "e"))
    assert sum_expr(terms, tables) == "-1.5f * x[0] + 0.25f * x[1] + 3.0e-7f * e[0]"
    assert sum_expr(terms[2:], tables, {"e": "e0"}) == "3.0e-7f * e0[0]"
    assert sum_expr(terms[1:2] + terms[:1], tables) == "0.25f * x[1] - 1.5f * x[0]"
    assert sum_expr((), tables) == ""


@pytest.mark.parametrize("value", [0.0, -0.0, 1.0, -2.5e-5, 3.4e38, 1.17549435e-38, 0.1, 123456789.0])
def test_float_literal_round_trips(value):
    lit = float_literal(value)
    assert lit.endswith("f")
    assert parse_c_literal(lit).tobytes() == np.float32(value).tobytes()


def test_bit_patterns_and_order_keys():
    assert f32_hex(1.0) == "0x3f800000" and bits_literal(1.0) == "0x3f800000u"
    assert bits_literal(-0.0) == "0x80000000u"
    values = [-3.0e38, -1.0, -1e-30, -0.0, 0.0, 1e-30, 2.0, 3.0e38]
    keys = [f32_key(v) for v in values]
    assert keys == sorted(keys) and keys[3] == keys[4] == 0  # -0 and +0 equal, order kept
    assert all(-(2**31) <= k < 2**31 for k in keys)
