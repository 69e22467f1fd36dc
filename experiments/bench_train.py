"""End-to-end throughput of training, side by side with the bare simulation of the same world.

For each world count: builds the training env (Inspire by default, the bundled corpus) and
measures, in one run on one device,

- ``bare``: the env's own Newton model stepped by bare ``SolverMuJoCo.step`` substeps in a
  captured CUDA graph (no kernels of ours, no learner): the simulator's ceiling. So that both
  sides simulate the same contacts, bare replays the env's own trajectory: before each of its
  steps it loads the state (joint positions, velocities, MuJoCo's warm start) and the PD
  targets the env had after one of its steps, recorded beforehand (a few memcpys per step,
  counted). ``bare_hold`` (the simulator holding its last targets from the last state, fewer
  moving contacts) is reported too;
- ``env``: ``DexploreEnv.step`` with actions from a fixed random tensor (world + all our
  kernels + resets, one graph);
- ``train``: full PPO iterations (policy inference, env steps, GAE, updates), as
  env-steps per second of wall time, and as PPO updates per second: with ``--rollout-steps
  24 12 8`` once per rollout length, since a shorter rollout makes more updates in the same time;

and prints a table (env-steps/s = control steps x worlds per second) with the ratios, and
writes JSON. ``--sim KEY=VALUE ...`` changes solver settings (`SimConfig` fields) for all three
sides, e.g. to time fewer solver iterations (the rows record them).

``--policy RUN`` (a run folder or a checkpoint, full or policy-only as a GPU run's ``run.tgz``
holds) times the regime of late training instead of a fresh policy's first iterations. A fresh
policy's episodes end after a few steps, with few contacts. A trained one holds objects, and
contacts multiply. On an H200 (2026-12-13), 5/5 solver iterations were 1.22x faster in the first iterations
but only 3-14 % faster over a 420-s run. With ``--policy``:

- the env side and the recorded trajectory that bare replays take the trained policy's
  deterministic actions on the env's observations, so the ``env`` rate includes its inference;
- training starts from its actor, action std and observation normalizer (the critic is fresh
  for a policy-only file);
- ``--policy-warmup`` policy steps (default 50) first carry the worlds into their episodes.

The network and the env must match the checkpoint's (observation and action sizes); a mismatch is
refused naming the file. The run's RSE envelopes are not loaded: they start at ``kappa_init``.
Example::

    python experiments/bench_train.py --device cuda:0 --worlds 4096 --out bench_train.json
    python experiments/bench_train.py --device cuda:0 --sim iterations=5 ls_iterations=5 --out it5.json
    python experiments/bench_train.py --device cuda:0 --policy /tmp/dexplore_runs/rse_it5_s1_840 --out late.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser, fail  # noqa: E402
from dexplore.data.corpus import load_corpus  # noqa: E402
from dexplore.env import DexploreEnv, EnvConfig  # noqa: E402
from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig  # noqa: E402
from dexplore.sim.config import SET_BY_CALLER, SimConfig, SimConfigError, parse_overrides  # noqa: E402


def _sync(device):
    wp.synchronize_device(device)
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _rate(env, run, steps: int) -> float:
    """env-steps/s of ``run(i)`` (one control step of every world) over ``steps`` calls, after
    3 warm-up calls (graph capture, first launches), timed between device syncs."""
    for i in range(3):
        run(i)
    _sync(env.device)
    t0 = time.perf_counter()
    for i in range(steps):
        run(i)
    _sync(env.device)
    return steps * env.num_envs / (time.perf_counter() - t0)


def bare_stepper(env):
    """One control step of bare ``SolverMuJoCo.step`` substeps on the env's own model (one graph
    on CUDA; the result ends in ``world.state`` for an even substep count)."""
    w = env.world
    cfg = w.cfg
    s0, s1 = w.state, w._state_1

    def sim():
        a, b = s0, s1
        for _ in range(cfg.substeps):
            w.solver.step(a, b, w.control, None, cfg.physics_dt)
            a, b = b, a

    if not cfg.device.startswith("cuda"):
        return sim
    sim()
    with wp.ScopedCapture(device=cfg.device) as cap:
        sim()
    graph = cap.graph
    return lambda: wp.capture_launch(graph)


def bare_rate(env, steps: int) -> float:
    """Bare substeps holding the last PD targets from the last state (the still-hand rate)."""
    step = bare_stepper(env)
    return _rate(env, lambda i: step(), steps)


def record_trajectory(env, steps: int, action=None) -> list[tuple]:
    """(joint_q, joint_qd, qacc_warmstart, joint_target_q) after each of ``steps`` env steps with
    random actions, or ``action()``'s (the states and targets the bare replay starts its steps from)."""
    gen = torch.Generator(device=env.device).manual_seed(1)
    w, traj = env.world, []
    for _ in range(steps):
        if action is not None:
            env.step(action())
        else:
            env.step(torch.rand(env.num_envs, env.num_actions, device=env.device, generator=gen) * 2 - 1)
        traj.append(tuple(wp.clone(a) for a in (w.state.joint_q, w.state.joint_qd,
                                                 w.solver.mjw_data.qacc_warmstart, w.control.joint_target_q)))
    _sync(env.device)
    return traj


