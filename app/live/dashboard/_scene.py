"""The 3-D scene: the arm, a translucent ghost arm where the task joints are headed,
the task where it is spatial, and the recent path of the tool tip.

The ghost shows the assistance's target for the joints it assists now, else the raw
GVF prediction (:func:`._assist_panel.ghost_rad`, from the snapshot): with the
paper's DPCC the two are the same, with a multi-timescale strategy the ghost is where
its blend of horizons takes the joint.

Task geometry is laid out in joint space; it is drawn where the tool tip would
be (forward kinematics of the tip frame, the joints outside the task at their
current angles), so a waypoint sphere is where the gripper tip is when the
joints are at the waypoint, and the maze walls are where the tip touches them.
A task that grips an object (``pick_and_place``) has it drawn as a blue block: at the
gripping waypoint, moving with the tip while carried, then where it was released
(:mod:`._task_object`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
import viser
import viser.transforms as vtf
import yourdfpy
from viser.extras import ViserUrdf

from app.arms.kinematics import Kinematics, urdf_path

from ._geometry import corridor_walls, resample_polyline, within_tolerance
from ._task_object import ObjectPlace, object_place

__all__ = ["ArmScene"]

log = logging.getLogger(__name__)

_RED = (224, 49, 49)
_GREEN = (43, 211, 91)
_ORANGE = (240, 140, 0)
_WALL = (73, 80, 87)
_CONTACT = (224, 49, 49)
_BARRIER_START = (47, 158, 68)
_BARRIER_TURN = (250, 176, 5)
_GHOST_RGBA = (0.08, 0.67, 0.75, 0.35)
"""The prediction's cyan (as in the charts), see-through: a colour the arm itself has nowhere."""
_OBJECT = (25, 113, 194)
"""The pick-and-place object: a blue block (no other marker is blue)."""
_OBJECT_SIZE_M = 0.025
_ATTENDED = (132, 94, 247)
"""The attended joint's highlight: the purple of the joint-space strip."""
_ARM_STEP_RAD = 2e-4
"""A joint of the arm that moved less than this since it was last drawn is not resent
(0.01 degree: below a pixel; every resent frame costs ~0.25 ms of Python in viser)."""
_GHOST_STEP_RAD = 1e-3
"""The same for the ghost, whose predictions wiggle a little every step."""


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


class _UrdfPoser:
    """Poses a :class:`ViserUrdf`'s joint frames directly, only the joints that moved.

    ``ViserUrdf.update_cfg`` recomputes and re-sends all frames through the scene
    graph (measured ~3 ms per arm on the 2-core VM, twice per tick with the ghost);
    a revolute joint's frame only changes its rotation ``R_origin Rot(axis, q)``, so
    this sends one quaternion per joint that moved (~0.25 ms each). It relies on ViserUrdf
    keeping one frame per ``urdf.joint_map`` entry, in order (viser 1.1); if that
    does not hold it falls back to ``update_cfg``.
    """

    def __init__(self, vurdf: ViserUrdf, urdf: yourdfpy.URDF, cfg: np.ndarray, min_step_rad: float) -> None:
        self.vurdf = vurdf
        self.min_step_rad = min_step_rad
        vurdf.update_cfg(cfg)  # every frame, fixed ones included, once
        joints = list(urdf.joint_map.values())
        frames = getattr(vurdf, "_joint_frames", None)
        actuated = list(urdf.actuated_joint_names)
        self.fast = frames is not None and len(frames) == len(joints)
        if not self.fast:
            log.warning("ViserUrdf layout not as expected: posing the arm with update_cfg (slower)")
        self._moving: list[tuple[Any, int, float, float, np.ndarray, np.ndarray]] = []
        for joint, frame in zip(joints, frames or (), strict=True) if self.fast else ():
            if joint.type not in ("revolute", "continuous"):
                continue  # fixed frames keep their pose; prismatic joints: none on our arms
            source, mult, off = joint.name, 1.0, 0.0
            if joint.mimic is not None:
                source, mult, off = joint.mimic.joint, float(joint.mimic.multiplier), float(joint.mimic.offset)
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)
            axis = np.asarray(joint.axis, dtype=np.float64)
            self._moving.append((frame, actuated.index(source), mult, off,
                                 vtf.SO3.from_matrix(origin[:3, :3]).wxyz, axis / np.linalg.norm(axis)))
        if any(j.type == "prismatic" for j in joints):
            self.fast = False
        self._drawn = np.array(cfg, dtype=np.float64)

    def update(self, cfg: np.ndarray) -> None:
        if not self.fast:
            self.vurdf.update_cfg(cfg)
            return
        for frame, col, mult, off, q_origin, axis in self._moving:
            if abs(cfg[col] - self._drawn[col]) < self.min_step_rad:
                continue
            half = 0.5 * (mult * cfg[col] + off)
            frame.wxyz = _quat_mul(q_origin, np.array([np.cos(half), *(np.sin(half) * axis)]))
        moved = np.abs(cfg - self._drawn) >= self.min_step_rad
        self._drawn[moved] = cfg[moved]


