"""Tests of layout loading (app.tasks.load_task, task_from_dict)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.tasks import LAYOUTS_DIR, MazeTask, WaypointTask, available_layouts, load_task, task_from_dict

WAYPOINTS = json.loads((LAYOUTS_DIR / "waypoints.json").read_text())
MAZE = json.loads((LAYOUTS_DIR / "maze.json").read_text())


def test_builtin_layouts_load() -> None:
    names = available_layouts()
    assert {"waypoints", "maze", "waypoints_wide", "maze_descent"} <= set(names)
    for name in names:
        raw = json.loads((LAYOUTS_DIR / f"{name}.json").read_text())
        task = load_task(name)
        assert task.name == raw["name"]
        assert task.kind == raw["type"]
        assert task.joints == tuple(raw["joints"])
        assert_allclose(task.lo_rad, [raw["joint_range"][j][0] for j in raw["joints"]])
        assert_allclose(task.hi_rad, [raw["joint_range"][j][1] for j in raw["joints"]])
        assert np.all(task.start_rad >= task.lo_rad) and np.all(task.start_rad <= task.hi_rad)


def test_builtin_waypoints_match_the_paper_circuit() -> None:
    t = load_task("waypoints")
    assert isinstance(t, WaypointTask)
    assert [leg.to for leg in t.legs] == ["2", "3", "2", "1"]
    assert t.hold_s == 3.0 and t.start == "1"
    assert_allclose(t.start_rad, t.waypoints["1"])
    m = load_task("maze")
    assert isinstance(m, MazeTask)
    assert m.hold_s == 5.0
    assert_allclose(m.start_rad, m.centerline.points[0])


def test_json_path(tmp_path: Path) -> None:
    raw = copy.deepcopy(WAYPOINTS)
    raw["name"] = "mine"
    raw["hold_s"] = 1.5
    raw["circuit"] = [{"to": "2"}, {"to": "1", "order": ["shoulder"]}]
    p = tmp_path / "mine.json"
    p.write_text(json.dumps(raw))
    for arg in (p, str(p)):
        t = load_task(arg)
        assert isinstance(t, WaypointTask)
        assert t.name == "mine" and t.hold_s == 1.5
        assert [leg.order for leg in t.legs] == [("shoulder", "elbow"), ("shoulder", "elbow")]


def test_maze_hold_defaults_to_five_seconds(tmp_path: Path) -> None:
    raw = copy.deepcopy(MAZE)
    del raw["hold_s"]
    assert task_from_dict(raw).hold_s == 5.0
    raw2 = copy.deepcopy(WAYPOINTS)
    del raw2["hold_s"]
    assert task_from_dict(raw2).hold_s == 3.0


def test_unknown_task_names_the_builtins() -> None:
    with pytest.raises(ValueError, match=r"unknown task 'nope'.*waypoints"):
        load_task("nope")


def test_missing_json_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no layout file"):
        load_task(tmp_path / "absent.json")


def test_invalid_json(tmp_path: Path) -> None:
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_task(p)


def _edit(base: dict, fn) -> dict:
    raw = copy.deepcopy(base)
    fn(raw)
    return raw


INVALID = [
    (_edit(WAYPOINTS, lambda r: r.pop("waypoints")), "waypoints"),
    (_edit(WAYPOINTS, lambda r: r.pop("joint_range")), "joint_range"),
    (_edit(WAYPOINTS, lambda r: r.pop("circuit")), "circuit"),
    (_edit(WAYPOINTS, lambda r: r["joint_range"].pop("elbow")), "elbow"),
    (_edit(WAYPOINTS, lambda r: r["waypoints"].update({"3": [0.0, 0.9]})), "waypoint 3 lies outside joint_range"),
    (_edit(WAYPOINTS, lambda r: r["waypoints"].update({"2": [0.0]})), "waypoint 2: needs 2 coordinates"),
    (_edit(WAYPOINTS, lambda r: r["circuit"].pop()), "must end at the start"),
    (_edit(WAYPOINTS, lambda r: r["circuit"].insert(0, {"to": "7"})), "unknown waypoint '7'"),
    (_edit(WAYPOINTS, lambda r: r["circuit"][0].update({"order": ["knee"]})), "knee"),
    (_edit(WAYPOINTS, lambda r: r.update({"start": "9"})), "start waypoint '9'"),
    (_edit(WAYPOINTS, lambda r: r.update({"tolerance_rad": 0})), "tolerance_rad"),
    (_edit(WAYPOINTS, lambda r: r.update({"hold_s": -1})), "hold_s"),
    (_edit(WAYPOINTS, lambda r: r["joint_range"].update({"elbow": [0.5, 0.1]})), "lo < hi"),
    (_edit(WAYPOINTS, lambda r: r.update({"joints": ["elbow", "elbow"]})), "distinct"),
    (_edit(WAYPOINTS, lambda r: r.update({"type": "labyrinth"})), "layout type"),
    (_edit(WAYPOINTS, lambda r: r.pop("type")), "layout type"),
    (_edit(MAZE, lambda r: r.pop("centerline")), "centerline"),
    (_edit(MAZE, lambda r: r.update({"centerline": [[0.0, 0.1], [2.0, 0.1]]})), "outside joint_range"),
    (_edit(MAZE, lambda r: r.update({"centerline": [[0.0, 0.1]]})), "two points"),
    (_edit(MAZE, lambda r: r.update({"half_width_rad": 0.0})), "half_width_rad"),
    (_edit(MAZE, lambda r: r.update({"joints": ["shoulder"]})), "two or more joints"),
]


@pytest.mark.parametrize("raw,match", INVALID, ids=[m for _, m in INVALID])
def test_invalid_layouts_raise_clear_errors(tmp_path: Path, raw: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        task_from_dict(raw)
    p = tmp_path / "layout.json"
    p.write_text(json.dumps(raw))
    with pytest.raises(ValueError, match=match):
        load_task(p)
