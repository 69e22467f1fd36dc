"""experiments/bench_train.py on the CPU at 2 worlds: the three rates come out positive, `--sim`
solver overrides reach the world and are recorded in the JSON row, a bad one is refused by name.
`--policy` times a trained policy and refuses one of another observation layout. (The figures
themselves are GPU measurements; this checks the script runs as the plan calls it.)"""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "experiments" / "bench_train.py"


def test_bench_train_runs_with_solver_overrides(tmp_path):
    out = tmp_path / "bt.json"
    r = subprocess.run([sys.executable, str(SCRIPT), "--device", "cpu", "--worlds", "2", "--steps", "2",
                        "--iterations", "1", "--rollout-steps", "4", "--sim", "iterations=5", "ls_iterations=5",
                        "--out", str(out)], capture_output=True, text=True, timeout=900, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "solver overrides {'iterations': 5, 'ls_iterations': 5}" in r.stdout
    (row,) = json.loads(out.read_text())
    assert row["sim_overrides"] == {"iterations": 5, "ls_iterations": 5} and row["worlds"] == 2
    for k in ("bare_env_steps_per_s", "env_env_steps_per_s", "train_env_steps_per_s"):
        assert row[k] > 0, k
    bad = subprocess.run([sys.executable, str(SCRIPT), "--device", "cpu", "--sim", "substeps=3"],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert bad.returncode == 2 and "bench_train.py: error: --sim 'substeps=3'" in bad.stderr
    assert not (tmp_path / "bench_train.json").exists()  # refused before anything ran or was written


def test_bench_train_times_a_trained_policy_and_refuses_a_foreign_one(tmp_path):
    # --policy: a policy-only file, as a GPU run's run.tgz holds, drives the env side, the
    # recorded trajectory and the learner's start; the row names it. Everything runs in
    # subprocesses, as a user's commands would, and leaves this process as it was.
    run, slim, bad = tmp_path / "run", tmp_path / "slim", tmp_path / "foreign.pt"
    r = subprocess.run([sys.executable, "-m", "dexplore.cli.train", "--preset", "quickstart", "--world-count", "2",
                        "--max-sequences", "1", "--iterations", "1", "--no-evaluate", "--ppo.num-steps-per-env", "4",
                        "--run-dir", str(run)], capture_output=True, text=True, timeout=900, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    # the policy alone, as training.sh packs it, and a copy cut to 5 observations fewer (actor and normalizer)
    prep = f"""
import shutil
from pathlib import Path
from dexplore.learn.policy_file import export_policy
from dexplore.learn import load_checkpoint, save_checkpoint
from dexplore.learn.checkpoint import latest_checkpoint, write_latest
run, slim, bad = Path({str(run)!r}), Path({str(slim)!r}), Path({str(bad)!r})
(slim / "checkpoints").mkdir(parents=True)
export_policy(latest_checkpoint(run / "checkpoints"), slim / "checkpoints" / "policy.pt")
write_latest(slim / "checkpoints", "policy.pt")
shutil.copy(run / "train_config.json", slim / "train_config.json")
ck = load_checkpoint(slim / "checkpoints" / "policy.pt")
ck["model"]["actor.0.weight"] = ck["model"]["actor.0.weight"][:, :-5].clone()
ck["normalizer"] = {{k: v[:-5].clone() if v.ndim else v for k, v in ck["normalizer"].items()}}
save_checkpoint(bad, ck)
"""
    r = subprocess.run([sys.executable, "-c", prep], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "late.json"
    r = subprocess.run([sys.executable, str(SCRIPT), "--device", "cpu", "--worlds", "2", "--steps", "2",
                        "--iterations", "1", "--rollout-steps", "4", "--policy", str(slim), "--policy-warmup", "3",
                        "--out", str(out)], capture_output=True, text=True, timeout=900, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "(iteration 1), 3 warm-up steps" in r.stdout
    (row,) = json.loads(out.read_text())
    assert row["policy"] == {"checkpoint": str(slim / "checkpoints" / "policy.pt"), "iteration": 1, "warmup_steps": 3}
    for k in ("bare_env_steps_per_s", "env_env_steps_per_s", "train_env_steps_per_s"):
        assert row[k] > 0, k
    # a policy of another observation layout is refused, naming the file and both sizes
    r = subprocess.run([sys.executable, str(SCRIPT), "--device", "cpu", "--worlds", "2", "--steps", "2",
                        "--iterations", "1", "--policy", str(bad), "--out", str(tmp_path / "x.json")],
                       capture_output=True, text=True, timeout=900, cwd=REPO)
    assert r.returncode == 2 and f"bench_train.py: error: {bad}: the policy takes {row['obs_dim'] - 5} observations" in r.stderr
    assert not (tmp_path / "x.json").exists()
    # profile_step.py and measure_capacity.py take the same --policy (bench_train's set-up):
    # the policy drives their worlds and is named in their JSON; a foreign one is refused by name
    for script, extra in (("profile_step.py", ["--steps", "1"]), ("measure_capacity.py", ["--steps", "2"])):
        out = tmp_path / f"{script}.json"
        r = subprocess.run([sys.executable, str(REPO / "experiments" / script), "--device", "cpu", "--worlds", "2",
                            *extra, "--policy", str(slim), "--policy-warmup", "2", "--out", str(out)],
                           capture_output=True, text=True, timeout=900, cwd=REPO)
        assert r.returncode == 0, r.stderr[-2000:]
        res = json.loads(out.read_text())
        assert res["policy"] == {"checkpoint": str(slim / "checkpoints" / "policy.pt"), "iteration": 1,
                                 "warmup_steps": 2}, script
        r = subprocess.run([sys.executable, str(REPO / "experiments" / script), "--device", "cpu", "--worlds", "2",
                            *extra, "--policy", str(bad), "--out", str(tmp_path / "y.json")],
                           capture_output=True, text=True, timeout=900, cwd=REPO)
        assert r.returncode == 2 and f"{script}: error: {bad}: the policy takes {row['obs_dim'] - 5} observations" in r.stderr
        assert not (tmp_path / "y.json").exists()
    missing = subprocess.run([sys.executable, str(SCRIPT), "--device", "cpu", "--policy", str(tmp_path / "none")],
                             capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert missing.returncode == 2 and "bench_train.py: error: --policy " in missing.stderr
    assert "no such run folder or checkpoint" in missing.stderr
