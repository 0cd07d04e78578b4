"""The arm-backend interface shared by the simulator and real arms.

A backend is a peer of the others behind four calls (lerobot's ``Robot`` shape):
``connect``, ``read`` (the joint state), ``send`` (joint velocity commands,
returning what was actually sent after the backend's own clipping) and
``disconnect``. Commands reaching ``send`` have already passed
:class:`app.control.safety.SafetyFilter`; backends clip again to their own
hardware limits because they are the last line.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple
from collections.abc import Callable

import numpy as np

from app.arms.config import ArmConfig

__all__ = ["ArmBackend", "ArmReading", "BackendError", "BACKENDS", "register_backend", "make_backend", "known_backends"]


class BackendError(RuntimeError):
    """A read or write to the arm failed; the session latches a safe state."""


class ArmReading(NamedTuple):
    """One joint-state sample, all arrays over the arm's joints in id order.

    (A NamedTuple: immutable and cheap to create once per control step.) The
    arrays belong to the reading: a backend returns fresh arrays each read and
    never writes to them afterwards (the session keeps views of them).
    """

    angles_rad: np.ndarray
    velocity_rad_s: np.ndarray
    time_s: float
    """When the sample was taken (backend clock)."""
    extra: dict[str, np.ndarray] | None = None
    """Backend-specific channels (load, temperature, ...)."""
    true_angles_rad: np.ndarray | None = None
    """Where the joints really were when the sample was taken, for backends that know
    it (the simulator: the angles before sensor noise); None for real arms. Task
    scoring uses it (what the arm did, not what the sensor said); the controller
    never sees it. See :mod:`app.session.scoring`."""


class ArmBackend(ABC):
    """A connection to an arm (simulated or real)."""

    config: ArmConfig

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.config.joint_names

    @abstractmethod
    def connect(self) -> None:
        """Open the connection; raise BackendError if the arm cannot be reached."""

    @abstractmethod
    def read(self) -> ArmReading:
        """The latest joint state; raise BackendError on failure."""

    @abstractmethod
    def send(self, velocity_rad_s: np.ndarray) -> np.ndarray:
        """Command joint velocities (all joints); return the command actually sent."""

    def hold(self) -> np.ndarray:
        """Command every joint to stay where it is."""
        return self.send(np.zeros(self.config.n_joints))

    @abstractmethod
    def disconnect(self) -> None:
        """Stop the arm and close the connection (idempotent)."""

    def __enter__(self) -> ArmBackend:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


BACKENDS: dict[str, Callable[..., ArmBackend]] = {}
"""Registry: backend name -> factory ``(config, *, clock, **options) -> ArmBackend``."""


def register_backend(name: str) -> Callable[[Callable[..., ArmBackend]], Callable[..., ArmBackend]]:
    def deco(factory: Callable[..., ArmBackend]) -> Callable[..., ArmBackend]:
        BACKENDS[name] = factory
        return factory

    return deco


def known_backends() -> list[str]:
    """Names of every backend (importing their modules registers them)."""
    _load_backends()
    return sorted(BACKENDS)


def make_backend(name: str, config: ArmConfig, **options: object) -> ArmBackend:
    """Build a registered backend; ValueError naming the known ones otherwise."""
    _load_backends()
    try:
        factory = BACKENDS[name]
    except KeyError:
        raise ValueError(f"unknown backend {name!r}; known: {sorted(BACKENDS)}") from None
    return factory(config, **options)


def _load_backends() -> None:
    import app.arms.sim  # noqa: F401  (registers "sim")
    # The servo backends import their optional dependency (pyserial) only when one is
    # built, so a missing package fails that backend alone, with a message saying so.
    import app.arms.brachioplexus  # noqa: F401  (registers "brachioplexus")
    import app.arms.dynamixel  # noqa: F401  (registers "dynamixel")
