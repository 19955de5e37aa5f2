"""The Gymnasium environment's speed: steps per second on one core, and async vector scaling.

At the default control period (10 ms, ten 1 ms physics steps
with the person, the device and the observation) one environment should make
at least 600 steps a second on one core, counting whole episodes (``reset``,
the steps, and the end-of-episode metrics).  An async vector environment with
2 workers should make at least 1.7 times the steps per second of one worker
(both through ``gymnasium.make_vec(..., vectorization_mode="async")``, so that
the pipes cost the same); it needs 2 free cores, so the machine's load average
is reported beside the figures: on a shared machine the scaling is what is left.
Each vector figure is the best of two runs, made alternately.

The vector environments at N = 1, 16 and 256 sub-environments (10 ms control
period, zero action, one core): the native one (``vectorization_mode=
"vector_entry_point"``, :class:`~assistlab.trials.env.vector.PTrackVectorEnv`) beside
Gymnasium's ``SyncVectorEnv`` and ``AsyncVectorEnv`` in the same run (async only up to
N = 16: N = 256 would be 256 worker processes on the machine's cores).  The target is
at least 50,000 env steps/s at N = 256.
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np

from assistlab.app.track import Track
from assistlab.models.plant import DAMPING, DT, MASS
from assistlab.models.reference import Reference
from assistlab.trials.benchmarks import Row
from assistlab.trials.env import ENV_ID, ControllerPolicy, PTrackEnv

TITLE = "Gymnasium environment (PTrack-v0)"
TARGET_STEPS = 600.0     #: env steps/s at 10 ms, one core
TARGET_SCALING = 1.7     #: async, 2 workers over 1
TARGET_VECTOR = 50_000.0     #: env steps/s of the native vector environment at N = 256, 10 ms, one core
VECTOR_SIZES = (1, 16, 256)
ASYNC_MAX = 16           #: the most async workers started


def _reference() -> Reference:
    """A task model along the track's nominal trajectory (no model fit: the bench times the environment)."""
    T = 13000
    t = np.arange(T) * DT
    pos, vel, acc = Track().nominal_trajectory(t)
    cov = np.tile(np.diag([4e-6, 4e-6, 1e-4, 1e-4]), (T, 1, 1))
    return Reference(t=t, dt=DT, mean=np.hstack([pos, vel]), cov=cov, force_mean=MASS * acc + DAMPING * vel,
                     force_cov=np.tile(9.0 * np.eye(2), (T, 1, 1)), source="bench reference")


def _episodes(env, policy, episodes: int) -> tuple[float, float, int]:
    """Whole episodes: (steps/s including reset and the last step's metrics, steps/s of the other steps, steps)."""
    steps, whole, inner, inner_steps = 0, 0.0, 0.0, 0
    zero = np.zeros(2)
    for seed in range(episodes):
        t0 = time.perf_counter()
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            s0 = time.perf_counter()
            obs, _, terminated, truncated, _ = env.step(zero if policy is None else policy(obs))
            done = terminated or truncated
            if not done:
                inner += time.perf_counter() - s0
                inner_steps += 1
            steps += 1
        whole += time.perf_counter() - t0
    return steps / whole, inner_steps / inner, steps


def _vector_rate(num_envs: int, steps: int, reference, mode: str = "async") -> float:
    """Env steps per second of a vector environment (``make_vec``'s ``mode``), after its start-up."""
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode=mode, reference=reference)
    try:
        envs.reset(seed=0)
        zero = np.zeros((num_envs, 2))
        for _ in range(20 if num_envs < 64 else 2):          # workers warm (first steps, first metrics paths)
            envs.step(zero)
        return _timed(envs, steps)
    finally:
        envs.close()


def _timed(envs, steps: int) -> float:
    """Env steps per second of ``steps`` zero-action steps of the vector environment ``envs``."""
    zero = np.zeros((envs.num_envs, 2))
    t0 = time.perf_counter()
    for _ in range(steps):
        envs.step(zero)
    return envs.num_envs * steps / (time.perf_counter() - t0)


