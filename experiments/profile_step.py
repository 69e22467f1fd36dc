"""Where the time of one training env step goes: a per-phase profile at N worlds.

Builds the training env (Inspire by default, the bundled corpus' train split) and a policy: a
fresh actor of the default PPO network (the first iterations' regime; its sampled actions), or
with ``--policy RUN`` a trained one (bench_train.py's ``--policy``: the late regime, after
``--policy-warmup`` steps; its deterministic actions). Then, on the same worlds:

- ``uninstrumented_s``: seconds per step of policy + ``env.step`` as training runs it (one
  CUDA graph on CUDA, eager on CPU);
- the profile: ``--steps`` steps with the graph off, every phase timed, CUDA events on CUDA
  (device time between the phase's start and end on its stream), ``time.perf_counter`` on CPU
  (where kernels run inside their launch call). Each phase's time is exclusive (its nested
  phases' time taken out); they sum to ``total_s``, the wall time of the profiled loop.

Phases (seconds per env step; ``calls`` per env step beside them):

- ``policy``: the actor's forward pass (torch);
- ``env_actions_and_log``: ``DexploreEnv.step`` outside the world and task kernels (action
  clamp and copy, smoothing, the log dict);
- ``task_kernels``: rewards, terminations, scope counters, the start cache, resets' state
  writes, surface queries and observations (``DexploreEnv._post_physics``);
- ``reset_collision``: the collision pass after a reset (``HandObjectWorld._collide``; only in
  steps where some world ended);
- ``actions_to_targets``: the world's action kernel and result copies (``_simulate`` itself);
- ``readouts``: the divergence guard and read-out kernels;
- ``newton_mujoco_copies``: Newton state/control to MuJoCo Warp and back, every substep;
- ``kinematics_inertia``: MuJoCo Warp's position stage without collision and constraints;
- ``collision_broadphase``, ``collision_narrowphase``, ``collision_other``: MuJoCo Warp's
  collision (broad phase; narrow phase; set-up and the rest);
- ``constraint_assembly``: ``make_constraint`` (contact, limit and friction rows);
- ``velocity_actuation_acceleration``: MuJoCo Warp's velocity, actuation and smooth-acceleration stages;
- ``solver_iterations``: MuJoCo Warp's constraint solver (Newton / CG iterations, line search);
- ``integration_other``: the rest of ``SolverMuJoCo.step`` (integrator, bookkeeping);
- ``python_overhead``: the profiled loop's wall time outside every phase (on CUDA also the
  device idle while the host launches).

Without the graph the step is bound by kernel launches on a GPU (the phases' event times include
the device's idle gaps), so the profile orders the phases rather than measuring their shares of
the graphed step. For those, ``graphed`` times three parts alone, each captured in its own CUDA
graph and replayed (eager on the CPU), after the profile: ``physics_advance`` (every substep,
the divergence guard and the read-outs: ``HandObjectWorld._advance``), ``collision_every_world``
(kinematics and collision of every world) and ``collision_reset_worlds`` (the same for the
worlds the last profiled step reset, ``reset_worlds`` of them: the pass a reset runs).

    python experiments/profile_step.py --device cuda:0 --worlds 4096 --out profile.json
    python experiments/profile_step.py --device cuda:0 --worlds 4096 --policy RUN --out profile_late.json
"""

from __future__ import annotations

import functools
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

import mujoco_warp._src.collision_driver as mjw_collision  # noqa: E402
import mujoco_warp._src.constraint as mjw_constraint  # noqa: E402
import mujoco_warp._src.forward as mjw_forward  # noqa: E402
import mujoco_warp._src.solver as mjw_solver  # noqa: E402

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser, fail  # noqa: E402
from dexplore.learn.models import ActorCritic  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_train import add_env_arguments, build_env, policy_record, policy_warm_up, read_env_arguments  # noqa: E402

PHASES = ("policy", "env_actions_and_log", "task_kernels", "reset_collision", "actions_to_targets", "readouts",
          "newton_mujoco_copies", "kinematics_inertia", "collision_broadphase", "collision_narrowphase",
          "collision_other", "constraint_assembly", "velocity_actuation_acceleration", "solver_iterations",
          "integration_other", "python_overhead")
"""Every phase of the profile, in table order (the module docstring says what each holds)."""

EVERY_STEP = tuple(p for p in PHASES if p not in ("reset_collision", "python_overhead"))
"""The phases every env step runs (a reset's collision pass runs only when a world ended)."""


@dataclass
class _Frame:
    name: str
    opaque: bool
    torch_side: bool
    start: object
    end: object = None
    children: list = field(default_factory=list)


