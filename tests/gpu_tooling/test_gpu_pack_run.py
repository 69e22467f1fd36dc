"""experiments/gpu/pack_run.py: a whole run (full checkpoint) cut into pieces, brought back over
two "calls" (two folders), joined here and resumed; a missing or altered piece is refused by name;
`stage` spreads the pieces over carry folders under a size limit."""

import json
import sys
from pathlib import Path

import pytest
from conftest import TINY_TRAIN

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "experiments" / "gpu"))
import pack_run  # noqa: E402

sys.path.pop(0)


def test_pack_join_resume(tmp_path, capsys):
    from dexplore.cli import train as train_cli

    run = tmp_path / "gpu" / "rse_x"
    assert train_cli.main(TINY_TRAIN + ["--iterations", "2", "--run-dir", str(run), "--no-evaluate"]) == 0
    ckpt = run / "checkpoints" / (run / "checkpoints" / "latest").read_text().strip()
    chunk = ckpt.stat().st_size / (1 << 20) / 3.5  # about four pieces
    work = tmp_path / "gpu" / "pack"
    # two calls on the GPU machine: pieces 0-1, then the rest (the tar is cut once)
    assert pack_run.main(["pack", str(run), str(work), "--chunk-mib", str(chunk), "--copy-to",
                          str(tmp_path / "call1"), "--parts", "0-1"]) == 0
    manifest = json.loads((work / "rse_x.manifest.json").read_text())
    n = len(manifest["pieces"])
    assert n >= 4 and manifest["checkpoint"] == ckpt.name
    mtime = (work / "rse_x.tar.00").stat().st_mtime_ns
    assert pack_run.main(["pack", str(run), str(work), "--chunk-mib", str(chunk), "--copy-to",
                          str(tmp_path / "call2"), "--parts", "2-"]) == 0
    assert (work / "rse_x.tar.00").stat().st_mtime_ns == mtime  # reused, not cut again
    assert sorted(p.name for p in (tmp_path / "call2").iterdir()) == (
        ["rse_x.manifest.json"] + [f"rse_x.tar.{i:02d}" for i in range(2, n)])

    # one piece missing, one altered: refused by name, nothing unpacked
    back = tmp_path / "here" / "rse_x"
    with pytest.raises(pack_run.PackError, match=r"piece rse_x.tar.02 is missing"):
        pack_run.join([tmp_path / "call1"], back)
    (tmp_path / "bad").mkdir()
    for f in (tmp_path / "call2").iterdir():
        (tmp_path / "bad" / f.name).write_bytes(f.read_bytes())
    last = tmp_path / "bad" / f"rse_x.tar.{n - 1:02d}"
    last.write_bytes(last.read_bytes()[:-1])
    with pytest.raises(pack_run.PackError, match=rf"rse_x.tar.{n - 1:02d}: .* cut short or altered"):
        pack_run.join([tmp_path / "call1", tmp_path / "bad"], back)
    assert not back.exists()

    # both calls' pieces: the same checkpoint, byte for byte, and the run resumes from it
    assert pack_run.main(["join", str(tmp_path / "call1"), str(tmp_path / "call2"), "--into", str(back)]) == 0
    assert (back / "checkpoints" / ckpt.name).read_bytes() == ckpt.read_bytes()
    assert (back / "metrics.jsonl").read_text() == (run / "metrics.jsonl").read_text()
    with pytest.raises(pack_run.PackError, match=r"exists and is not empty"):
        pack_run.join([tmp_path / "call1", tmp_path / "call2"], back)
    assert train_cli.main(["--resume", str(back), "--iterations", "3", "--no-evaluate"]) == 0
    lines = [json.loads(x) for x in (back / "metrics.jsonl").read_text().splitlines()]
    assert [x["iteration"] for x in lines] == [1, 2, 3] and lines[2].get("resumed") == 1.0

    # stage: the pieces over carry folders of at most 2 pieces each, a manifest in every folder
    placed = pack_run.stage(back, [tmp_path / "c1", tmp_path / "c2", tmp_path / "c3"], limit_mib=2 * chunk,
                            chunk_mib=chunk)
    assert all(names[0].endswith(".manifest.json") for names in placed)
    assert sum(len(names) - 1 for names in placed) >= 4 and all(len(names) - 1 <= 2 for names in placed)
    again = tmp_path / "again"
    pack_run.join([tmp_path / "c1", tmp_path / "c2", tmp_path / "c3"], again)
    newest = (back / "checkpoints" / "latest").read_text().strip()
    assert (again / "checkpoints" / newest).read_bytes() == (back / "checkpoints" / newest).read_bytes()
    with pytest.raises(pack_run.PackError, match=r"need \d folders of"):
        pack_run.stage(back, [tmp_path / "d1"], limit_mib=chunk, chunk_mib=chunk)
    # bad input
    assert pack_run.main(["pack", str(tmp_path / "nowhere"), str(work)]) == 2
    assert "checkpoints/latest: not found" in capsys.readouterr().err
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "rse_x.manifest.json").write_text("{not json")
    with pytest.raises(pack_run.PackError, match=r"broken/rse_x.manifest.json: not a manifest of pack_run.py"):
        pack_run.join([tmp_path / "broken"], tmp_path / "none")
    with pytest.raises(pack_run.PackError, match=r"--parts '9-': the run has pieces 0-"):
        pack_run.parse_parts("9-", 4)
