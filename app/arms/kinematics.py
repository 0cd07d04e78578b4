"""Arm models (URDF) and fast forward kinematics of their tool frame.

The URDFs live in ``arm_models/<arm>/<arm>.urdf`` (located by :mod:`app.resources`).
:func:`load_urdf` loads one with yourdfpy (cached per file), and :class:`Kinematics`
computes the position of the ``tip`` frame in the base frame for given angles of a
chosen subset of the actuated joints, vectorised over many configurations with plain
numpy (the result agrees with yourdfpy's ``update_cfg`` + ``get_transform``).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial, cache
from pathlib import Path

import numpy as np
import yourdfpy

from app.resources import arm_models_dir

__all__ = ["ARM_MODELS_DIR", "DEFAULT_ARM", "Kinematics", "load_urdf", "urdf_path"]

#: Folder holding one sub-folder per arm model; ``DPCC_ARM_MODELS`` overrides it.
ARM_MODELS_DIR: Path = arm_models_dir()

#: The arm used when none is named.
DEFAULT_ARM = "bento_arm"


def urdf_path(arm: str = DEFAULT_ARM) -> Path:
    """Return the path of ``arm_models/<arm>/<arm>.urdf`` (it need not exist)."""
    return ARM_MODELS_DIR / arm / f"{arm}.urdf"


@cache
def _load_urdf_file(path: Path) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(
        str(path),
        filename_handler=partial(yourdfpy.filename_handler_magic, dir=str(path.parent)),
        build_scene_graph=True,
        load_meshes=True,
    )


def load_urdf(arm: str = DEFAULT_ARM) -> yourdfpy.URDF:
    """Load ``arm_models/<arm>/<arm>.urdf`` with yourdfpy, with its visual scene graph.

    Relative ``<mesh filename=...>`` paths resolve against the URDF's folder. The
    result is cached per file, so every caller gets the *same* object: code that
    calls ``update_cfg`` on it (e.g. ``viser.extras.ViserUrdf``) changes its
    configuration for everyone. :class:`Kinematics` never relies on that state.

    Raises:
        FileNotFoundError: if the URDF does not exist.
    """
    path = urdf_path(arm).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no URDF for arm {arm!r}: {path} does not exist")
    return _load_urdf_file(path)


def _joint_motion_terms(kind: str, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a joint's motion transform into ``M(v) = P0 + f1(v) P1 + f2(v) P2``.

    For a revolute joint about the unit ``axis`` (Rodrigues, the formula of
    ``transformations.rotation_matrix`` used by yourdfpy) ``f1 = cos``, ``f2 = sin``:
    ``R = a a^T + cos (I - a a^T) + sin [a]x``. For a prismatic one ``f1(v) = v`` and
    ``P2 = 0``: ``M = I + v [[0, a], [0, 0]]``.
    """
    p0, p1, p2 = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
    if kind == "prismatic":
        p0[:] = np.eye(4)
        p1[:3, 3] = axis
        return p0, p1, p2
    outer = np.outer(axis, axis)
    x, y, z = axis
    p0[:3, :3] = outer
    p0[3, 3] = 1.0
    p1[:3, :3] = np.eye(3) - outer
    p2[:3, :3] = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return p0, p1, p2


def _joint_motion(kind: str, axis: np.ndarray, value: float) -> np.ndarray:
    """The 4x4 motion transform of a revolute/prismatic joint at ``value``."""
    p0, p1, p2 = _joint_motion_terms(kind, axis)
    if kind == "prismatic":
        return p0 + value * p1
    return p0 + np.cos(value) * p1 + np.sin(value) * p2


