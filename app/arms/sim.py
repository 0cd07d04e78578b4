"""A kinematic simulator of an arm, behind the backend interface.

Each joint integrates its commanded velocity (``theta += v dt``) between calls,
with the velocity capped at the joint's speed cap and the angle held inside the
joint limits (a joint driven into a limit stops there). Options, all seeded:

* ``latency_s``: a command takes effect this long after it is sent;
* ``noise_std_rad``: Gaussian noise added to every angle reading (the reading's
  ``true_angles_rad`` holds the angles without it: task scoring uses those);
* ``watchdog_s``: stop by itself when no command arrived for this long (the
  servos' bus watchdog; the live loop turns it on);
* ``tracking_tolerance_rad``: let the session check that the arm follows its
  commands (catches stuck joints, latency spikes and sensor noise; the live loop
  turns it on);
* ``faults``: injected faults for tests and demonstrations of the safety layer
  (:data:`FAULTS`; also :meth:`SimulatedArm.inject_fault`): ``disconnect``
  (reads and writes fail), ``stuck:<joint>`` (that joint ignores commands),
  ``nan`` (a NaN reading), ``noise`` (0.05 rad sensor noise), ``latency``
  (commands take effect 0.5 s late), ``stale`` (the sensor stops updating),
  ``out_of_range`` (a reading beyond the joint limits).

Time comes from a clock object (:mod:`app.core.clock`), so the same simulator
runs headless on a simulated clock and live on the real one.
"""

from __future__ import annotations

import math
import operator
from collections import deque
from collections.abc import Iterable

import numpy as np

from app.arms.base import ArmBackend, ArmReading, BackendError, register_backend
from app.arms.config import ArmConfig
from app.core.clock import Clock, SimClock

__all__ = ["SimulatedArm", "FAULTS"]

FAULTS: tuple[str, ...] = ("disconnect", "stuck:<joint>", "nan", "noise", "latency", "stale", "out_of_range")
_SPIKE_LATENCY_S = 0.5
_new_tuple = tuple.__new__
_le = operator.le
_FAULT_NOISE_RAD = 0.05


