"""The "what to do now" line: the next step for the person driving the arm.

:func:`next_step` is a pure function of the task's progress, the arm's angles, the
attended joint and the task's layout (plus fault, run and plan state). It never
looks at the learner's predictions or the control mode: it tells the person what
the *task* asks of them, the same in training and in assisted circuits.

Which joint the task asks for:

* waypoints: the current leg's joint order (the layout's ``legs[i].order``): the
  first joint in that order still farther than half the tolerance from the target;
  within the tolerance: hold;
* maze: along the corridor's centre line toward the current barrier (forward to the
  turn, backward to the start): the joint with the larger remaining offset to the
  next corner that is not yet reached (1 cm-rad); touching a wall: back inside.

Up (arrow up / right, signal > 0) moves a joint toward larger angles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["next_step", "joint_words", "fault_help"]

_REACHED_RAD = 0.01


def joint_words(name: str) -> str:
    """``wrist_flexion`` -> ``wrist flexion``."""
    return str(name).replace("_", " ")


def _direction(delta: float) -> str:
    return "up (↑)" if delta > 0 else "down (↓)"


def _waypoint_joint(task: Mapping[str, Any], q: Sequence[float], joints: Sequence[str],
                    layout: Mapping[str, Any]) -> tuple[int, float] | None:
    target = task.get("target")
    wps = layout.get("waypoints", {})
    if target not in wps:
        return None
    c = wps[target]
    tol = float(layout.get("tolerance_rad", 0.02))
    err = [float(c[i]) - float(q[i]) for i in range(len(joints))]
    if math.hypot(*err) <= tol:
        return None
    leg = int(task.get("leg", -1))
    legs = layout.get("legs", [])
    order = list(legs[leg]["order"]) if 0 <= leg < len(legs) else list(joints)
    for name in order:
        i = list(joints).index(name)
        if abs(err[i]) > tol / 2:
            return i, err[i]
    i = max(range(len(err)), key=lambda k: abs(err[k]))
    return i, err[i]


def _maze_joint(task: Mapping[str, Any], q: Sequence[float], layout: Mapping[str, Any]) -> tuple[int, float] | None:
    pts = [tuple(float(x) for x in p) for p in layout.get("centerline", [])]
    if len(pts) < 2:
        return None
    forward = task.get("target") == "turn"
    n = len(pts[0])  # any number of joints (corridor3: three)
    x = [float(v) for v in q[:n]]
    # The nearest segment of the centre line.
    best, best_d = 0, math.inf
    for i in range(len(pts) - 1):
        a, b = pts[i], pts[i + 1]
        d_ab = [bj - aj for aj, bj in zip(a, b, strict=True)]
        L2 = sum(v * v for v in d_ab)
        t = 0.0 if L2 == 0 else max(0.0, min(1.0, sum((xj - aj) * dj for xj, aj, dj in zip(x, a, d_ab, strict=True)) / L2))
        d = math.dist(x, [aj + t * dj for aj, dj in zip(a, d_ab, strict=True)])
        if d < best_d:
            best, best_d = i, d
    ahead = pts[best + 1:] if forward else pts[:best + 1][::-1]
    for p in ahead:
        err = [pj - xj for pj, xj in zip(p, x, strict=True)]
        i = max(range(n), key=lambda k: abs(err[k]))  # ties: the first joint, as with two
        if abs(err[i]) > _REACHED_RAD:
            return i, err[i]
    return None


def next_step(*, task: Mapping[str, Any], angles_rad: Sequence[float], attended_index: int,
              joints: Sequence[str], layout: Mapping[str, Any], fault: str | None = None,
              running: bool = True, plan: Mapping[str, Any] | None = None) -> str:
    """One sentence: what the person should do now (see module docstring)."""
    if fault:
        return "The arm is holding because of a fault. Check the arm, then press Reset fault."
    state = None if plan is None else plan.get("state")
    if state == "done":
        return "Session finished. Press Report to write and open the report."
    if state == "paused":
        return "Paused: the arm holds. Press Resume to carry on."
    if state == "stopped":
        return "Session stopped. Press Report for the report, or start a new session."
    if not running:
        return "Stopped: the arm holds. Start a session (Session panel), or press Start under Task run."
    target = task.get("target")
    where = {"start": "the start barrier", "turn": "the turn barrier"}.get(str(target), f"waypoint {target}")
    attended = joint_words(joints[attended_index]) if 0 <= attended_index < len(joints) else "?"
    if task.get("holding"):
        return f"Hold still at {where}."
    if task.get("kind") == "maze":
        need = _maze_joint(task, angles_rad, layout)
    else:
        need = _waypoint_joint(task, angles_rad, joints, layout)
    if need is None:
        return f"Hold still at {where}."
    i, delta = need
    name = joint_words(joints[i])
    lead = "Touching a wall: " if task.get("touching") else ""
    if i != attended_index:
        return f"{lead}Switch to the {name} (toggle: space / button A), now on the {attended}."
    return f"{lead}Move the {name} {_direction(delta)} toward {where}."


_FAULT_CAUSES = (
    ("not following", "a joint did not move as commanded: something may block it, or a servo is stuck"),
    ("read failed", "the readings from the arm stopped: check its cable and power"),
    ("write failed", "commands could not be sent to the arm: check its cable and power"),
    ("stale", "the arm's sensors stopped updating"),
    ("non-finite", "the arm reported an impossible (not a number) angle"),
    ("outside limits", "the arm reported an angle outside its limits"),
    ("overrun", "the control loop fell behind (the computer is overloaded)"),
)


def fault_help(reason: str) -> str:
    """What a latched fault means and how to clear it, for the red banner."""
    cause = next((text for key, text in _FAULT_CAUSES if key in reason), "the safety check stopped the arm")
    return (f"The arm stopped and holds still for safety: {cause}. To clear it: make sure the arm is free "
            "and nothing is in its way, then press Reset fault. If the fault comes back at once, stop "
            "the session and call the engineer.")
