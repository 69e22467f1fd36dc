"""experiments/gpu/setup.sh on this machine (SETUP_ROOT in a temp folder, a tiny stand-in
bundle): it unpacks three parts into site/, and when a part is missing or the bundle is broken
`source` returns 1 with a line saying to start from call 1, without ending the caller's shell
(the line reaches `tail`) and without leaving a half-unpacked site/ behind."""

import shutil
import subprocess
import tarfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SETUP = REPO / "experiments" / "gpu" / "setup.sh"

pytestmark = pytest.mark.skipif(shutil.which("bash") is None or shutil.which("xz") is None,
                                reason="needs bash and xz")


def _source(cwd: Path, root: Path) -> subprocess.CompletedProcess:
    # as the device calls do: the log redirected, then `tail` in the same shell
    script = (f"export SETUP_ROOT={root}; source {SETUP} > {root}/setup.log 2>&1; echo rc=$?; "
              f"tail -3 {root}/setup.log; echo \"PYTHONPATH=$PYTHONPATH\"")
    return subprocess.run(["bash", "-c", script], cwd=cwd, capture_output=True, text=True, timeout=120)


def _bundle(tmp: Path) -> bytes:
    src = tmp / "src"
    (src / "warp").mkdir(parents=True)
    (src / "warp" / "__init__.py").write_text("version = 'stand-in'\n" + "# padding\n" * 2000)
    with tarfile.open(tmp / "bundle.tar", "w") as t:
        t.add(src / "warp", arcname="warp")
    subprocess.run(["xz", "-9", str(tmp / "bundle.tar")], check=True)
    return (tmp / "bundle.tar.xz").read_bytes()


def test_setup_unpacks_three_parts_and_fails_cleanly(tmp_path):
    data = _bundle(tmp_path)
    k = len(data) // 3
    parts = [data[:k], data[k:2 * k], data[2 * k:]]
    cwd, root = tmp_path / "repo", tmp_path / "root"
    (cwd / ".gpu3").mkdir(parents=True)
    (root / "b").mkdir(parents=True)
    (cwd / ".gpu3" / "part3").write_bytes(parts[2])

    # a fresh machine (calls 1 and 2 missed): rc 1, the reason printed, the shell goes on
    r = _source(cwd, root)
    assert "rc=1" in r.stdout and "lacks part1 or part2" in r.stdout and "start again from call 1" in r.stdout
    assert not (root / "site" / "warp").exists()

    # a part of another bundle: rc 1, nothing half-unpacked is left to be taken for a good one
    (root / "b" / "part1").write_bytes(parts[0])
    (root / "b" / "part2").write_bytes(b"not this bundle" * 100)
    r = _source(cwd, root)
    assert "rc=1" in r.stdout and "did not unpack" in r.stdout
    assert not (root / "site").exists()

    # the three parts: unpacked once, PYTHONPATH set for the caller
    (root / "b" / "part2").write_bytes(parts[1])
    r = _source(cwd, root)
    assert "rc=0" in r.stdout and "setup: warp cache 0 modules" in r.stdout, r.stdout + r.stderr
    assert "stand-in" in (root / "site" / "warp" / "__init__.py").read_text()
    assert f"PYTHONPATH={root}/site:{root}/shim:{cwd}" in r.stdout
    assert (root / "shim" / "sitecustomize.py").is_file()
    # a later call finds site/ unpacked and does not need the parts again
    for p in ("part1", "part2"):
        (root / "b" / p).unlink()
    r = _source(cwd, root)
    assert "rc=0" in r.stdout
