"""The dashboard's views of tasks of more than two joints (issue 10): the joint-space
chart in a chosen pair of joints, and the pick-and-place object in the 3-D scene."""

from __future__ import annotations

import numpy as np
import pytest
import viser

from app.live.dashboard import Dashboard
from app.live.dashboard._joint_space import JointSpaceChart, joint_pairs, pair_label
from app.live.dashboard._scene import ArmScene
from app.live.dashboard._task_object import grasp_legs, object_place
from app.live.loop import ControlLoop
from app.live.loop_config import LoopConfig
from app.tasks import load_task
from app.tasks.geometry import Polyline


@pytest.fixture()
def server():  # type: ignore[no-untyped-def]
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def test_the_pairs_a_chart_can_show() -> None:
    assert joint_pairs(["a", "b"]) == [(0, 1)]
    assert joint_pairs(["a", "b", "c"]) == [(0, 1), (0, 2), (1, 2)]
    assert len(joint_pairs(["a", "b", "c", "d", "e"])) == 10
    assert joint_pairs(["a"]) == []
    assert pair_label(["shoulder", "elbow", "hand"], (1, 2)) == "elbow / hand"


def _layers(chart: JointSpaceChart, *args, **kw) -> list[tuple[np.ndarray, np.ndarray]]:  # type: ignore[no-untyped-def]
    """The chart's data as (x, y) per series (NaN-free points only), in series order."""
    x, *ys = chart.data(*args, **kw)
    return [(x[np.isfinite(y)], y[np.isfinite(y)]) for y in ys]


def test_a_chosen_pair_projects_everything_on_its_plane(server: viser.ViserServer) -> None:
    layout = load_task("corridor3").layout()
    chart = JointSpaceChart(server.gui, layout, pair=(1, 2))
    assert chart.handle.axes[0]["label"].startswith("elbow") and chart.handle.axes[1]["label"].startswith("wrist")
    lo = np.array([layout["joint_range"][j][0] for j in layout["joints"]])
    hi = np.array([layout["joint_range"][j][1] for j in layout["joints"]])
    q = 0.5 * (lo + hi) + np.array([0.01, 0.02, -0.03])
    path = np.array([q, q + 0.01])
    layers = _layers(chart, q, q + np.array([0.0, 0.05, 0.04]), 2, path)
    n_static = len(chart._static)
    strip, _contact, recent, pred, current, _within = layers[n_static:]
    np.testing.assert_allclose(np.concatenate(current), [q[1], q[2]])
    np.testing.assert_allclose(np.concatenate(pred), [q[1] + 0.05, q[2] + 0.04])
    np.testing.assert_allclose(np.sort(recent[0]), np.sort(path[:, 1]))
    # the attended joint (wrist, on the y axis) moves along a vertical strip through the point
    np.testing.assert_allclose(np.concatenate(strip), [q[1], q[1], lo[2], hi[2]])
    # the joint off the plane (shoulder) has no strip
    assert _layers(chart, q, q, 0, path)[n_static][0].size == 0
    # the walls lie half a width from the centreline's projection on this plane
    c = np.asarray(layout["centerline"])[:, [1, 2]]
    keep = np.concatenate(([True], np.linalg.norm(np.diff(c, axis=0), axis=1) > 1e-9))
    line = Polyline(c[keep])
    for wall in chart.walls:
        d, _ = line.project(wall[:, :2])
        assert d.max() <= layout["half_width_rad"] + 1e-9
    # a wall contact finds the nearer wall in the plane (it compared 3-D wall points with the
    # plane's 2-D point and raised)
    touching = _layers(chart, q, q, 2, path, touching=True)
    np.testing.assert_allclose(np.concatenate(touching[n_static + 4]), [q[1], q[2]])
    with pytest.raises(ValueError, match="not two of the task's 3 joints"):
        JointSpaceChart(server.gui, layout, pair=(0, 3))


def test_waypoints_in_a_chosen_pair(server: viser.ViserServer) -> None:
    layout = load_task("pick_and_place").layout()
    chart = JointSpaceChart(server.gui, layout, pair=(2, 3))  # wrist flexion / hand
    grip = np.array(layout["waypoints"]["grip"])
    layers = _layers(chart, grip, grip, 3, np.zeros((0, 4)), target="grip")
    n_static = len(chart._static)
    _strip, outside, inside, target = layers[n_static: n_static + 4]
    np.testing.assert_allclose(np.concatenate(target), [grip[2], grip[3]])
    # within tolerance is decided in the full 4-D space: only the waypoints at the grip itself
    at_grip = [n for n, c in layout["waypoints"].items() if np.linalg.norm(np.array(c) - grip) <= 0.0175]
    assert inside[0].size == len(at_grip) and outside[0].size == len(layout["waypoints"]) - len(at_grip)


