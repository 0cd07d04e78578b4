"""The N-joint tasks: pick_and_place (grasps) and corridor3 (a maze in 3-D), on scripted paths."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from app.tasks import MazeTask, WaypointTask, load_task, task_from_dict

DT = 1 / 30


def hold(q: np.ndarray, seconds: float) -> list[np.ndarray]:
    return [np.asarray(q, dtype=np.float64)] * round(seconds / DT)


def move(a: np.ndarray, b: np.ndarray, seconds: float) -> list[np.ndarray]:
    n = round(seconds / DT)
    return [a + (b - a) * k / n for k in range(1, n + 1)]


def run(task, path: list[np.ndarray]) -> list:
    events = []
    for i, q in enumerate(path):
        events += task.update(i * DT, q)
    return events


@pytest.fixture
def pnp() -> WaypointTask:
    t = load_task("pick_and_place")
    assert isinstance(t, WaypointTask)
    return t


def circuit(task: WaypointTask, skip: str | None = None) -> list[np.ndarray]:
    wp = task.waypoints
    path = hold(wp[task.start], 3.5)
    for leg in task.legs:
        if leg.to == skip:
            continue
        path += move(path[-1], wp[leg.to], 1.0) + hold(wp[leg.to], 3.5)
    return path


def test_pick_and_place_is_four_joints_with_the_hand(pnp: WaypointTask) -> None:
    assert pnp.joints == ("shoulder", "elbow", "wrist_flexion", "hand")
    assert [leg.grasp for leg in pnp.legs] == ["", "", "close", "", "", "", "open", "", ""]
    # the grip is the object's pose with the hand closed; it stays closed until the release
    wp = pnp.waypoints
    assert np.array_equal(wp["grip"][:3], wp["object"][:3])
    assert wp["grip"][3] > wp["object"][3] + 0.5
    assert all(wp[name][3] == wp["grip"][3] for name in ("lifted", "carried", "placed"))


def test_a_scripted_pick_and_place_circuit_completes_one_grasp(pnp: WaypointTask) -> None:
    path = circuit(pnp)
    path += circuit(pnp)[round(3.5 / DT):]  # a second circuit, chained
    run(pnp, path)
    assert len(pnp.circuits) == 2
    assert [c.grasps for c in pnp.circuits] == [1, 1]


def test_no_grasp_without_holding_the_grip(pnp: WaypointTask) -> None:
    # Releasing at the place without having held the grip is no grasp: hold the grip too
    # briefly (the leg never completes), so the circuit never gets past it.
    wp = pnp.waypoints
    path = hold(wp["home"], 3.5) + move(wp["home"], wp["above"], 1.0) + hold(wp["above"], 3.5)
    path += move(wp["above"], wp["object"], 1.0) + hold(wp["object"], 3.5)
    path += move(wp["object"], wp["grip"], 1.0) + hold(wp["grip"], 1.0)  # let go before the hold time
    for a, b in (("grip", "lifted"), ("lifted", "carried"), ("carried", "placed"), ("placed", "release")):
        path += move(wp[a], wp[b], 1.0) + hold(wp[b], 3.5)
    run(pnp, path)
    assert not pnp.carrying and pnp.circuit_grasps == 0 and pnp.target_name == "grip"


def test_the_hand_target_needs_the_grip_angle(pnp: WaypointTask) -> None:
    wp = pnp.waypoints
    half_closed = wp["grip"].copy()
    half_closed[3] = 0.5 * (wp["object"][3] + wp["grip"][3])
    path = hold(wp["home"], 3.5) + move(wp["home"], wp["above"], 1.0) + hold(wp["above"], 3.5)
    path += move(wp["above"], wp["object"], 1.0) + hold(wp["object"], 3.5)
    path += move(wp["object"], half_closed, 1.0) + hold(half_closed, 4.0)
    run(pnp, path)
    assert pnp.target_name == "grip" and not pnp.carrying


@pytest.fixture
def corridor() -> MazeTask:
    t = load_task("corridor3")
    assert isinstance(t, MazeTask)
    return t


def corridor_circuit(task: MazeTask, detour: np.ndarray | None = None) -> list[np.ndarray]:
    pts = task.centerline.points
    path = hold(pts[0], 5.5)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        path += move(a, b, 1.0)
        if detour is not None and np.array_equal(b, pts[2]):
            path += move(b, b + detour, 0.5) + move(b + detour, b, 0.5)
    path += hold(pts[-1], 5.5)
    for a, b in zip(pts[:0:-1], pts[-2::-1], strict=True):
        path += move(a, b, 1.0)
    return path + hold(pts[0], 5.5)


def test_corridor3_is_a_maze_in_three_joints(corridor: MazeTask) -> None:
    assert corridor.joints == ("shoulder", "elbow", "wrist_flexion")
    assert corridor.centerline.points.shape[1] == 3
    # every corner of the centreline moves more than one joint or a different one
    d = np.diff(corridor.centerline.points, axis=0)
    assert {int(j) for row in d for j in np.flatnonzero(np.abs(row) > 1e-9)} == {0, 1, 2}


def test_a_scripted_corridor3_circuit_along_the_centreline_has_no_contact(corridor: MazeTask) -> None:
    run(corridor, corridor_circuit(corridor))
    assert len(corridor.circuits) == 1
    assert corridor.circuits[0].contacts == 0


def test_leaving_the_tube_in_the_third_joint_is_one_contact(corridor: MazeTask) -> None:
    # Out of the corridor along the wrist only: in the shoulder/elbow projection the path
    # never leaves the centreline, so only a 3-D distance sees this contact.
    run(corridor, corridor_circuit(corridor, detour=np.array([0.0, 0.0, -0.1])))
    assert len(corridor.circuits) == 1
    assert corridor.circuits[0].contacts == 1
    assert corridor.wall_distance(corridor.centerline.points[2] + [0.0, 0.0, -0.1]) == pytest.approx(0.1)


def test_switching_time_runs_from_the_first_toggle_to_the_first_movement(corridor: MazeTask) -> None:
    run(corridor, hold(corridor.centerline.points[0], 5.5))  # circuit started
    assert corridor.in_circuit
    corridor.on_toggle(10.0)
    corridor.on_toggle(10.5)  # the same switch
    corridor.on_move(11.25)
    corridor.on_move(11.5)  # no switch in progress: nothing added
    corridor.on_toggle(20.0)
    corridor.on_move(20.5)
    assert corridor.circuit_switch_s == pytest.approx(1.75)
    assert corridor.circuit_toggles == 3


def _pnp_layout() -> dict:
    import json

    from app.tasks import LAYOUTS_DIR

    return json.loads((LAYOUTS_DIR / "pick_and_place.json").read_text())


def test_bad_grasp_and_orders_are_refused_with_a_clear_message() -> None:
    raw = _pnp_layout()
    bad = copy.deepcopy(raw)
    bad["circuit"][1]["grasp"] = "squeeze"
    with pytest.raises(ValueError, match="grasp must be \"close\" or \"open\", got 'squeeze'"):
        task_from_dict(bad)
    bad = copy.deepcopy(raw)
    bad["circuit"][0]["order"] = ["shoulder", "thumb"]
    with pytest.raises(ValueError, match=r"order names unknown joints \['thumb'\]"):
        task_from_dict(bad)
    bad = copy.deepcopy(raw)
    bad["circuit"][0]["order"] = ["shoulder", "shoulder"]
    with pytest.raises(ValueError, match="names a joint twice"):
        task_from_dict(bad)
    bad = copy.deepcopy(raw)
    bad["joints"] = ["shoulder", "elbow", "wrist_flexion", "hand", "hand"]
    with pytest.raises(ValueError, match="distinct joint names"):
        task_from_dict(bad)


def test_a_corridor_needs_one_coordinate_per_joint() -> None:
    import json

    from app.tasks import LAYOUTS_DIR

    raw = json.loads((LAYOUTS_DIR / "corridor3.json").read_text())
    raw["centerline"] = [p[:2] for p in raw["centerline"]]
    with pytest.raises(ValueError, match=r"centerline points need 3 coordinates \(one per joint\), got \(2,\)"):
        task_from_dict(raw)
    raw["joints"] = ["shoulder"]
    with pytest.raises(ValueError, match="two or more joints"):
        task_from_dict(raw)


def test_clothespin_uses_all_five_joints_and_a_scripted_circuit_is_one_grasp() -> None:
    t = load_task("clothespin")
    assert isinstance(t, WaypointTask)
    assert t.joints == ("shoulder", "elbow", "wrist_rotation", "wrist_flexion", "hand")
    # every leg moves one or two joints, the first of its instructed order
    prev = t.waypoints[t.start]
    for leg in t.legs:
        moved = {t.joints[j] for j in np.flatnonzero(t.waypoints[leg.to] != prev)}
        assert 1 <= len(moved) <= 2 and moved == set(leg.order[:len(moved)]), leg.to
        prev = t.waypoints[leg.to]
    run(t, circuit(t) + circuit(t)[round(3.5 / DT):])
    assert [c.grasps for c in t.circuits] == [1, 1]