class Kinematics:
    """Forward kinematics of a URDF's tool frame for angles of selected joints.

    The chain of fixed transforms and joint axes from the base link to ``tip_link`` is
    read from the URDF once; each evaluation composes homogeneous transforms in numpy.
    Actuated joints not in ``joint_names`` stay at 0 (mimic joints follow their
    source joint, as in yourdfpy).

    Args:
        urdf: a loaded ``yourdfpy.URDF`` or the name of an arm in ``arm_models/``.
        joint_names: the joints, in order, whose values ``q`` will hold; default all
            actuated joints of the URDF, in its order.
        tip_link: the frame whose position is computed.
        base_link: the frame positions are expressed in; default the URDF's root.
    """

    def __init__(
        self,
        urdf: yourdfpy.URDF | str = DEFAULT_ARM,
        joint_names: Sequence[str] | None = None,
        tip_link: str = "tip",
        base_link: str | None = None,
    ) -> None:
        self.urdf: yourdfpy.URDF = load_urdf(urdf) if isinstance(urdf, str) else urdf
        actuated = tuple(self.urdf.actuated_joint_names)
        names = actuated if joint_names is None else tuple(joint_names)
        unknown = [n for n in names if n not in actuated]
        if unknown:
            raise ValueError(f"not actuated joints of {self.urdf.robot.name!r}: {unknown}; actuated: {actuated}")
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate joint names: {names}")
        self.joint_names: tuple[str, ...] = names
        self.tip_link: str = tip_link
        self.base_link: str = self.urdf.base_link if base_link is None else base_link
        self._build_chain()

    # ------------------------------------------------------------------ setup
    def _build_chain(self) -> None:
        """Precompute the base-to-tip chain as ``S_1(q) @ ... @ S_k(q)``.

        One factor per joint of ``joint_names`` on the chain (in chain order):
        ``S_i = A0_i + f1(v_i) A1_i + f2(v_i) A2_i`` with ``v_i = m_i q[j_i] + o_i``.
        Fixed joints, and movable joints not driven by ``q`` (held at 0, or at their
        mimic offset), are constant and folded into the neighbouring factors.
        """
        by_child = {j.child: j for j in self.urdf.robot.joints}
        link_names = {link.name for link in self.urdf.robot.links}
        for name in (self.tip_link, self.base_link):
            if name not in link_names:
                raise ValueError(f"no link {name!r} in {self.urdf.robot.name!r}")
        chain = []
        link = self.tip_link
        while link != self.base_link:
            if link not in by_child:
                raise ValueError(f"link {self.tip_link!r} is not below {self.base_link!r}")
            joint = by_child[link]
            chain.append(joint)
            link = joint.parent
        chain.reverse()

        index = {n: i for i, n in enumerate(self.joint_names)}
        terms: list[np.ndarray] = []  # each (3, 4, 4): A0, A1, A2
        cols: list[int] = []
        mults: list[float] = []
        offsets: list[float] = []
        prismatic: list[bool] = []
        acc = np.eye(4)  # constant transform since the previous driven joint
        for joint in chain:
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
            acc = acc @ origin
            if joint.type == "fixed":
                continue
            if joint.type not in ("revolute", "continuous", "prismatic"):
                raise NotImplementedError(f"joint {joint.name!r} has unsupported type {joint.type!r}")
            if joint.mimic is not None:
                source, mult, off = joint.mimic.joint, float(joint.mimic.multiplier), float(joint.mimic.offset)
            else:
                source, mult, off = joint.name, 1.0, 0.0
            axis = np.asarray(joint.axis, dtype=float)
            if joint.type != "prismatic":  # yourdfpy translates by q * axis as written
                axis = axis / np.linalg.norm(axis)
            if source not in index:  # not driven by q: constant
                acc = acc @ _joint_motion(joint.type, axis, off)
                continue
            terms.append(np.stack([acc @ p for p in _joint_motion_terms(joint.type, axis)]))
            cols.append(index[source])
            mults.append(mult)
            offsets.append(off)
            prismatic.append(joint.type == "prismatic")
            acc = np.eye(4)
        if terms:  # fold the trailing constant transform into the last factor
            terms[-1] = terms[-1] @ acc
            self._const = np.eye(4)
        else:
            self._const = acc
        self._terms = np.array(terms).reshape(-1, 3, 4, 4)
        self._cols = np.array(cols, dtype=int)
        self._mults = np.array(mults, dtype=float)
        self._offsets = np.array(offsets, dtype=float)
        self._prismatic = np.array(prismatic, dtype=bool)
        self._any_prismatic = bool(self._prismatic.any())

    def _factors(self, values: np.ndarray) -> np.ndarray:
        """The chain factors for joint values ``(..., k)``: shape ``(..., k, 4, 4)``."""
        f1 = np.cos(values)
        f2 = np.sin(values)
        if self._any_prismatic:
            f1 = np.where(self._prismatic, values, f1)
            f2 = np.where(self._prismatic, 0.0, f2)
        return (
            self._terms[:, 0]
            + f1[..., None, None] * self._terms[:, 1]
            + f2[..., None, None] * self._terms[:, 2]
        )

    # -------------------------------------------------------------- evaluation
    def _check(self, q: np.ndarray, ndim: int) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        n = len(self.joint_names)
        if q.ndim != ndim or q.shape[-1] != n:
            want = f"({n},)" if ndim == 1 else f"(T, {n})"
            raise ValueError(f"expected joint values of shape {want} for {self.joint_names}, got {q.shape}")
        return q

    def tip_transform(self, q: np.ndarray) -> np.ndarray:
        """Pose (4, 4) of the tip frame in the base frame for joint values q (n,)."""
        q = self._check(q, 1)
        T = self._const
        for factor in self._factors(self._mults * q[self._cols] + self._offsets):
            T = T @ factor
        return T

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Position (3,) of the tip frame in the base frame for joint values q (n,)."""
        q = self._check(q, 1)
        if len(self._cols) == 0:
            return self._const[:3, 3].copy()
        factors = self._factors(self._mults * q[self._cols] + self._offsets)
        p = factors[-1][:, 3]
        for factor in factors[-2::-1]:
            p = factor @ p
        return p[:3]

    def tip_transforms(self, Q: np.ndarray) -> np.ndarray:
        """Poses (T, 4, 4) of the tip frame in the base frame for joint values Q (T, n)."""
        Q = self._check(Q, 2)
        factors = self._factors(self._mults * Q[:, self._cols] + self._offsets)  # (T, k, 4, 4)
        T = np.broadcast_to(self._const, (Q.shape[0], 4, 4))
        for i in range(factors.shape[1]):
            T = T @ factors[:, i]
        return np.array(T)

    def tip_positions(self, Q: np.ndarray) -> np.ndarray:
        """Positions (T, 3) of the tip frame in the base frame for joint values Q (T, n)."""
        Q = self._check(Q, 2)
        k = len(self._cols)
        if k == 0:  # otherwise self._const is the identity
            return np.tile(self._const[:3, 3], (Q.shape[0], 1))
        factors = self._factors(self._mults * Q[:, self._cols] + self._offsets)  # (T, k, 4, 4)
        p = factors[:, -1, :, 3]  # (T, 4)
        for i in range(k - 2, -1, -1):
            p = np.einsum("tij,tj->ti", factors[:, i], p)
        return p[:, :3]

    # ---------------------------------------------------------------- limits
    def joint_limits(self) -> dict[str, tuple[float, float]]:
        """``{name: (lower, upper)}`` from the URDF for this object's joints, in order.

        A joint without limits (e.g. ``continuous``) gets ``(-inf, inf)``.
        """
        by_name = {j.name: j for j in self.urdf.robot.joints}
        limits: dict[str, tuple[float, float]] = {}
        for name in self.joint_names:
            lim = by_name[name].limit
            lo = -np.inf if lim is None or lim.lower is None else float(lim.lower)
            hi = np.inf if lim is None or lim.upper is None else float(lim.upper)
            if by_name[name].type == "continuous" and lo == hi == 0.0:
                lo, hi = -np.inf, np.inf
            limits[name] = (lo, hi)
        return limits
