"""experiments/gpu/collect.sh: the files one GPU training call brings back go into a results
folder (large ones gzipped, byte for byte) and the run's policy folder is unpacked outside it;
a missing file or an unreadable run.tgz stops it with a message naming the file. The CPU
evaluation step is skipped here (REPEATS=0): `dexplore-eval --repeats` has its own tests."""

from __future__ import annotations

import gzip
import json
import subprocess
import tarfile
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "gpu" / "collect.sh"
FILES = ("metrics.jsonl", "scopes.pt", "summary.json", "table1.md", "train.csv", "test.csv", "train.log")


def _brought_back(root: Path, mode: str) -> dict[str, bytes]:
    """A folder laid out as training.sh's $OUT/$MODE, read-only as the run tool returns it."""
    d = root / mode
    d.mkdir(parents=True)
    content = {f: f"{f} of {mode}\n".encode() for f in FILES}
    content["metrics.jsonl"] = b"".join(json.dumps({"iteration": i}).encode() + b"\n" for i in range(3))
    content["scopes.pt"] = bytes(range(256)) * 4
    for f, b in content.items():
        (d / f).write_bytes(b)
    slim = root / "slim"
    (slim / "checkpoints").mkdir(parents=True)
    (slim / "checkpoints" / "policy.pt").write_bytes(b"policy")
    (slim / "train_config.json").write_text("{}")
    with tarfile.open(d / "run.tgz", "w:gz") as tar:
        for p in sorted(slim.rglob("*")):
            tar.add(p, arcname=str(p.relative_to(slim)), recursive=False)
    for p in d.iterdir():
        p.chmod(0o444)
    return content


def _collect(*args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin", "REPEATS": "0", **env})


def test_collect_keeps_every_file_and_unpacks_the_run(tmp_path):
    content = _brought_back(tmp_path / "files", "rse_x")
    res = _collect(str(tmp_path / "files"), "rse_x", str(tmp_path / "results"), str(tmp_path / "runs"))
    assert res.returncode == 0, res.stderr
    dst = tmp_path / "results" / "rse_x"
    for f in ("metrics.jsonl", "scopes.pt"):
        assert not (dst / f).exists()
        assert gzip.decompress((dst / f"{f}.gz").read_bytes()) == content[f]
    for f in FILES[2:]:
        assert (dst / f).read_bytes() == content[f]
    run = tmp_path / "runs" / "rse_x"
    assert (run / "checkpoints" / "policy.pt").read_bytes() == b"policy"
    assert (run / "metrics.jsonl").read_bytes() == content["metrics.jsonl"]  # for dexplore-plot
    # a second collection of the same call replaces the first
    assert _collect(str(tmp_path / "files"), "rse_x", str(tmp_path / "results"), str(tmp_path / "runs")).returncode == 0


def test_collect_names_a_missing_file(tmp_path):
    _brought_back(tmp_path / "files", "norse")
    (tmp_path / "files" / "norse").chmod(0o755)
    (tmp_path / "files" / "norse" / "run.tgz").unlink()
    res = _collect(str(tmp_path / "files"), "norse", str(tmp_path / "results"), str(tmp_path / "runs"))
    assert res.returncode == 1
    assert "norse/run.tgz is missing" in res.stderr
    assert not (tmp_path / "results" / "norse").exists()


def test_collect_names_a_truncated_run_archive_and_keeps_the_rest(tmp_path):
    content = _brought_back(tmp_path / "files", "rse_y")
    tgz = tmp_path / "files" / "rse_y" / "run.tgz"
    tgz.chmod(0o644)
    tgz.write_bytes(tgz.read_bytes()[:20])
    res = _collect(str(tmp_path / "files"), "rse_y", str(tmp_path / "results"), str(tmp_path / "runs"))
    assert res.returncode == 1
    assert "rse_y/run.tgz is not a readable .tgz" in res.stderr
    assert (tmp_path / "results" / "rse_y" / "summary.json").read_bytes() == content["summary.json"]


def test_collect_without_arguments_prints_its_usage():
    res = _collect()
    assert res.returncode == 2 and "usage: collect.sh" in res.stderr


def test_collect_as_keeps_a_resumed_call_beside_the_first(tmp_path):
    # a RESUME=1 call brings its files back under the same mode as the run's first call
    first = _brought_back(tmp_path / "call1", "rse_r")
    resumed = _brought_back(tmp_path / "call2", "rse_r")
    (tmp_path / "call2" / "rse_r").chmod(0o755)
    (tmp_path / "call2" / "rse_r" / "summary.json").chmod(0o644)
    (tmp_path / "call2" / "rse_r" / "summary.json").write_bytes(b"resumed summary\n")
    results, runs = tmp_path / "results", tmp_path / "runs"
    assert _collect(str(tmp_path / "call1"), "rse_r", str(results), str(runs)).returncode == 0
    res = _collect(str(tmp_path / "call2"), "rse_r", str(results), str(runs), AS="rse_r_840")
    assert res.returncode == 0, res.stderr
    assert "rse_r_840 written" in res.stdout
    assert (results / "rse_r" / "summary.json").read_bytes() == first["summary.json"]
    assert (results / "rse_r_840" / "summary.json").read_bytes() == b"resumed summary\n"
    assert (runs / "rse_r_840" / "checkpoints" / "policy.pt").is_file() and (runs / "rse_r").is_dir()
    assert resumed["train.log"] == (results / "rse_r_840" / "train.log").read_bytes()
    bad = _collect(str(tmp_path / "call2"), "rse_r", str(results), str(runs), AS="../x")
    assert bad.returncode == 2 and "AS must be a plain folder name" in bad.stderr