class ArmScene:
    """The arm (and its ghost) in viser, driven by snapshots."""

    def __init__(self, server: viser.ViserServer, arm: str, joints: Sequence[str],
                 angles_all_rad: Sequence[float]) -> None:
        self.server = server
        path = urdf_path(arm)
        # A private copy: load_urdf's cached object is shared, and update_cfg changes it.
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=True,
                                  filename_handler=partial(yourdfpy.filename_handler_magic, dir=str(path.parent)))
        self.urdf_joints = tuple(urdf.actuated_joint_names)
        joints = tuple(joints)
        # Column in the snapshot's joint order for each URDF joint (-1: not reported, held at 0).
        self._cols = np.array([joints.index(n) if n in joints else -1 for n in self.urdf_joints])
        cfg = self.urdf_cfg(angles_all_rad)
        server.scene.add_frame("/arm", show_axes=False)
        self.arm = _UrdfPoser(ViserUrdf(server, urdf, root_node_name="/arm"), urdf, cfg, _ARM_STEP_RAD)
        server.scene.add_frame("/ghost", show_axes=False)
        self.ghost = _UrdfPoser(ViserUrdf(server, urdf, root_node_name="/ghost", mesh_color_override=_GHOST_RGBA),
                                urdf, cfg, _GHOST_STEP_RAD)
        self._ghost_on = True
        self._highlights = self._joint_highlights(server, urdf)
        self._highlighted: str | None = None
        self.kin = Kinematics(urdf, joint_names=self.urdf_joints)
        server.scene.add_grid("/floor", width=1.2, height=1.2, cell_size=0.05, section_size=0.25,
                              position=(0.25, 0.0, 0.0), shadow_opacity=0.2)
        self._task_nodes: list[Any] = []
        self._task_cols: np.ndarray = np.zeros(0, dtype=int)
        self._layout: dict[str, Any] | None = None
        self._others_key: tuple[float, ...] | None = None
        self._wp_handles: dict[str, Any] = {}
        self._wp_state: dict[str, tuple[int, int, int]] = {}
        self._walls: list[tuple[Any, np.ndarray]] = []
        """Wall line segments and their points in joint space."""
        self._barriers: list[Any] = []
        self._touching = False
        self._object: Any = None
        """The object of a task that grips one (pick_and_place), else None."""
        self._object_at: ObjectPlace | None = None
        self.trail = server.scene.add_line_segments(
            "/trail", np.zeros((1, 2, 3)), (28, 79, 216), thickness=0.004, visible=False)
        self._trail_on = True

    def _joint_highlights(self, server: viser.ViserServer, urdf: yourdfpy.URDF) -> dict[str, Any]:
        """A translucent purple ball on each actuated joint of the arm (child of the joint's
        frame, so it moves with the arm); only the attended joint's is shown."""
        frames = getattr(self.arm.vurdf, "_joint_frames", None)
        joints = list(urdf.joint_map.values())
        if frames is None or len(frames) != len(joints):
            return {}
        out: dict[str, Any] = {}
        for joint, frame in zip(joints, frames, strict=True):
            if joint.name in self.urdf_joints and joint.mimic is None:
                out[joint.name] = server.scene.add_icosphere(
                    f"{frame.name}/attended", radius=0.035, color=_ATTENDED, opacity=0.55, visible=False)
        return out

    def highlight(self, joint: str | None) -> None:
        """Show the attended joint's highlight (None: none)."""
        if joint == self._highlighted:
            return
        if self._highlighted in self._highlights:
            self._highlights[self._highlighted].visible = False
        if joint in self._highlights:
            self._highlights[joint].visible = True
        self._highlighted = joint

    # -- joint vectors -------------------------------------------------------------
    def urdf_cfg(self, angles_all_rad: Sequence[float]) -> np.ndarray:
        q = np.asarray(angles_all_rad, dtype=np.float64)
        return np.where(self._cols >= 0, q[np.maximum(self._cols, 0)], 0.0)

    def ghost_cfg(self, cfg: np.ndarray, ghost_rad: Sequence[float]) -> np.ndarray:
        """The arm's configuration ``cfg`` with the task joints at ``ghost_rad``."""
        g = cfg.copy()
        pred = np.asarray(ghost_rad, dtype=np.float64)
        if pred.shape == self._task_cols.shape:  # before a task is set: no prediction to show
            g[self._task_cols] = pred
        return g

    def tip_points(self, q_task: np.ndarray, cfg: np.ndarray) -> np.ndarray:
        """Tip positions ``(T, 3)`` for task-joint angles ``(T, n_task)``, other joints as in ``cfg``."""
        q_task = np.atleast_2d(np.asarray(q_task, dtype=np.float64))
        Q = np.repeat(cfg[None, :], q_task.shape[0], axis=0)
        Q[:, self._task_cols] = q_task[:, : len(self._task_cols)]
        return self.kin.tip_positions(Q)

    # -- per tick -------------------------------------------------------------------
    def set_pose(self, angles_all_rad: Sequence[float], ghost_rad: Sequence[float],
                 angles_rad: Sequence[float], task: Mapping[str, Any], attended: str | None = None) -> None:
        """Arm, ghost (task joints at ``ghost_rad``: where they are headed), the attended
        joint's highlight and task markers for one snapshot (call inside ``server.atomic()``)."""
        cfg = self.urdf_cfg(angles_all_rad)
        self.highlight(attended)
        self.arm.update(cfg)
        if self._ghost_on:
            self.ghost.update(self.ghost_cfg(cfg, ghost_rad))
        if self._layout is None:
            return
        key = tuple(np.round(np.delete(cfg, self._task_cols), 2))
        if key != self._others_key:  # a joint outside the task moved: re-place the task
            self._others_key = key
            self._place_task(cfg)
        q = np.asarray(angles_rad, dtype=np.float64)
        if self._layout["kind"] == "waypoints":
            names = list(self._layout["waypoints"])
            centres = np.array([self._layout["waypoints"][n] for n in names], dtype=np.float64)
            inside = within_tolerance(q, centres, float(self._layout["tolerance_rad"]))
            target = task.get("target")
            for name, ok in zip(names, inside, strict=True):
                color = _GREEN if ok else (_ORANGE if name == target else _RED)
                if self._wp_state.get(name) != color:
                    self._wp_state[name] = color
                    self._wp_handles[name].color = color
            if self._object is not None:
                self._place_object(task, q, cfg)
        else:
            touching = bool(task.get("touching", False))
            if touching != self._touching:
                self._touching = touching
                rgb = np.array(_CONTACT if touching else _WALL, dtype=np.uint8)
                for h, _ in self._walls:
                    h.colors = np.broadcast_to(rgb, h.points.shape).copy()

    def _place_object(self, task: Mapping[str, Any], q: np.ndarray, cfg: np.ndarray) -> None:
        """The object at its waypoint's tip position, or at the tip while it is carried."""
        assert self._layout is not None
        place = object_place(self._layout, task)
        if place is None:
            return
        where, waypoint = place
        if where == "hand":
            self._object.position = tuple(self.tip_points(q[None, :], cfg)[0])
        elif place != self._object_at:
            self._object.position = tuple(self.tip_points(np.array([self._layout["waypoints"][waypoint]]), cfg)[0])
        self._object_at = place

    def set_trail(self, history_angles_rad: np.ndarray, cfg: np.ndarray) -> None:
        """The tip's path over the given recent angles ``(T, n_task)``, fading into the past."""
        if not self._trail_on or self._layout is None or len(history_angles_rad) < 2:
            return
        p = self.tip_points(history_angles_rad, cfg)
        seg = np.stack([p[:-1], p[1:]], axis=1)
        age = np.linspace(0.0, 1.0, len(seg))[:, None]  # 0: oldest
        old, new = np.array([150, 190, 240]), np.array([28, 79, 216])
        rgb = (old + age * (new - old)).astype(np.uint8)
        self.trail.points = seg
        self.trail.colors = np.repeat(rgb[:, None, :], 2, axis=1)
        self.trail.visible = True

    def show_ghost(self, on: bool) -> None:
        self._ghost_on = on
        self.ghost.vurdf.show_visual = on

    def show_trail(self, on: bool) -> None:
        self._trail_on = on
        self.trail.visible = on and self._layout is not None

    # -- the task ---------------------------------------------------------------------
    def set_task(self, layout: Mapping[str, Any], angles_all_rad: Sequence[float]) -> None:
        """Replace the task markers with those of ``layout`` (a ``Task.layout()`` dict)."""
        for h in self._task_nodes:
            h.remove()
        self._task_nodes.clear()
        self._wp_handles.clear()
        self._wp_state.clear()
        self._walls.clear()
        self._barriers.clear()
        self._touching = False
        self._object = None
        self._object_at = None
        self._layout = dict(layout)
        self._task_cols = np.array([self.urdf_joints.index(j) for j in layout["joints"]], dtype=int)
        cfg = self.urdf_cfg(angles_all_rad)
        self._others_key = tuple(np.round(np.delete(cfg, self._task_cols), 2))
        s = self.server.scene
        if layout["kind"] == "waypoints":
            for name in layout["waypoints"]:
                h = s.add_icosphere(f"/task/waypoint_{name}", radius=0.012, color=_RED, opacity=0.85,
                                    subdivisions=2, cast_shadow=False)
                label = s.add_label(f"/task/waypoint_{name}/label", f"{name}", position=(0.0, 0.0, 0.03),
                                    font_screen_scale=1.1)
                self._wp_handles[name] = h
                self._task_nodes += [label, h]
            if object_place(layout, {}) is not None:
                d = _OBJECT_SIZE_M
                self._object = s.add_box("/task/object", color=_OBJECT, dimensions=(d, d, d), cast_shadow=False)
                self._task_nodes.append(self._object)
        else:
            for name, wall in zip(("left", "right"), corridor_walls(np.asarray(layout["centerline"]),
                                                                   float(layout["half_width_rad"])), strict=True):
                h = s.add_line_segments(f"/task/wall_{name}", np.zeros((1, 2, 3)), _WALL, thickness=0.004)
                self._walls.append((h, resample_polyline(wall, 0.005)))
                self._task_nodes.append(h)
            for name, color in (("start", _BARRIER_START), ("turn", _BARRIER_TURN)):
                h = s.add_icosphere(f"/task/barrier_{name}", radius=0.012, color=color, opacity=0.9,
                                    subdivisions=2, cast_shadow=False)
                self._barriers.append(h)
                self._task_nodes.append(h)
        self._place_task(cfg)

    def _place_task(self, cfg: np.ndarray) -> None:
        lay = self._layout
        assert lay is not None
        if lay["kind"] == "waypoints":
            names = list(lay["waypoints"])
            pts = self.tip_points(np.array([lay["waypoints"][n] for n in names]), cfg)
            for name, p in zip(names, pts, strict=True):
                self._wp_handles[name].position = tuple(p)
            self._object_at = None  # re-placed at the next pose
        else:
            color = np.array(_CONTACT if self._touching else _WALL, dtype=np.uint8)
            for h, q in self._walls:
                p = self.tip_points(q, cfg)
                h.points = np.stack([p[:-1], p[1:]], axis=1)
                h.colors = np.broadcast_to(color, h.points.shape).copy()
            b = lay["barriers"]
            pts = self.tip_points(np.array([b["start"], b["turn"]]), cfg)
            for h, p in zip(self._barriers, pts, strict=True):
                h.position = tuple(p)

    def remove(self) -> None:
        for h in self._task_nodes:
            h.remove()
        self._task_nodes.clear()
