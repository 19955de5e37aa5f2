"""The trial loop's per-step cost against a bare pymunk loop, in one process."""

from __future__ import annotations

import time

from app.world import World
from trials.benchmarks import Row
from trials.loop import run_trial

TITLE = "trial loop (1 kHz hot path)"
TARGET_RATIO = 5.0


def _bare_pymunk(n: int) -> float:
    """Seconds per step of `set force, step` on the same one-body space."""
    world = World()
    body, space, dt = world.body, world.space, world.dt
    t0 = time.perf_counter()
    for _ in range(n):
        body.force = (1.0, 0.5)
        space.step(dt)
    return (time.perf_counter() - t0) / n


def _bare_chipmunk(n: int) -> float:
    """Seconds per step of the same loop through Chipmunk's C calls (the path World uses)."""
    from pymunk._chipmunk import lib
    world = World()
    body, space, dt = world.body._body, world.space._space, world.dt
    t0 = time.perf_counter()
    for _ in range(n):
        lib.cpBodySetForce(body, (1.0, 0.5))
        lib.cpSpaceStep(space, dt)
    return (time.perf_counter() - t0) / n


def _trial(repeats: int) -> tuple[float, int]:
    """Seconds per step of a scripted leader trial (human + controller + world + log)."""
    best = float("inf")
    steps = 0
    for seed in range(repeats):
        t0 = time.perf_counter()
        result = run_trial("none", human="leader", seed=seed)
        elapsed = time.perf_counter() - t0
        steps = len(result.log["t"])
        best = min(best, elapsed / steps)
    return best, steps


def run(quick: bool = False) -> list[Row]:
    repeats = 1 if quick else 5
    per_step, steps = _trial(repeats)
    bare = min(_bare_pymunk(steps) for _ in range(repeats))
    bare_c = min(_bare_chipmunk(steps) for _ in range(repeats))
    ratio = per_step / bare
    return [
        Row("bare pymunk step (set force, step)", bare * 1e6, "us/step"),
        Row("bare step through Chipmunk's C calls", bare_c * 1e6, "us/step"),
        Row("ratio trial / bare C step", per_step / bare_c, "x"),
        Row(f"scripted trial step ({steps} steps, incl. set-up and metrics)", per_step * 1e6, "us/step"),
        Row("ratio trial / bare", ratio, "x", f"<= {TARGET_RATIO:g}", ratio <= TARGET_RATIO),
    ]