class PhaseProfiler:
    """Times wrapped callables as nested phases (see the module docstring). ``wrap`` returns
    the timing version of a callable; :meth:`instrument` puts it in place of an attribute
    until :meth:`restore`. A phase opened as ``opaque`` keeps its nested calls' time."""

    def __init__(self, device: str):
        self.cuda = device.startswith("cuda")
        self.device = device
        self.stack: list[_Frame] = []
        self.roots: list[_Frame] = []
        self._patched: list[tuple[object, str, object, bool]] = []
        self._torch_stream = None
        self.active = False

    def _mark(self, torch_side: bool):
        if not self.cuda:
            return time.perf_counter()
        if torch_side:
            ev = torch.cuda.Event(enable_timing=True)
            ev.record()
            return ev
        if self._torch_stream is None:  # made once, as DexploreEnv._streams does
            self._torch_stream = wp.stream_from_torch(torch.cuda.current_stream(torch.device(self.device)))
            self._order = wp.Event(self.device)
        ws = wp.get_stream(self.device)
        # start (and end) only after torch's queued work (the policy), so that the time Warp's
        # stream waits for it is not counted in a Warp-side phase as well
        ws.wait_event(self._torch_stream.record_event(self._order))
        return ws.record_event(wp.Event(self.device, enable_timing=True))

    def _seconds(self, f: _Frame) -> float:
        if not self.cuda:
            return f.end - f.start
        if f.torch_side:
            return f.start.elapsed_time(f.end) / 1000.0
        return wp.get_event_elapsed_time(f.start, f.end) / 1000.0

    def wrap(self, name: str, fn, opaque: bool = False, torch_side: bool = False):
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            if not self.active or (self.stack and self.stack[-1].opaque):
                return fn(*args, **kwargs)
            frame = _Frame(name, opaque, torch_side, self._mark(torch_side))
            self.stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                self.stack.pop()
                frame.end = self._mark(torch_side)
                (self.stack[-1].children if self.stack else self.roots).append(frame)
        return timed

    def instrument(self, owner, attr: str, name: str, opaque: bool = False) -> None:
        had_own = attr in vars(owner) if not isinstance(owner, type(sys)) else True
        original = getattr(owner, attr)
        self._patched.append((owner, attr, original, had_own))
        setattr(owner, attr, self.wrap(name, original, opaque))

    def restore(self) -> None:
        for owner, attr, original, had_own in reversed(self._patched):
            if had_own:
                setattr(owner, attr, original)
            else:
                delattr(owner, attr)  # an instance's method: back to the class's
        self._patched.clear()

    def exclusive(self) -> tuple[dict, dict]:
        """(seconds, calls) per phase name, exclusive of nested phases, over every recorded frame."""
        secs, calls = {}, {}

        def visit(f: _Frame) -> float:
            inclusive = self._seconds(f)
            inner = sum(visit(c) for c in f.children)
            secs[f.name] = secs.get(f.name, 0.0) + inclusive - inner
            calls[f.name] = calls.get(f.name, 0) + 1
            return inclusive

        for root in self.roots:
            visit(root)
        return secs, calls


def instrument_env(prof: PhaseProfiler, env) -> None:
    """Wrap the env's, world's, Newton solver's and MuJoCo Warp's stages as the phases of :data:`PHASES`."""
    w, s = env.world, env.world.solver
    prof.instrument(env, "step", "env_actions_and_log")
    prof.instrument(env, "_post_physics", "task_kernels")
    prof.instrument(w, "_collide", "reset_collision", opaque=True)
    prof.instrument(w, "_simulate", "actions_to_targets")
    prof.instrument(w, "_check_divergence", "readouts")
    prof.instrument(w, "_readouts", "readouts")
    prof.instrument(s, "step", "integration_other")
    for attr in ("_apply_mjc_control", "_update_mjc_data", "_update_newton_state"):
        prof.instrument(s, attr, "newton_mujoco_copies")
    prof.instrument(mjw_forward, "fwd_position", "kinematics_inertia")
    for attr in ("fwd_velocity", "fwd_actuation", "fwd_acceleration"):
        prof.instrument(mjw_forward, attr, "velocity_actuation_acceleration")
    prof.instrument(mjw_collision, "collision", "collision_other")
    prof.instrument(mjw_collision, "nxn_broadphase", "collision_broadphase")
    prof.instrument(mjw_collision, "sap_broadphase", "collision_broadphase")
    prof.instrument(mjw_collision, "_narrowphase", "collision_narrowphase")
    prof.instrument(mjw_constraint, "make_constraint", "constraint_assembly")
    prof.instrument(mjw_solver, "solve", "solver_iterations")


