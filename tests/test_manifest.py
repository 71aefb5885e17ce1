"""The manifest contract: versioned, schema-checked, typed, and the same text it always was."""
import dataclasses
import hashlib
import json

import numpy as np
import pytest

import pygen.codegen.manifest as manifest_module
from pygen.cli.main import main
from pygen.codegen.manifest import (
    MANIFEST_VERSION, SCHEMA, Manifest, ManifestError, check_schema, manifest_from_dict, read_manifest,
)
from pygen.codegen.realise import REALISATIONS
from pygen.core.jsonfile import json_finite
from pygen.codegen.render import generate
from pygen.codegen.spec import STYLES
from pygen.core.errors import BuildError, ConfigError
from pygen.core.jsonfile import read_json_object
from test_codegen import tiny_spec


@pytest.fixture(scope="module")
def tiny_codes():
    codes = {(r, s, lim): generate(tiny_spec(r, s, lim)) for r in REALISATIONS for s in STYLES for lim in (True, False)}
    codes["q31"] = generate(dataclasses.replace(tiny_spec("modal", "straight", True), arithmetic="q31"))
    return codes


def _data(code) -> dict:
    return json.loads(code.manifest.to_json())


def test_every_generated_manifest_round_trips_through_its_json(tiny_codes):
    for key, code in tiny_codes.items():
        data = _data(code)
        assert data["manifest_version"] == MANIFEST_VERSION
        again = manifest_from_dict(data)
        assert again.to_json() == code.manifest.to_json(), key
        assert again.dims.nx == 3 and again.safety.u_min == code.manifest.safety.u_min
    q31 = manifest_from_dict(_data(tiny_codes["q31"]))
    assert q31.symbols.step_q31 == "tiny_step_q31" and q31.q31 is not None
    float32 = _data(tiny_codes["modal", "straight", True])
    assert "q31" not in float32 and "step_q31" not in float32["symbols"] and "warnings" not in float32


def test_attributes_read_what_the_json_holds(tiny_codes):
    code = tiny_codes["delta", "straight", True]
    m, data = code.manifest, _data(code)
    assert (m.name, m.dt, m.realisation, m.style, m.arithmetic) == ("tiny", 0.01, "delta", "straight", "float32")
    assert m.multiply_adds == data["multiply_adds"] > 0
    assert m.realised.F.float32_hex == data["realised"]["F"]["float32_hex"]
    A, B, C, D = m.controller.arrays()
    assert np.array_equal(A, np.array(data["controller"]["A"])) and D.shape == (3, 3)
    assert m.symbols.statuses["TINY_FAULT"] == 3 and m.symbols.macros["NX"] == "TINY_NX"


@pytest.mark.parametrize("version", [0, 1, 3, "2", 2.5, True, None])
def test_another_version_is_refused_with_one_line(tiny_codes, version):
    data = _data(tiny_codes["dense", "loops", False])
    if version is None:
        del data["manifest_version"]
    else:
        data["manifest_version"] = version
    with pytest.raises(ManifestError) as err:
        manifest_from_dict(data, "k.json")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("k.json: ") and "manifest_version" in msg


@pytest.mark.parametrize("path, value, needle", [
    (("dims", "nx"), "3", "k.json.dims.nx: expected an integer"),
    (("dims", "nx"), 3.0, "k.json.dims.nx: expected an integer"),
    (("dt",), True, "k.json.dt: expected a number"),
    (("safety", "u_min", 1), "x", "k.json.safety.u_min[1]: expected a number"),
    (("realised", "F", "float32_hex", 0), "0x0", "k.json.realised.F.float32_hex[0]: expected a list"),
    (("symbols", "statuses", "TINY_OK"), "0", "k.json.symbols.statuses.TINY_OK: expected an integer"),
    (("gamma",), "big", "k.json.gamma: expected a number"),
    (("targets",), [], "k.json.targets: expected an object"),
    (("warnings",), [1], "k.json.warnings[0]: expected a string"),
])
def test_an_ill_typed_field_is_refused_naming_it(tiny_codes, path, value, needle):
    data = _data(tiny_codes["delta", "straight", True])
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ManifestError, match="^" + needle.replace("[", r"\[").replace("]", r"\]")):
        manifest_from_dict(data, "k.json")


@pytest.mark.parametrize("path", [("name",), ("safety", "Q"), ("realised", "T"), ("symbols", "step"), ("trim", "float64")])
def test_a_missing_field_is_refused_naming_it(tiny_codes, path):
    data = _data(tiny_codes["delta", "straight", True])
    node = data
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    where = ".".join(("k.json",) + path[:-1])
    with pytest.raises(ManifestError, match=f"^{where}: missing field '{path[-1]}'$"):
        manifest_from_dict(data, "k.json")