class SimulatedArm(ArmBackend):
    """Velocity-controlled kinematic arm."""

    def __init__(
        self,
        config: ArmConfig,
        *,
        clock: Clock | None = None,
        initial_rad: np.ndarray | None = None,
        latency_s: float = 0.0,
        noise_std_rad: float = 0.0,
        seed: int = 0,
        faults: Iterable[str] = (),
        watchdog_s: float | None = None,
        tracking_tolerance_rad: float | None = None,
    ) -> None:
        self.config = config
        self.clock = clock if clock is not None else SimClock()
        self.lo, self.hi = config.limits_rad(margin=False)
        self.cap = config.speed_cap_rad_s
        self._cap_f: list[float] = np.broadcast_to(self.cap, (config.n_joints,)).astype(np.float64).tolist()
        self._neg_cap_f = [-c for c in self._cap_f]
        n = config.n_joints
        self._n = n
        q0 = np.zeros(n) if initial_rad is None else np.asarray(initial_rad, dtype=np.float64)
        self.angles_rad = np.clip(q0, self.lo, self.hi)
        self.velocity_rad_s = np.zeros(n)
        self._moving = False
        """Some joint has a nonzero velocity (else the angles stay as they are)."""
        self._v_f: list[float] = [0.0] * n
        """``velocity_rad_s`` as plain floats."""
        self._lo_f: list[float] = self.lo.tolist()
        self._hi_f: list[float] = self.hi.tolist()
        self.latency_s = float(latency_s)
        self.noise_std_rad = float(noise_std_rad)
        self.rng = np.random.default_rng(seed)
        self.faults: set[str] = set()
        for f in faults:
            self.inject_fault(f)
        self.connected = False
        self._stale: ArmReading | None = None
        self.watchdog_s = watchdog_s
        """No command for this long: the arm stops (a servo bus watchdog; None: off)."""
        self._pending: deque[tuple[float, np.ndarray, bool]] = deque()
        """Commands not in force yet: (when they take effect, velocity, any nonzero)."""
        self._t = self.clock.now()
        self._last_send_t = self._t
        self.tracking_tolerance_rad = (
            None if tracking_tolerance_rad is None else float(tracking_tolerance_rad) + 6.0 * self.noise_std_rad)
        """How far a reading may be from the commanded motion before the session calls
        it a fault (None: the session does not check; the live loop turns it on)."""

    # Simulated arms respond at once: one repeated sample means the sensor is stuck.
    stale_ticks = 1

    def inject_fault(self, name: str) -> None:
        """Add a fault (see :data:`FAULTS`); ValueError for unknown names."""
        if name.startswith("stuck:"):
            self.config.index(name[6:])  # raises for an unknown joint
        elif name not in FAULTS:
            raise ValueError(f"unknown fault {name!r}; known: {list(FAULTS)}")
        self.faults.add(name)

    def clear_faults(self) -> None:
        self.faults.clear()
        self._stale = None

    def connect(self) -> None:
        if "disconnect" in self.faults:
            raise BackendError("simulated arm: not reachable (injected disconnect)")
        self.connected = True
        self._t = self.clock.now()
        self._last_send_t = self._t

    def _integrate_to(self, t: float) -> None:
        dt = t - self._t
        if dt > 0:
            if self._moving:  # at rest (often: one joint at a time moves, many steps none) nothing moves
                # Only the joints with a nonzero velocity move (most steps one): on plain floats,
                # the operations of ``min(max(q + v dt, lo), hi)`` on the arrays, joint by joint.
                # (A joint at rest is not re-clamped: one set outside the limits directly, as a
                # test may, stays there until it moves; safety and the session's sanity check
                # see it.)
                q = self.angles_rad.copy()
                lo_f, hi_f = self._lo_f, self._hi_f
                for j, v_j in enumerate(self._v_f):
                    if v_j != 0.0:
                        x = q.item(j) + v_j * dt
                        hi = hi_f[j]
                        if x > hi:
                            x = hi
                        elif x < lo_f[j]:
                            x = lo_f[j]
                        q[j] = x
                self.angles_rad = q
            self._t = t

    def _advance(self) -> None:
        """Integrate up to now, switching velocity when delayed commands activate.

        Like a servo bus watchdog, the arm stops by itself when no command has
        arrived for ``watchdog_s`` (a host that died or lost the link).
        """
        now = self.clock.now()
        pending = self._pending
        while pending and pending[0][0] <= now:
            t_act, v, moving = pending.popleft()
            self._integrate_to(t_act)
            self.velocity_rad_s, self._moving = v, moving
            self._v_f = v.tolist()
        if self.watchdog_s is not None and self._moving and now > self._last_send_t + self.watchdog_s:
            self._integrate_to(max(self._last_send_t + self.watchdog_s, self._t))
            self.velocity_rad_s, self._moving = np.zeros(self.config.n_joints), False
            self._v_f = [0.0] * self._n
            pending.clear()
        if now > self._t:
            self._integrate_to(now)

    def read(self) -> ArmReading:
        if not self.connected or "disconnect" in self.faults:
            raise BackendError("simulated arm: no connection")
        if self._pending or self.watchdog_s is not None:
            self._advance()
        else:  # _advance without delayed commands or a watchdog (headless runs): integrate to now
            now = self.clock.now()
            if now > self._t:
                self._integrate_to(now)
        faults = self.faults
        if faults and "stale" in faults:
            if self._stale is None:
                self._stale = ArmReading(self.angles_rad.copy(), self.velocity_rad_s.copy(), self._t)
            return self._stale
        self._stale = None
        q = self.angles_rad
        if self.noise_std_rad > 0:
            q = q + self.rng.normal(0.0, self.noise_std_rad, q.shape)
        if faults:
            q = q.copy()
            if "noise" in self.faults:
                q += self.rng.normal(0.0, _FAULT_NOISE_RAD, q.shape)
            if "nan" in self.faults:
                q[0] = np.nan
            if "out_of_range" in self.faults:
                q[0] = self.hi[0] + 0.2
        true_q = self.angles_rad.copy()
        # (tuple.__new__: the NamedTuple without its generated __new__'s Python frame.)
        return _new_tuple(ArmReading, (q.copy() if q is not self.angles_rad else true_q,
                                       self.velocity_rad_s.copy(), self._t, None, true_q))

    def send(self, velocity_rad_s: np.ndarray) -> np.ndarray:
        if not self.connected or "disconnect" in self.faults:
            raise BackendError("simulated arm: no connection")
        if self._pending or self.watchdog_s is not None:
            self._advance()
        else:  # _advance without delayed commands or a watchdog, as in read()
            now = self.clock.now()
            if now > self._t:
                self._integrate_to(now)
        v_in = np.asarray(velocity_rad_s, dtype=np.float64)
        if v_in.shape != (self._n,):
            raise ValueError(f"expected {self._n} velocities, got shape {v_in.shape}")
        # Non-finite -> 0, then capped to [-cap, cap]; on plain floats (a handful of joints).
        # (NaN fails both sides of the range test.)
        v_f = v_in.tolist()
        if all(map(_le, self._neg_cap_f, v_f)) and all(map(_le, v_f, self._cap_f)):
            # Nothing to cap (the usual case after the safety filter): a copy is cheaper than a new array.
            out = v_f
            v = v_in.copy()
        else:
            out = [x if -c <= x <= c else (0.0 if not math.isfinite(x) else (c if x > 0.0 else -c))
                   for x, c in zip(v_f, self._cap_f, strict=True)]
            v = np.array(out)
        moving = any(out)
        sent = v
        faults = self.faults
        if faults:
            for name in faults:
                if name.startswith("stuck:"):
                    # The command goes out; the joint just does not move.
                    v = v.copy()
                    v[self.config.index(name[6:])] = 0.0
                    moving = bool(v.any())
        self._last_send_t = self._t
        latency = self.latency_s + (_SPIKE_LATENCY_S if faults and "latency" in faults else 0.0)
        if latency > 0:
            self._pending.append((self._t + latency, v, moving))
        else:
            self.velocity_rad_s, self._moving = v, moving
            self._v_f = out if v is sent else v.tolist()
        return sent

    def disconnect(self) -> None:
        self.velocity_rad_s, self._moving = np.zeros(self.config.n_joints), False
        self._v_f = [0.0] * self._n
        self._pending.clear()
        self.connected = False


@register_backend("sim")
def _make_sim(config: ArmConfig, **options: object) -> SimulatedArm:
    return SimulatedArm(config, **options)  # type: ignore[arg-type]