def _sync(device: str) -> None:
    wp.synchronize_device(device)
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def profile(env, act, steps: int) -> dict:
    """The profile of ``steps`` env steps with actions ``act()`` (timed as ``policy``), after
    timing the same number of uninstrumented steps; seconds per env step."""
    def run(n):
        for _ in range(n):
            env.step(act())

    with torch.no_grad():
        run(2)  # graph capture / first launches
        _sync(env.device)
        t0 = time.perf_counter()
        run(steps)
        _sync(env.device)
        plain = (time.perf_counter() - t0) / steps
        env.use_graph = False
        prof = PhaseProfiler(env.device)
        policy = prof.wrap("policy", act, torch_side=True)
        instrument_env(prof, env)
        try:
            for _ in range(2):  # eager warm-up (first eager launches)
                env.step(act())
            _sync(env.device)
            prof.active = True
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(policy())
            _sync(env.device)
            total = time.perf_counter() - t0
            prof.active = False
        finally:
            prof.restore()
            env.use_graph = True
    secs, calls = prof.exclusive()
    phases = {p: secs.get(p, 0.0) / steps for p in PHASES if p != "python_overhead"}
    phases["python_overhead"] = total / steps - sum(phases.values())
    return {"phases": phases, "calls": {p: calls.get(p, 0) / steps for p in PHASES if p != "python_overhead"},
            "total_s": total / steps, "uninstrumented_s": plain}


GRAPHED = ("physics_advance", "collision_every_world", "collision_reset_worlds")
"""The parts `graphed_parts` times alone (the module docstring says what each holds)."""


def graphed_parts(env, repeats: int) -> dict:
    """Seconds per call of each part of :data:`GRAPHED`, captured alone in a CUDA graph and
    replayed ``repeats`` times (called eagerly on the CPU), and ``reset_worlds``, how many worlds
    the reset pass collides. Advances the physics without the task (no resets, no rewards), so
    it runs after the profile."""
    w = env.world
    flags = wp.clone(w._reset_flag)
    parts = {"physics_advance": w._advance, "collision_every_world": w._collide,
             "collision_reset_worlds": lambda: w._collide(flags)}
    out = {}
    with wp.ScopedDevice(env.device):
        for name in GRAPHED:
            fn = parts[name]
            if wp.get_device(env.device).is_cuda:
                fn()  # first launches outside the capture
                with wp.ScopedCapture() as cap:
                    fn()
                run = functools.partial(wp.capture_launch, cap.graph)
            else:
                run = fn
            run()
            _sync(env.device)
            t0 = time.perf_counter()
            for _ in range(repeats):
                run()
            _sync(env.device)
            out[name] = (time.perf_counter() - t0) / repeats
    out["reset_worlds"] = int(flags.numpy().sum())
    return out


def main(argv=None) -> None:
    p = CliParser(description=__doc__.splitlines()[0])
    add_env_arguments(p)
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--steps", type=int, default=20, help="profiled env steps")
    p.add_argument("--graph-repeats", type=int, default=10, help="replays of each part timed alone")
    p.add_argument("--out", default="profile_step.json")
    a = p.parse_args(argv)
    if a.steps < 1 or a.graph_repeats < 1:
        fail("profile_step.py", f"--steps and --graph-repeats must be >= 1, got {a.steps} and {a.graph_repeats}")
    overrides, trained = read_env_arguments(a, "profile_step.py")
    env = build_env(load_hand(a.hand), a, a.worlds, overrides)
    env.reset()
    act = policy_warm_up(env, trained, a.policy_warmup)
    if act is None:
        obs = wp.to_torch(env.obs)
        ac = ActorCritic(env.num_obs, env.num_actions).to(a.device)
        act = lambda: ac.act(obs)[0]  # noqa: E731  (the sampled actions of a fresh policy)
    res = profile(env, act, a.steps)
    res["graphed"] = graphed_parts(env, a.graph_repeats)
    res.update({"device": wp.get_device(a.device).name, "hand": a.hand, "worlds": a.worlds, "substeps": a.substeps,
                "steps": a.steps, "sim_overrides": overrides,
                "policy": policy_record(trained, a.policy_warmup)})
    Path(a.out).write_text(json.dumps(res, indent=1))
    total = res["total_s"]
    print(f"{res['device']}, {a.hand}, N={a.worlds}, {a.substeps} substeps, "
          f"{'late regime: ' + trained.path if trained else 'fresh policy'}")
    print(f"{'phase':<34} {'ms/step':>9} {'share':>7} {'calls':>6}")
    for name in PHASES:
        calls = res["calls"].get(name)
        print(f"{name:<34} {1e3 * res['phases'][name]:>9.3f} {100 * res['phases'][name] / total:>6.1f}% "
              f"{'' if calls is None else f'{calls:>6.1f}'}")
    print(f"{'profiled total (graph off)':<34} {1e3 * total:>9.3f}  -> {a.worlds / total:,.0f} env-steps/s")
    print(f"{'as trained (graph on CUDA)':<34} {1e3 * res['uninstrumented_s']:>9.3f}  -> "
          f"{a.worlds / res['uninstrumented_s']:,.0f} env-steps/s")
    g, trained_s = res["graphed"], res["uninstrumented_s"]
    print("alone, one graph each (share of the step as trained):")
    for name in GRAPHED:
        label = name + (f" ({g['reset_worlds']} worlds)" if name == "collision_reset_worlds" else "")
        print(f"  {label:<32} {1e3 * g[name]:>9.3f} {100 * g[name] / trained_s:>6.1f}%")
    print(f"({a.out})")


if __name__ == "__main__":
    main()
