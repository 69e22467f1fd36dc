"""Every field of a reference file is checked: each corruption of a valid file fails at load
with one line naming the file and the field, in the library and in the commands."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.data import Reference, ReferenceError, load_reference

T = 6
OBJECT = "sphere"  # a library object, so the bundled library accepts the file as it is


def valid_fields() -> dict[str, np.ndarray]:
    """The keys of a valid reference file, as save_reference writes them."""
    rng = np.random.default_rng(0)
    return dict(
        version=np.int64(1), name=np.str_("seq"), side=np.str_("right"), fps=np.float64(30.0),
        object_id=np.str_(OBJECT), meta=np.str_('{"split": "train"}'),
        keypoints=(rng.normal(size=(T, 21, 3)) * 0.1).astype(np.float32),
        joint_rotations=Rotation.random(T * 16, random_state=1).as_quat().reshape(T, 16, 4).astype(np.float32),
        object_pos=(rng.normal(size=(T, 3)) * 0.1).astype(np.float32),
        object_quat=Rotation.random(T, random_state=2).as_quat().astype(np.float32),
    )


def _array_cases(key: str) -> dict[str, object]:
    a = valid_fields()[key]
    nan = a.copy()
    nan.flat[5] = np.nan
    return {
        "numeric strings": a.astype(str),  # "0.1" parses as a float but is not one
        "object array": a.astype(object),
        "bool": a > 0,
        "complex": a.astype(np.complex64),
        "scalar": np.float32(0.5),
        "no frame axis": a[0],
        "extra axis": a[..., None],
        "wrong last axis": np.concatenate([a, a[..., :1]], axis=-1),
        "NaN": nan,
        "missing": None,
    }


CASES = {
    # field: {case: replacement (None: the key is left out)}
    "version": {"float": np.float64(1.0), "numeric string": np.str_("1"), "as array": np.array([1]),
                "bool": np.bool_(True), "object array": np.array([1], dtype=object), "unsupported": np.int64(2),
                "missing": None},
    "name": {"int": np.int64(5), "as array": np.array(["a", "b"]), "empty": np.str_(""), "bytes": np.bytes_(b"seq"),
             "missing": None},
    "side": {"unknown": np.str_("middle"), "int": np.int64(0), "as array": np.array(["right"]), "missing": None},
    "fps": {"numeric string": np.str_("30"), "numeric string array": np.array(["30"]), "as array": np.array([30.0]),
            "NaN": np.float64(np.nan), "Inf": np.float64(np.inf), "zero": np.float64(0.0), "bool": np.bool_(True),
            "complex": np.complex128(30), "missing": None},
    "object_id": {"int": np.int64(3), "as array": np.array([OBJECT]), "empty": np.str_(""),
                  "unknown": np.str_("teapot"), "missing": None},
    "meta": {"a list": np.str_("[1, 2]"), "a number": np.str_("3"), "not JSON": np.str_("{split"),
             "int": np.int64(0), "as array": np.array(["{}", "{}"])},
    **{key: _array_cases(key) for key in ("keypoints", "joint_rotations", "object_pos", "object_quat")},
}
PARAMS = [pytest.param(field, case, id=f"{field}-{case}") for field in CASES for case in CASES[field]]


def write_corrupted(path, field: str, case: str):
    fields = valid_fields()
    value = CASES[field][case]
    if value is None:
        del fields[field]
    else:
        fields[field] = value
    np.savez(path, **fields)
    return path


def _one_line_naming(message: str, path, field: str) -> None:
    assert "\n" not in message and "Traceback" not in message, message
    assert str(path) in message and field in message, message


def test_the_valid_file_loads(tmp_path):
    np.savez(tmp_path / "ok.npz", **valid_fields())
    ref = load_reference(tmp_path / "ok.npz")
    assert (ref.name, ref.side, ref.fps, ref.object_id, ref.meta, ref.num_frames) == (
        "seq", "right", 30.0, OBJECT, {"split": "train"}, T)
    # other real dtypes of the arrays are taken (converted), as is an integer fps
    fields = valid_fields()
    fields.update(keypoints=fields["keypoints"].astype(np.float64), fps=np.int32(30))
    np.savez(tmp_path / "f64.npz", **fields)
    ref = load_reference(tmp_path / "f64.npz")
    assert ref.keypoints.dtype == np.float32 and ref.fps == 30.0


@pytest.mark.parametrize("field, case", PARAMS)
def test_each_corrupted_field_fails_naming_file_and_field(tmp_path, field, case):
    path = write_corrupted(tmp_path / "bad.npz", field, case)
    with pytest.raises(ReferenceError) as info:
        load_reference(path)
    _one_line_naming(str(info.value), path, field)


def test_an_unknown_key_is_refused(tmp_path):
    np.savez(tmp_path / "extra.npz", **valid_fields(), object_quats=valid_fields()["object_quat"])
    with pytest.raises(ReferenceError, match=r"extra.npz: unknown keys \['object_quats'\]"):
        load_reference(tmp_path / "extra.npz")


def test_the_constructor_checks_types_too():
    f = valid_fields()
    arrays = {k: f[k] for k in ("keypoints", "joint_rotations", "object_pos", "object_quat")}
    ok = dict(name="seq", object_id=OBJECT, fps=30.0, **arrays)
    Reference(**ok)
    for change, field in [(dict(fps="30"), "fps"), (dict(fps=True), "fps"), (dict(side=1), "side"),
                          (dict(meta=[1]), "meta"), (dict(name=5), "name"),
                          (dict(keypoints=arrays["keypoints"].astype(str)), "keypoints"),
                          (dict(object_pos=[[0.0, 0.0]] * T + [[0.0]]), "object_pos")]:
        with pytest.raises(ReferenceError, match=field):
            Reference(**{**ok, **change})


@pytest.mark.parametrize("field, case", PARAMS)
def test_dexplore_info_prints_one_line(tmp_path, capsys, field, case):
    from dexplore.cli import info

    np.savez(tmp_path / "good.npz", **valid_fields())
    bad = write_corrupted(tmp_path / "bad.npz", field, case)
    assert info.main(["--corpus", str(tmp_path)]) == 2
    out = capsys.readouterr()
    assert out.out == ""
    assert out.err.startswith("dexplore-info: error: ") and out.err.count("\n") == 1, out.err
    _one_line_naming(out.err.rstrip("\n"), bad, field)


@pytest.mark.parametrize("prog, module, extra", [
    ("dexplore-info", "dexplore.cli.info", []),
    ("dexplore-train", "dexplore.cli.train", ["--preset", "quickstart", "--device", "cpu"]),
])
def test_the_commands_exit_with_one_line_and_no_traceback(tmp_path, prog, module, extra):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    np.savez(corpus / "a_good.npz", **valid_fields())
    bad = write_corrupted(corpus / "b_bad.npz", "keypoints", "numeric strings")
    run = subprocess.run([sys.executable, "-m", module, "--corpus", str(corpus), *extra,
                          *(["--run-dir", str(tmp_path / "run")] if prog == "dexplore-train" else [])],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 2, run.stderr[-2000:]
    # progress lines ("dexplore-train: loading ...") may come first; the error is one line
    lines = [line for line in run.stderr.splitlines() if line.startswith(f"{prog}: error")]
    assert "Traceback" not in run.stderr and len(lines) == 1, run.stderr[-2000:]
    assert run.stderr.rstrip("\n").splitlines()[-1] == lines[0]  # and the last thing said
    assert lines[0].startswith(f"{prog}: error: {bad}: ") and "keypoints" in lines[0], lines[0]
    assert not (tmp_path / "run").exists()  # refused before any run folder is written