def bare_replay_rate(env, traj: list[tuple]) -> float:
    """Bare solver substeps (one graph) from each recorded state and its targets."""
    w = env.world
    dst = (w.state.joint_q, w.state.joint_qd, w.solver.mjw_data.qacc_warmstart, w.control.joint_target_q)
    step = bare_stepper(env)

    def run(i):
        for d, src in zip(dst, traj[i % len(traj)]):
            wp.copy(d, src)
        step()

    return _rate(env, run, len(traj))


def env_rate(env, steps: int, action=None) -> float:
    """env-steps/s of ``env.step``: actions from a fixed random tensor, or ``action()`` (a trained
    policy on the env's current observations; its inference is then timed too)."""
    if action is not None:
        return _rate(env, lambda i: env.step(action()), steps)
    gen = torch.Generator(device=env.device).manual_seed(0)
    acts = torch.rand(16, env.num_envs, env.num_actions, device=env.device, generator=gen) * 2 - 1
    return _rate(env, lambda i: env.step(acts[i % 16]), steps)


class TrainedPolicy:
    """A trained policy for ``--policy``: the checkpoint's actor, action std and observation
    normalizer (``load_policy``'s checkpoint formats, read once), checked against each env by
    ``bind``."""

    def __init__(self, path, device: str, prog: str = "bench_train.py"):
        from dexplore.learn.policy_file import load_policy
        from dexplore.learn.run_folder import resolve_run
        from dexplore.learn import CheckpointError
        from dexplore.learn.errors import RunFolderError
        from dexplore.learn.train_config import PresetError

        self.prog = prog
        target = Path(path)
        try:
            ckpt = target if target.is_file() else resolve_run(target)[1]
            self.act, ck = load_policy(ckpt, device)
            sd, ppo = ck["model"], ck["config"]["ppo"]
            self.num_obs, self.num_actions = sd["actor.0.weight"].shape[1], sd["log_std"].shape[0]
        except (CheckpointError, RunFolderError, PresetError) as e:  # each names the file and the problem
            fail(prog, str(e))
        self.path, self.iteration = str(ckpt), ck.get("iteration")
        self.model = {k: v for k, v in sd.items() if not k.startswith("critic.")}
        self.normalizer_state = ck["normalizer"]
        self.network = {k: tuple(ppo[k]) if isinstance(ppo[k], list) else ppo[k]
                        for k in ("actor_hidden_dims", "critic_hidden_dims", "activation", "normalize_observations")}
        self.obs = None

    def bind(self, env) -> None:
        """Act on ``env``'s observation buffer (zero-copy); refused when the sizes differ."""
        if (self.num_obs, self.num_actions) != (env.num_obs, env.num_actions):
            fail(self.prog, f"{self.path}: the policy takes {self.num_obs} observations and gives {self.num_actions} "
                 f"actions, the env has {env.num_obs} and {env.num_actions} (another hand or observation layout?)")
        self.obs = wp.to_torch(env.obs)

    def action(self) -> torch.Tensor:
        """The policy's deterministic action on the bound env's current observations."""
        return self.act(self.obs)

    def load_into(self, runner) -> None:
        """Start ``runner``'s learner from this policy (actor, std, normalizer; its critic stays)."""
        missing, unexpected = runner.actor_critic.load_state_dict(self.model, strict=False)
        if unexpected or any(not k.startswith("critic.") for k in missing):
            fail(self.prog, f"{self.path}: the policy does not fit the learner's network")
        runner.normalizer.load_state_dict(self.normalizer_state)