def test_where_the_object_is_through_a_circuit() -> None:
    layout = load_task("pick_and_place").layout()
    names = [leg["to"] for leg in layout["legs"]]
    close, release = grasp_legs(layout)  # type: ignore[misc]
    assert names[close] == "grip" and names[release] == "release"
    assert object_place(layout, {"leg": -1, "carrying": False}) == ("pick", "grip")
    assert object_place(layout, {"leg": close, "carrying": False}) == ("pick", "grip")
    assert object_place(layout, {"leg": close + 1, "carrying": True}) == ("hand", None)
    assert object_place(layout, {"leg": release, "carrying": True}) == ("hand", None)
    assert object_place(layout, {"leg": release + 1, "carrying": False}) == ("placed", "release")
    assert object_place(layout, {"leg": 0, "carrying": False}) == ("pick", "grip")  # the next circuit
    # tasks that grip nothing have no object
    assert object_place(load_task("waypoints").layout(), {"leg": 0}) is None
    assert object_place({"legs": [{"to": "a", "grasp": "close"}]}, {}) is None  # never released


def test_the_scene_draws_the_object_where_it_is(server: viser.ViserServer) -> None:
    task = load_task("pick_and_place")
    layout = task.layout()
    scene = ArmScene(server, "bento_arm", ["shoulder", "elbow", "wrist_rotation", "wrist_flexion", "hand"],
                     np.zeros(5))
    scene.set_task(layout, np.zeros(5))
    assert scene._object is not None
    wp = layout["waypoints"]

    def pose(q: np.ndarray, progress: dict[str, object]) -> np.ndarray:
        full = np.zeros(5)
        full[[0, 1, 3, 4]] = q
        scene.set_pose(full, full[[0, 1, 3, 4]], q, progress)
        return np.asarray(scene._object.position)

    cfg = scene.urdf_cfg(np.zeros(5))
    at_grip = scene.tip_points(np.array([wp["grip"]]), cfg)[0]
    np.testing.assert_allclose(pose(np.array(wp["home"]), {"leg": 0, "carrying": False}), at_grip, atol=1e-6)
    carried = np.array(wp["carried"])
    np.testing.assert_allclose(pose(carried, {"leg": 5, "carrying": True}),
                               scene.tip_points(carried[None, :], cfg)[0], atol=1e-6)
    at_release = scene.tip_points(np.array([wp["release"]]), cfg)[0]
    np.testing.assert_allclose(pose(np.array(wp["retract"]), {"leg": 7, "carrying": False}), at_release, atol=1e-6)
    assert np.linalg.norm(at_release - at_grip) > 0.05  # it was carried somewhere else
    # a maze has no object
    scene.set_task(load_task("corridor3").layout(), np.zeros(5))
    assert scene._object is None


def test_the_dashboard_offers_the_pairs_and_redraws_the_chosen_one() -> None:
    loop = ControlLoop(LoopConfig(task="corridor3", record_dir=None, checkpoint_path=None))
    dash = Dashboard(loop, port=0)
    dash.start()
    try:
        dash._stop.set()  # drive the update by hand: no thread racing the assertions
        assert dash._thread is not None
        dash._thread.join(timeout=5.0)
        assert dash.pair_chooser is not None
        assert tuple(dash.pair_chooser.options) == ("shoulder / elbow", "shoulder / wrist_flexion",
                                                     "elbow / wrist_flexion")
        assert dash.joint_space is not None and dash.joint_space.pair == (0, 1)
        dash.pair_chooser.value = "elbow / wrist_flexion"
        due = {"space": 0.0, "trace": 0.0, "status": 0.0, "sync": 0.0}
        dash._tick(due, -1)
        assert dash.joint_space.pair == (1, 2)
        assert dash.joint_space.handle.axes[0]["label"].startswith("elbow")
        # two joints: nothing to choose
        loop.set_task("waypoints")
        dash._tick(due, -1)
        assert dash.pair_chooser is None and dash.joint_space.pair == (0, 1)
    finally:
        dash.stop()
        loop.stop(checkpoint=False)


def test_the_what_to_do_now_line_in_a_3d_corridor_names_the_joint_the_corridor_needs() -> None:
    from app.live.guidance import next_step

    layout = load_task("corridor3").layout()
    joints = layout["joints"]
    c = np.asarray(layout["centerline"])
    # at the first corner, heading for the turn barrier: the next corner is ahead along
    # the joint with the largest remaining offset (possibly the third)
    for k in range(1, len(c) - 1):
        err = c[k + 1] - c[k]
        line = next_step(task={"kind": "maze", "target": "turn"}, angles_rad=c[k].tolist(), attended_index=0,
                         joints=joints, layout=layout)
        want = joints[int(np.argmax(np.abs(err)))].replace("_", " ")
        assert want in line, (k, line)
