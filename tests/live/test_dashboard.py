"""The viser dashboard without a browser: its update thread, the settings path of its
widgets, and the pure pieces it draws with (joint-space packing, corridor walls,
hindsight ideal outcomes, Table-I statistics)."""

from __future__ import annotations

import math

import time
from collections.abc import Callable, Iterator
from functools import partial
from typing import Any

import numpy as np
import pytest
import viser
import viser.transforms as vtf
import yourdfpy

from app.arms.kinematics import urdf_path
from app.learning.gvf import ideal_outcome
from app.live.dashboard import Dashboard
from app.live.dashboard._geometry import corridor_walls, resample_polyline
from app.live.dashboard._plots import (
    JointSpaceChart,
    decimate_index,
    hindsight_ideal_outcome,
    nice_symmetric_range,
    pack_layers,
)
from app.live.dashboard._scene import ArmScene
from app.live.dashboard._status import circuits_markdown, phase_stats
from app.live.loop import ControlLoop, LoopConfig
from app.live.settings import apply_settings, read_settings
from app.tasks import load_task
from app.tasks.geometry import Polyline
from tests.waiting import poll_until, wait_until


def _wait_for(cond: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    return poll_until(cond, timeout_s, 0.02)


@pytest.fixture
def running() -> Iterator[tuple[ControlLoop, Dashboard]]:
    loop = ControlLoop(LoopConfig(task="waypoints"))
    loop.start()
    dash = Dashboard(loop, port=0)
    dash.start()
    try:
        yield loop, dash
    finally:
        dash.stop()
        loop.stop()


# -- the live dashboard -------------------------------------------------------------------


def test_update_thread_runs_and_is_cheap(running: tuple[ControlLoop, Dashboard]) -> None:
    loop, dash = running
    assert 0 < dash.port < 65536
    assert dash.url == f"http://127.0.0.1:{dash.port}/"
    n0 = dash.ticks
    assert _wait_for(lambda: dash.ticks >= n0 + 15, 3.0)
    # The traces got the loop's history: angles are finite numbers, not the initial empty arrays.
    assert _wait_for(lambda: np.isfinite(dash.traces.joint_plots[0].data[1]).sum() > 5, 3.0)
    assert dash.errors == 0
    assert dash.update_cost_ms()["mean"] < 15.0


def test_arm_pose_matches_the_urdf() -> None:
    """The fast poser leaves every joint frame where yourdfpy's update_cfg would."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        names = ("shoulder", "elbow", "wrist_rotation", "wrist_flexion", "hand")
        scene = ArmScene(server, "bento_arm", names, [0.0] * 5)
        q = np.array([0.3, -0.2, 0.5, 0.7, 0.4])
        scene.set_pose(q, [0.1, 0.2], q[:2], {})
        path = urdf_path("bento_arm")
        ref = yourdfpy.URDF.load(str(path), filename_handler=partial(yourdfpy.filename_handler_magic,
                                                                     dir=str(path.parent)))
        ref.update_cfg(q)
        frames = scene.arm.vurdf._joint_frames
        assert len(frames) == len(ref.joint_map)
        for joint, frame in zip(ref.joint_map.values(), frames):
            T = ref.get_transform(joint.child, joint.parent)
            assert abs(float(vtf.SO3.from_matrix(T[:3, :3]).wxyz @ frame.wxyz)) == pytest.approx(1.0, abs=1e-9)
            np.testing.assert_allclose(frame.position, T[:3, 3], atol=1e-12)
    finally:
        server.stop()


def _type(field: Any, text: str) -> None:
    """As a browser sends it: the text after each keystroke (each runs on_update)."""
    for i in range(1, len(text) + 1):
        field.text.value = text[:i]


def test_typed_settings_apply_when_committed_exactly_as_typed(running: tuple[ControlLoop, Dashboard]) -> None:
    loop, dash = running
    c = dash.controls
    k = c.typed["k"]
    k.debounce_s = 30.0  # only Enter commits in this test
    events = lambda: [e.data for e in loop.session.events if e.kind == "settings"]  # noqa: E731
    n0 = len(events())
    k.text.value = ""
    _type(k, "0.1")  # passes through "0" and "0.": neither is applied nor refused
    assert len(events()) == n0 and k.state == "pending"
    k.commit()  # Enter
    assert read_settings(loop)["k"] == 0.1 and events()[n0:] == [{"k": 0.1}]
    assert k.state == "applied" and "k = 0.1" in k.marker.content

    k.text.value = ""
    _type(k, "2")  # k must be <= 1: refused, nothing changes, the field keeps "2"
    k.commit()
    assert read_settings(loop)["k"] == 0.1 and k.text.value == "2"
    assert k.state == "refused" and "k must be in (0, 1], got 2" in k.marker.content
    c.sync()
    assert k.text.value == "2"  # not overwritten while the loop's value is unchanged

    g = c.typed["gamma"]
    g.text.value = "0.9"
    g.commit()
    assert read_settings(loop)["gamma"] == pytest.approx([0.9, 0.9])
    g.text.value = "abc"
    g.commit()
    assert "not a number" in g.marker.content and read_settings(loop)["gamma"] == pytest.approx([0.9, 0.9])

    c.mode.value = "dpcc"
    c.learning.value = False
    assert read_settings(loop)["mode"] == "dpcc" and read_settings(loop)["learning"] is False


def test_a_pause_commits_the_typed_value(running: tuple[ControlLoop, Dashboard]) -> None:
    loop, dash = running
    lam = dash.controls.typed["lambda_"]
    lam.debounce_s = 0.2
    _type(lam, "0.75")
    assert read_settings(loop)["lambda"] != 0.75
    assert _wait_for(lambda: lam.state == "applied", 3.0)
    assert read_settings(loop)["lambda"] == 0.75


def test_widgets_follow_changes_made_elsewhere(running: tuple[ControlLoop, Dashboard],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    loop, dash = running
    syncs: list[float] = []
    sync = dash.controls.sync

    def counted(task_name: str) -> None:
        sync(task_name)
        syncs.append(time.monotonic())

    monkeypatch.setattr(dash.controls, "sync", counted)
    apply_settings(loop, {"k": 0.3, "input_source": "api"})  # as the HTTP API would
    assert _wait_for(lambda: dash.controls.k.value == "0.3"
                     and dash.controls.input_source.value == "api", 3.0)
    n = len(syncs)
    # Two more of the dashboard's sync passes (4 Hz, its own thread) after the widgets showed
    # the change: had showing it applied anything back, it would be in the events by now.
    wait_until(lambda: len(syncs) >= n + 2, 5.0, "two more dashboard sync passes")
    # Showing the loop's values applied nothing back: one settings change, the API's.
    assert [e.data for e in loop.session.events if e.kind == "settings"] == [{"k": 0.3, "input_source": "api"}]


def test_task_switch_redraws_the_task(running: tuple[ControlLoop, Dashboard]) -> None:
    loop, dash = running
    dash.controls.task.value = "maze"
    assert loop.snapshot.task["name"] == "maze" or _wait_for(lambda: loop.snapshot.task["name"] == "maze")
    assert _wait_for(lambda: dash.joint_space is not None and dash.joint_space.kind == "maze", 3.0)
    loop.call(lambda: loop.set_task("waypoints"))  # from elsewhere: the dropdown follows
    assert _wait_for(lambda: dash.controls.task.value == "waypoints" and dash.joint_space.kind == "waypoints", 3.0)


def test_stop_cleans_up() -> None:
    loop = ControlLoop(LoopConfig(task="waypoints"))
    dash = Dashboard(loop, port=0)
    with pytest.raises(RuntimeError):
        _ = dash.port
    dash.start()
    thread = dash._thread
    assert thread is not None and thread.is_alive()
    dash.stop()
    assert not thread.is_alive() and dash.server is None
    dash.stop()  # idempotent
    loop.stop()


def test_share_tunnel_is_refused(running: tuple[ControlLoop, Dashboard]) -> None:
    _, dash = running
    assert dash.server is not None
    assert dash.server.request_share_url() is None


def test_joint_space_view_marks_waypoints_and_the_attended_strip() -> None:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        layout = load_task("waypoints").layout()
        chart = JointSpaceChart(server.gui, layout)
        names = [s["label"] for s in chart.handle.series]
        col = {n: i for i, n in enumerate(names)}
        at_1 = np.array(layout["waypoints"]["1"]) + [0.005, 0.0]  # within 17.5 mrad of waypoint 1
        x, *ys = chart.data(at_1, at_1 + 0.1, 1, np.zeros((0, 2)), target="2")

        def points(label: str) -> np.ndarray:
            y = ys[col[label] - 1]
            keep = ~np.isnan(y)
            return np.column_stack([x[keep], y[keep]])

        np.testing.assert_allclose(points("within tolerance"), [layout["waypoints"]["1"]])
        assert len(points("waypoints")) == 2
        np.testing.assert_allclose(points("target"), [layout["waypoints"]["2"]])
        # Within tolerance the current marker is the green one (Fig. 3a), not the black one.
        assert len(points("current")) == 0
        np.testing.assert_allclose(points("current, within tolerance"), [at_1])
        # The elbow (index 1) is attended: a vertical strip through the current shoulder angle.
        strip = points("attended joint")
        np.testing.assert_allclose(strip[:, 0], at_1[0])
        np.testing.assert_allclose(strip[:, 1], layout["joint_range"]["elbow"])
        np.testing.assert_allclose(points("prediction"), [at_1 + 0.1])
    finally:
        server.stop()


# -- pure pieces ---------------------------------------------------------------------------


def test_pack_layers_shares_a_sorted_x_and_keeps_line_order() -> None:
    box = (np.array([0.0, 0.0, 1.0, 1.0]), np.array([0.0, 1.0, 1.0, 0.0]))
    dot = (np.array([0.5]), np.array([0.25]))
    x, y_box, y_dot = pack_layers([box, dot])
    np.testing.assert_array_equal(x, [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(y_box[~np.isnan(y_box)], [0.0, 1.0, 1.0, 0.0])  # drawing order kept
    np.testing.assert_array_equal(np.isnan(y_dot), [True, True, False, True, True])
    assert y_dot[2] == 0.25


def test_corridor_walls_lie_half_a_width_from_the_centreline() -> None:
    centre = np.array([[-0.35, 0.05], [-0.15, 0.05], [0.15, 0.30], [0.35, 0.30]])
    hw = 0.035
    line = Polyline(centre)
    for wall in corridor_walls(centre, hw):
        # The walls are the contact boundary: every vertex at hw (a miter corner: beyond),
        # and between vertices at most an arc chord's sagitta inside.
        d_vertex, _ = line.project(wall)
        assert np.all(d_vertex >= hw - 1e-9) and np.median(d_vertex) == pytest.approx(hw, abs=1e-9)
        d, _ = line.project(resample_polyline(wall, 0.002))
        assert np.all(d >= hw * np.cos(0.1) - 1e-9)
    left, right = corridor_walls(centre, hw)
    assert left[0] == pytest.approx([-0.35, 0.05 + hw]) and right[-1] == pytest.approx([0.35, 0.30 - hw])


def test_ideal_outcome_is_hidden_where_the_future_is_unknown() -> None:
    angle = np.linspace(0.0, 1.0, 200)
    g = hindsight_ideal_outcome(angle, 0.95)
    hidden = int(np.ceil(3 / 0.05))
    assert np.all(np.isnan(g[-hidden:])) and np.all(np.isfinite(g[:-hidden]))
    np.testing.assert_allclose(g[:-hidden], ideal_outcome(angle, 0.95)[:-hidden])


def test_decimation_keeps_the_newest_sample() -> None:
    idx, k = decimate_index(601, 300)
    assert k == 3 and idx[-1] == 600 and len(idx) <= 300 + 1
    assert np.all(np.diff(idx) == 3)


def test_td_range_is_sticky_and_nice() -> None:
    assert nice_symmetric_range(0.0031) == pytest.approx(0.005)
    assert nice_symmetric_range(0.0031, 0.01) == pytest.approx(0.01)  # kept: data still fits
    assert nice_symmetric_range(0.02, 0.01) == pytest.approx(0.05)  # outgrown: grows at once
    assert nice_symmetric_range(0.0001, 0.05) == pytest.approx(0.0002)  # far below: shrinks


def test_table_one_statistics() -> None:
    cs = [{"index": i, "phase": p, "toggles": t, "time_s": s, "contacts": c}
          for i, (p, t, s, c) in enumerate([("tpc", 8, 30.0, 1), ("tpc", 6, 26.0, 0), ("dpcc", 3, 22.0, 2)])]
    tpc = phase_stats(cs, "tpc")
    assert tpc["n"] == 2 and tpc["tog_mean"] == 7.0 and tpc["tog_min"] == 6
    assert tpc["tog_std"] == pytest.approx(np.std([8, 6], ddof=1))
    assert tpc["time_min"] == 26.0 and tpc["contacts_mean"] == 0.5
    assert phase_stats(cs, "dpcc")["tog_std"] == 0.0
    md = circuits_markdown(cs)
    assert "| TPC | 2 | 7.0 ± 1.4 (6) | 28.0 ± 2.8 (26.0) | 0.5 |" in md
    assert "| 3 | DPCC | – | 3 | 22.0 | 2 |" in md  # no k noted for these circuits


def test_circuit_table_shows_the_k_each_circuit_ran_with() -> None:
    cs = [{"index": i, "phase": p, "toggles": 5, "time_s": 20.0, "contacts": 0, "k": k, "mode": p}
          for i, (p, k) in enumerate([("tpc", 0.1), ("dpcc", 0.1), ("dpcc", 0.05)])]
    md = circuits_markdown(cs)
    assert "| 3 | DPCC | 0.05 | 5 | 20.0 | 0 |" in md and "| 2 | DPCC | 0.1 | 5 | 20.0 | 0 |" in md
    assert "DPCC circuits ran with different k" in md


def test_status_says_what_to_do_and_explains_a_fault(running: tuple[ControlLoop, Dashboard]) -> None:
    loop, dash = running
    from app.live.dashboard._status import status_html
    from app.live.session_service import guidance

    snap = loop.snapshot
    text = status_html(snap, next_step=guidance(loop, snap))
    assert "WHAT TO DO NOW" in text and 'data-testid="fault"' not in text
    loop.call(lambda: loop.session._latch(loop.clock.now(), "arm not following its commands (9 mrad off)", 0))
    assert _wait_for(lambda: dash.fault_reset.visible, 3.0)
    assert _wait_for(lambda: "press Reset fault" in dash.status.content, 3.0)
    dash._on_fault_reset()
    assert loop.session.fault is None
    assert _wait_for(lambda: not dash.fault_reset.visible, 3.0)


def test_joint_space_axes_are_equal_and_fit_a_flat_maze() -> None:
    from app.live.dashboard._plots import dot_text, equal_axes

    lo, hi = np.array([-0.45, -0.05]), np.array([0.45, 0.4])  # the maze: 0.9 x 0.45 rad
    (x0, x1), (y0, y1), aspect = equal_axes(lo, hi)
    assert (x1 - x0) / (y1 - y0) == pytest.approx(aspect)  # one scale on both axes
    assert aspect <= 1.3  # not a strip: the chart is at most 1.3 times as wide as high
    assert x0 < lo[0] and x1 > hi[0] and y0 < lo[1] and y1 > hi[1]  # the whole box fits
    xs, ys = dot_text("12", 0.0, 0.0, 0.01)
    assert len(xs) == 8 + 11 and xs.min() == 0.0 and ys.max() == pytest.approx(0.04)
    assert xs.max() == pytest.approx(0.06)  # the second digit starts 4 pitches right


def test_the_sync_leaves_an_edit_whose_callback_has_not_run_yet(running: tuple[ControlLoop, Dashboard]) -> None:
    """viser updates a field's value, then runs its callback on another thread: a sync pass
    between the two must not put the loop's value back into a field the person just cleared
    (it did once: "30" back in the cleared rate field, then "3025" typed)."""
    loop, dash = running
    c = dash.controls
    rate = c.typed["rate_hz"]
    before = read_settings(loop)["rate_hz"]
    rate._quiet.active = True  # the person's clear has reached the field; its callback has not run
    try:
        rate.text.value = ""
    finally:
        rate._quiet.active = False
    c.sync()
    assert rate.text.value == ""
    _type(rate, "25")  # the callbacks run: pending, then committed
    rate.commit()
    assert read_settings(loop)["rate_hz"] == 25.0 and rate.state == "applied"
    apply_settings(loop, {"rate_hz": before})  # set elsewhere (the API), after the quiet time
    rate.last_edit_s = -math.inf
    c.sync()
    assert float(rate.text.value) == before and rate.state == "idle"
