"""Trial metrics, each defined in the README ("Metrics").

All are computed after the trial, vectorised over the log, from the arrays of
the trial-file layout (DESIGN.md sec. 3).  Row k holds the state at step k and
the forces applied from k to k+1, so time integrals are left Riemann sums
``sum(f[k] dt)`` over the rows whose forces were applied.
"""

from __future__ import annotations

import numpy as np

from assistlab.app.track import Track

#: below this robot-force magnitude (N) the robot is not pushing: a human force "opposing"
#: a few tenths of a newton of noise correction is not disagreement
DISAGREEMENT_MIN_ROBOT_FORCE = 0.25


def trial_metrics(log: dict, track: Track, dt: float, reached_goal: bool, limits,
                  lateral: np.ndarray | None = None) -> dict[str, float]:
    """Metrics of one trial.

    Parameters
    ----------
    log : dict
        ``t (N,)``, ``pos (N,2)``, ``force_human (N,2)``, ``force_robot (N,2)``.
    track : Track
    dt : float
        Control period, s.
    reached_goal : bool
    limits : assistlab.app.device.LimitCounts
    lateral : ndarray, shape (N,), optional
        Signed lateral error of each row, m, when the caller has it already
        (``assistlab.trials.loop.LogView.lateral``); otherwise projected here.

    Returns
    -------
    dict of str to float
    """
    t, pos = log["t"], log["pos"]
    # the last row's forces were commanded but not applied
    fh, fr = log["force_human"][:-1], log["force_robot"][:-1]
    fh_norm = np.linalg.norm(fh, axis=1)
    fr_norm = np.linalg.norm(fr, axis=1)
    if lateral is None:
        _, lateral = track.project(pos)
    elif np.shape(lateral) != (len(pos),):
        raise ValueError(f"lateral has shape {np.shape(lateral)}, the log {len(pos)} rows")
    outside = np.abs(lateral) > 0.5 * track.width
    # disagreement: the component of the human force that opposes the robot force
    pushing = fr_norm > DISAGREEMENT_MIN_ROBOT_FORCE
    unit = np.where(pushing[:, None], fr / np.where(pushing, fr_norm, 1.0)[:, None], 0.0)
    opposing = np.maximum(0.0, -np.sum(fh * unit, axis=1))
    disagree = opposing > 0
    n = max(len(fh), 1)
    return {
        "reached_goal": float(reached_goal),
        "completion_time": float(t[-1]) if reached_goal else float("nan"),
        "duration": float(t[-1]),
        "human_effort_mean": float(fh_norm.mean()) if len(fh) else 0.0,
        "human_effort_integral": float(np.sum(fh_norm**2) * dt),
        "robot_effort_mean": float(fr_norm.mean()) if len(fr) else 0.0,
        "robot_effort_integral": float(np.sum(fr_norm**2) * dt),
        "rms_lateral_error": float(np.sqrt(np.mean(lateral**2))),
        "max_lateral_error": float(np.max(np.abs(lateral))),
        "time_outside_corridor": float(np.count_nonzero(outside[:-1]) * dt),
        "disagreement_share": float(np.count_nonzero(disagree) / n),
        "disagreement_force": float(opposing[disagree].mean()) if disagree.any() else 0.0,
        "human_saturation_steps": float(limits.human_saturated),
        "robot_saturation_steps": float(limits.robot_saturated),
        "workspace_limit_steps": float(limits.workspace),
    }