def add_env_arguments(p: argparse.ArgumentParser) -> None:
    """The options every env benchmark shares (this script's, ``profile_step.py``'s and
    ``measure_capacity.py``'s): device, hand, substeps, solver overrides and ``--policy``."""
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--hand", default="inspire")
    p.add_argument("--substeps", type=int, default=4)
    p.add_argument("--sim", nargs="*", default=[], metavar="KEY=VALUE",
                   help="SimConfig overrides (not world_count/device/substeps/seed)")
    p.add_argument("--policy", default=None, metavar="RUN",
                   help="a trained run or checkpoint: the late-training regime (see bench_train.py's doc)")
    p.add_argument("--policy-warmup", type=int, default=50,
                   help="with --policy: untimed policy steps before anything is measured")


def read_env_arguments(a: argparse.Namespace, prog: str) -> tuple[dict, "TrainedPolicy | None"]:
    """(SimConfig overrides, the ``--policy`` read once) of ``add_env_arguments``' options,
    checked before any env is built: a bad value exits in one line starting with ``prog``."""
    if a.policy is not None and not Path(a.policy).exists():
        fail(prog, f"--policy {a.policy}: no such run folder or checkpoint")
    if a.policy_warmup < 0:
        fail(prog, f"--policy-warmup must be >= 0, got {a.policy_warmup}")
    try:
        overrides = parse_overrides(a.sim, fixed=SET_BY_CALLER + ("substeps",))
        SimConfig(world_count=1, substeps=a.substeps, **overrides).validate()
    except SimConfigError as e:
        fail(prog, str(e))
    return overrides, None if a.policy is None else TrainedPolicy(a.policy, a.device, prog)


def build_env(hand, a: argparse.Namespace, worlds: int, overrides: dict, seed: int = 0) -> DexploreEnv:
    """The training env of ``a.hand`` on the bundled corpus' train split at ``worlds`` worlds."""
    return DexploreEnv(hand, load_corpus().split("train"),
                       EnvConfig(hand=a.hand, world_count=worlds, device=a.device, seed=seed),
                       SimConfig(world_count=worlds, substeps=a.substeps, **overrides))


def policy_record(trained: "TrainedPolicy | None", warmup: int) -> dict | None:
    """The ``policy`` entry of a benchmark's JSON: the checkpoint, its iteration and the warm-up steps."""
    if trained is None:
        return None
    return {"checkpoint": trained.path, "iteration": trained.iteration, "warmup_steps": warmup}


def policy_warm_up(env, trained: "TrainedPolicy | None", steps: int):
    """Bind ``trained`` to ``env`` and take ``steps`` of its actions; its action function (None
    without a policy)."""
    if trained is None:
        return None
    trained.bind(env)
    with torch.no_grad():
        for _ in range(steps):
            env.step(trained.action())
    return trained.action


def train_rate(env, iterations: int, ppo: PPOConfig, init=None) -> tuple[float, dict, float]:
    """(env-steps/s, the last iteration's metrics, PPO updates/s) of ``iterations`` timed
    iterations after one warm-up iteration. ``init(runner)`` sets the learner's starting
    weights (``TrainedPolicy.load_into``)."""
    with tempfile.TemporaryDirectory() as d:
        runner = OnPolicyRunner(env, ppo, d, RunnerConfig(progress_bar=False, tensorboard=False, save_interval=10**9))
        if init is not None:
            init(runner)
        runner.learn(num_iterations=1)  # warm-up: graph capture, cuBLAS handles
        _sync(env.device)
        t0 = time.perf_counter()
        m = runner.learn(num_iterations=1 + iterations)
        _sync(env.device)
        dt = time.perf_counter() - t0
        runner.close()
    return iterations * ppo.num_steps_per_env * env.num_envs / dt, m, iterations / dt


