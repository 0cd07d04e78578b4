"""Arm configuration as data: ``arm_models/<arm>/calibration.json``.

A lab describes its own arm without code: per joint the servo id, the tick that
means 0 rad, the direction, the software limits in ticks and a speed cap. The
format (all keys required unless marked optional)::

    {"name": "bento_arm", "urdf": "bento_arm.urdf", "ticks_per_rev": 4096,
     "limit_margin_ticks": 10, "max_temperature_c": 80,
     "joints": [{"name": "shoulder", "servo_id": 1, "zero_tick": 2048,
                 "direction": 1, "min_tick": 1170, "max_tick": 2931,
                 "speed_cap_rad_s": 2.0, "label": "...", "servo_model": "MX-106"}, ...]}

Radians: ``rad = direction * (tick - zero_tick) * 2 pi / ticks_per_rev``. The
limits used for control are the tick limits shrunk by ``limit_margin_ticks``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from app.resources import arm_models_dir

__all__ = ["ARM_MODELS_DIR", "ArmConfig", "JointConfig", "load_arm_config", "arm_dir"]

ARM_MODELS_DIR = arm_models_dir()


@dataclass(frozen=True)
class JointConfig:
    """One joint's calibration."""

    name: str
    servo_id: int
    zero_tick: int
    direction: int
    min_tick: int
    max_tick: int
    speed_cap_rad_s: float
    label: str = ""
    servo_model: str = ""


@dataclass(frozen=True)
class ArmConfig:
    """An arm: joints in id order, tick <-> radian conversion and limits."""

    name: str
    joints: tuple[JointConfig, ...]
    ticks_per_rev: int = 4096
    limit_margin_ticks: int = 10
    max_temperature_c: float = 80.0
    urdf: str = ""
    directory: Path | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def rad_per_tick(self) -> float:
        return 2.0 * math.pi / self.ticks_per_rev

    def index(self, name: str) -> int:
        """Position of joint ``name``; ValueError naming the known joints otherwise."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(f"unknown joint {name!r}; this arm has {list(self.joint_names)}") from None

    def ticks_to_rad(self, ticks: np.ndarray) -> np.ndarray:
        z = np.array([j.zero_tick for j in self.joints], dtype=np.float64)
        d = np.array([j.direction for j in self.joints], dtype=np.float64)
        return d * (np.asarray(ticks, dtype=np.float64) - z) * self.rad_per_tick

    def rad_to_ticks(self, rad: np.ndarray) -> np.ndarray:
        """Radians to (float) ticks; round and clip at the caller, which knows why."""
        z = np.array([j.zero_tick for j in self.joints], dtype=np.float64)
        d = np.array([j.direction for j in self.joints], dtype=np.float64)
        return z + d * np.asarray(rad, dtype=np.float64) / self.rad_per_tick

    def limits_rad(self, *, margin: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) joint limits in radians, shrunk by the tick margin when ``margin``."""
        m = self.limit_margin_ticks if margin else 0
        a = self.ticks_to_rad(np.array([j.min_tick + m for j in self.joints]))
        b = self.ticks_to_rad(np.array([j.max_tick - m for j in self.joints]))
        return np.minimum(a, b), np.maximum(a, b)

    @property
    def speed_cap_rad_s(self) -> np.ndarray:
        return np.array([j.speed_cap_rad_s for j in self.joints], dtype=np.float64)

    @property
    def urdf_path(self) -> Path | None:
        return None if self.directory is None or not self.urdf else self.directory / self.urdf


def arm_dir(arm: str) -> Path:
    """Folder of arm ``arm`` under ``arm_models/`` (or a path to such a folder)."""
    p = Path(arm)
    if p.is_dir():
        return p
    d = ARM_MODELS_DIR / arm
    if not d.is_dir():
        known = sorted(x.name for x in ARM_MODELS_DIR.iterdir() if (x / "calibration.json").is_file())
        raise ValueError(f"unknown arm {arm!r}; known arms: {known}")
    return d


@lru_cache(maxsize=16)
def load_arm_config(arm: str = "bento_arm") -> ArmConfig:
    """Read and validate ``arm_models/<arm>/calibration.json``."""
    d = arm_dir(arm)
    raw = json.loads((d / "calibration.json").read_text())
    joints = []
    for j in raw["joints"]:
        jc = JointConfig(
            name=str(j["name"]), servo_id=int(j["servo_id"]), zero_tick=int(j["zero_tick"]),
            direction=int(j["direction"]), min_tick=int(j["min_tick"]), max_tick=int(j["max_tick"]),
            speed_cap_rad_s=float(j["speed_cap_rad_s"]), label=str(j.get("label", "")),
            servo_model=str(j.get("servo_model", "")),
        )
        if jc.direction not in (-1, 1):
            raise ValueError(f"joint {jc.name}: direction must be 1 or -1")
        if not jc.min_tick < jc.max_tick:
            raise ValueError(f"joint {jc.name}: min_tick must be below max_tick")
        if not jc.speed_cap_rad_s > 0:
            raise ValueError(f"joint {jc.name}: speed_cap_rad_s must be positive")
        joints.append(jc)
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate joint names in {d / 'calibration.json'}")
    return ArmConfig(
        name=str(raw.get("name", d.name)), joints=tuple(joints),
        ticks_per_rev=int(raw.get("ticks_per_rev", 4096)),
        limit_margin_ticks=int(raw.get("limit_margin_ticks", 10)),
        max_temperature_c=float(raw.get("max_temperature_c", 80.0)),
        urdf=str(raw.get("urdf", "")), directory=d,
    )