def test_an_unknown_field_is_refused(tiny_codes):
    data = _data(tiny_codes["delta", "straight", True])
    data["safety"]["u_mid"] = [0.0]
    with pytest.raises(ManifestError, match=r"^k.json.safety: unknown field 'u_mid'$"):
        manifest_from_dict(data, "k.json")


def test_optional_and_nullable_fields():
    check_schema(None, (float, None), "x")
    check_schema({"a": 1}, {"a": int, "b?": str}, "x")
    with pytest.raises(ManifestError, match="x.b: expected a string"):
        check_schema({"a": 1, "b": None}, {"a": int, "b?": str}, "x")


def test_schema_and_dataclass_name_the_same_fields():
    """The dataclass and the schema describe one layout (checked, as the one can drift from the other)."""
    def names(cls):
        return {f.name for f in dataclasses.fields(cls)}

    assert names(Manifest) == {k.rstrip("?") for k in SCHEMA}
    hints = Manifest.__dataclass_fields__
    for key, sub in SCHEMA.items():
        key = key.rstrip("?")
        if isinstance(sub, dict) and str not in sub:
            cls = {"generator": "Generator", "dims": "Dims", "controller": "Matrices", "realised": "Realised",
                   "trim": "TrimRecord", "safety": "SafetyRecord", "symbols": "Symbols"}[key]
            assert hints[key].type == cls
            assert names(getattr(manifest_module, cls)) == {k.rstrip("?") for k in sub}


def test_read_manifest_refuses_bad_files_with_one_line(tmp_path):
    cases = {"list.json": "[1, 2]", "broken.json": '{"name": ', "latin1.json": b'{"name": "\xe9"}'}
    for fname, text in cases.items():
        path = tmp_path / fname
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        with pytest.raises(BuildError) as err:
            read_manifest(path)
        assert "\n" not in str(err.value) and str(err.value).startswith(str(path))
    with pytest.raises(BuildError, match="cannot read pygen manifest"):
        read_manifest(tmp_path / "absent.json")


def test_the_build_writes_the_manifest_it_returns_and_reads_back(tmp_path, capsys):
    spec = tiny_spec("delta", "straight", True)
    k = {"A": spec.A.tolist(), "B": spec.B.tolist(), "C": spec.C.tolist(), "D": spec.D.tolist(), "dt": spec.dt,
         "trim": spec.trim.tolist(), "u_min": spec.u_min.tolist(), "u_max": spec.u_max.tolist()}
    (tmp_path / "k.json").write_text(json.dumps(k))
    rc = main(["build", "--controller", str(tmp_path / "k.json"), "--target", "host", "--out", str(tmp_path / "o"),
               "--realisation", "delta", "--name", "tiny"])
    assert rc == 0, capsys.readouterr().err
    read = read_manifest(tmp_path / "o" / "tiny.json")
    assert read.warnings == [] and set(read.targets) == {"host"}
    assert (tmp_path / "o" / "tiny.json").read_text() == read.to_json()
    code = generate(tiny_spec("delta", "straight", True))
    assert read.realised == code.manifest.realised and read.safety == code.manifest.safety
    written = "".join((tmp_path / "o" / n).read_text() for n in sorted(("tiny.h", "tiny.c", "tiny.cdef.h")))
    assert read.source_sha256 == hashlib.sha256(written.encode()).hexdigest()


def test_the_core_json_reader_raises_the_callers_error(tmp_path):
    """pygen.core.jsonfile.read_json_object: one reader, each caller's error family."""
    path = tmp_path / "x.json"
    path.write_text('{"a": [1, 2, 3]}')
    assert read_json_object(path, 100, "thing", "100 B") == {"a": [1, 2, 3]}
    with pytest.raises(ConfigError, match=r"larger than 10 B; not a thing$"):
        read_json_object(path, 10, "thing", "10 B")
    with pytest.raises(BuildError, match=r"larger than 10 B; not a thing$") as err:
        read_json_object(path, 10, "thing", "10 B", BuildError)
    assert not isinstance(err.value, ConfigError)
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(BuildError, match="nested too deeply"):
        read_json_object(path, 1 << 20, "thing", "1 MB", BuildError)


def test_json_finite_replaces_every_non_finite_float_and_keeps_the_rest():
    """The one helper the design summary and the metrics use to make JSON of infinities and NaN."""
    value = {"a": float("inf"), "b": [1.5, float("nan"), (-float("inf"), 2)], "c": {"d": np.float64("nan")},
             "e": "inf", "f": True, "g": None}
    out = json_finite(value)
    assert out == {"a": None, "b": [1.5, None, [None, 2]], "c": {"d": None}, "e": "inf", "f": True, "g": None}
    json.dumps(out, allow_nan=False)  # would raise on any infinity or NaN left