def _autoreset_rate(num_envs: int, steps: int, reference, episode: float = 0.2, groups: int = 5) -> float:
    """Env steps per second of the native vector environment whose episodes end every few steps.

    Episodes of ``episode`` s (0.2 s: 20 steps at 10 ms), their starts staggered over
    ``groups`` groups, so that one step in ``episode / (groups * 10 ms)`` autoresets a group
    of sub-environments (the first-episode rate above never meets an autoreset).
    """
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", reference=reference,
                        time_limit=episode)
    try:
        envs.reset(seed=0)
        zero = np.zeros((num_envs, 2))
        group = np.arange(num_envs) % groups
        per = int(round(episode / 0.01)) // groups
        for g in range(1, groups):
            for _ in range(per):
                envs.step(zero)
            envs.reset(options={"reset_mask": group == g})
        return _timed(envs, steps)
    finally:
        envs.close()


def _vector_rows(reference, quick: bool) -> list[Row]:
    """Native, sync and async vector environments at each of VECTOR_SIZES, about the same env steps each."""
    rows = []
    for n in VECTOR_SIZES[:2] if quick else VECTOR_SIZES:
        steps = max(4, (1_000 if quick else 10_000) // n)
        for mode in ("vector_entry_point", "sync", "async"):
            if mode == "async" and n > ASYNC_MAX:
                continue
            rate = _vector_rate(n, steps, reference, mode)
            name = "native" if mode == "vector_entry_point" else mode
            if n == VECTOR_SIZES[-1] and mode == "vector_entry_point":
                rows.append(Row(f"vector env, {name}, N = {n}, 10 ms, zero action", rate, "steps/s",
                                f">= {TARGET_VECTOR:g}", rate >= TARGET_VECTOR))
            else:
                rows.append(Row(f"vector env, {name}, N = {n}, 10 ms, zero action", rate, "steps/s"))
    n = VECTOR_SIZES[1] if quick else VECTOR_SIZES[-1]
    for episode in (0.2, 2.0):           # every episode's person and metrics cost ~2-20 ms, whatever N
        rate = _autoreset_rate(n, (40 if quick else 100) * int(episode / 0.2), reference, episode)
        rows.append(Row(f"vector env, native, N = {n}, {episode:g} s episodes ending staggered (autoresets)", rate, "steps/s"))
    return rows


def run(quick: bool = False) -> list[Row]:
    reference = _reference()
    episodes = 1 if quick else 3
    load_before = os.getloadavg()[0]
    env = PTrackEnv(reference=reference)
    whole, inner, steps = _episodes(env, None, episodes)
    whole_b, inner_b, _ = _episodes(env, ControllerPolicy(env, "risk-neutral"), episodes)
    vec_steps = 200 if quick else 2000
    # alternating, the best of two each: a load spike on the shared machine hits one run, not one side
    one = two = 0.0
    for _ in range(1 if quick else 2):
        one = max(one, _vector_rate(1, vec_steps, reference))
        two = max(two, _vector_rate(2, vec_steps, reference))
    vector = _vector_rows(reference, quick)
    load_after = os.getloadavg()[0]
    scaling = two / one
    cores = os.cpu_count() or 1
    return [
        Row(f"1 env, 10 ms, zero action: whole episodes ({steps // episodes} steps each, reset and metrics in)",
            whole, "steps/s", f">= {TARGET_STEPS:g}", whole >= TARGET_STEPS),
        Row("1 env, 10 ms, zero action: steps within an episode", inner, "steps/s"),
        Row("1 env, 10 ms, (b) risk-neutral as the policy: whole episodes", whole_b, "steps/s"),
        Row("1 env, 10 ms, (b) risk-neutral as the policy: steps within an episode", inner_b, "steps/s"),
        Row("physics steps per second (whole episodes, zero action)", 10 * whole, "steps/s"),
        Row("async vector env, 1 worker", one, "steps/s"),
        Row("async vector env, 2 workers", two, "steps/s"),
        Row("async scaling, 2 workers / 1", scaling, "x", f">= {TARGET_SCALING:g}", scaling >= TARGET_SCALING),
        *vector,
        Row(f"load average (1 min) before the runs ({cores} cores, shared)", load_before, ""),
        Row("load average (1 min) after the runs", load_after, ""),
    ]