def main() -> None:
    p = CliParser(description=__doc__.splitlines()[0])
    add_env_arguments(p)
    p.add_argument("--worlds", type=int, nargs="+", default=[4096])
    p.add_argument("--steps", type=int, default=200, help="timed env / bare steps")
    p.add_argument("--iterations", type=int, default=10, help="timed PPO iterations")
    p.add_argument("--rollout-steps", type=int, nargs="+", default=[24],
                   help="PPO rollout lengths to time training at (the first is the table's 'train')")
    p.add_argument("--out", default="bench_train.json")
    a = p.parse_args()
    overrides, trained = read_env_arguments(a, "bench_train.py")  # the policy read once, before any build
    if overrides:
        print(f"solver overrides {overrides}", flush=True)
    hand = load_hand(a.hand)
    rows = []
    for n in a.worlds:
        t0 = time.perf_counter()
        env = build_env(hand, a, n, overrides)
        build = time.perf_counter() - t0
        print(f"built N={n} in {build:.0f} s (obs {env.num_obs})", flush=True)
        env.reset()
        ppo = PPOConfig() if n >= 256 else replace(PPOConfig(), actor_hidden_dims=(256, 256),
                                                    critic_hidden_dims=(256, 256), num_mini_batches=2)
        action = policy_warm_up(env, trained, a.policy_warmup)
        init = None
        if trained is not None:
            init = trained.load_into
            ppo = replace(ppo, **trained.network)  # the checkpoint's network, whatever the world count
            print(f"policy {trained.path} (iteration {trained.iteration}), {a.policy_warmup} warm-up steps", flush=True)
        with torch.no_grad():
            r_env = env_rate(env, a.steps, action)
            print(f"env step: {r_env:,.0f} env-steps/s", flush=True)
            traj = record_trajectory(env, a.steps, action)
        rollouts, metrics = [], []
        for t in a.rollout_steps:
            r, m_t, ups = train_rate(env, a.iterations, replace(ppo, num_steps_per_env=t), init)
            rollouts.append({"num_steps_per_env": t, "train_env_steps_per_s": r, "updates_per_s": ups,
                             "collection_time_s": m_t["collection_time_s"], "learn_time_s": m_t["learn_time_s"]})
            metrics.append(m_t)
            print(f"training, rollouts of {t} steps: {r:,.0f} env-steps/s, {ups:.2f} updates/s "
                  f"(last iteration: collect {m_t['collection_time_s']:.3f} s, learn {m_t['learn_time_s']:.3f} s)",
                  flush=True)
        r_train, m = rollouts[0]["train_env_steps_per_s"], metrics[0]  # the first rollout length is the table's
        r_bare = bare_replay_rate(env, traj)
        del traj
        r_hold = bare_rate(env, a.steps)
        print(f"bare replay: {r_bare:,.0f}, bare hold: {r_hold:,.0f} env-steps/s", flush=True)
        row = {"device": wp.get_device(a.device).name, "hand": a.hand, "worlds": n, "substeps": a.substeps,
               "sim_overrides": overrides,
               "policy": policy_record(trained, a.policy_warmup),
               "bare_env_steps_per_s": r_bare, "bare_hold_env_steps_per_s": r_hold,
               "env_env_steps_per_s": r_env, "train_env_steps_per_s": r_train,
               "env_over_bare": r_env / r_bare, "train_over_bare": r_train / r_bare, "build_s": build,
               "obs_dim": env.num_obs, "rollouts": rollouts,
               "last_iteration_metrics": {k: v for k, v in m.items() if isinstance(v, (int, float))}}
        rows.append(row)
        print(f"{a.hand} N={n} sub={a.substeps}: bare {r_bare:,.0f}  env {r_env:,.0f} ({r_env / r_bare:.2f})  "
              f"train {r_train:,.0f} ({r_train / r_bare:.2f}) env-steps/s, build {build:.0f} s", flush=True)
        del env
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)
    print(f"\n{'device':<28} {'N':>6} {'bare':>12} {'env':>12} {'train':>12} {'env/bare':>9} {'train/bare':>10}")
    for r in rows:
        print(f"{r['device']:<28} {r['worlds']:>6} {r['bare_env_steps_per_s']:>12,.0f} {r['env_env_steps_per_s']:>12,.0f} "
              f"{r['train_env_steps_per_s']:>12,.0f} {r['env_over_bare']:>9.2f} {r['train_over_bare']:>10.2f}")
    print(f"\n{'device':<28} {'N':>6} {'rollout':>8} {'train':>12} {'train/bare':>10} {'updates/s':>10}")
    for r in rows:
        for ro in r["rollouts"]:
            print(f"{r['device']:<28} {r['worlds']:>6} {ro['num_steps_per_env']:>8} {ro['train_env_steps_per_s']:>12,.0f} "
                  f"{ro['train_env_steps_per_s'] / r['bare_env_steps_per_s']:>10.2f} {ro['updates_per_s']:>10.2f}")


if __name__ == "__main__":
    main()
