"""What the simulation, env and kernels need to know about a robot hand.

A :class:`HandSpec` names joints and bodies of one model file (MJCF, URDF or USD)
and carries the gains, the keypoint mapping M onto the MANO 21 keypoints, the contact
bodies and the palm alignment. Specs are loaded from a spec file (TOML or YAML) by
:func:`dexplore.assets.hands.load_hand`, which validates them against the model file.

Gains (SI): ``wrist_gains = (kp_lin [N/m], kd_lin [N s/m], kp_ang [N m/rad],
kd_ang [N m s/rad])``; ``finger_gains = (kp [N m/rad], kd [N m s/rad])``, applied to
every finger joint, actuated and mimic alike (mimic targets are
``multiplier * driver_target + offset``; no equality constraints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from dexplore.assets.hand_errors import HandSpecError


@dataclass(frozen=True)
class MimicJoint:
    """A passive joint driven as ``multiplier * q[driver] + offset`` [rad or m]."""

    joint: str
    driver: str
    multiplier: float
    offset: float = 0.0


@dataclass(frozen=True)
class Keypoint:
    """A robot point matched to one MANO keypoint (mapping M)."""

    name: str
    body: str
    offset: tuple[float, float, float]
    """Position in the body frame [m]."""
    mano_index: int
    """Index in the MANO 21-keypoint order (0 wrist, 4 thumb tip, 8 index tip, ...)."""


WRIST_JOINT_COUNT = 6


@dataclass(frozen=True)
class HandSpec:
    name: str
    """"inspire", "allegro", or the user's name."""
    model_path: Path
    """Absolute path of the MJCF / URDF / USD file."""
    model_format: str
    """"mjcf" | "urdf" | "usd"."""
    side: str
    """"right" | "left"."""
    root_body: str
    """Palm/base body carried by the floating wrist."""
    wrist_joints: tuple[str, ...] | None
    """The 6 wrist joints (x, y, z slide; rx, ry, rz hinge) when the model has them;
    None => the sim adds a 6-DoF base joint."""
    actuated_joints: tuple[str, ...]
    """Finger joints the policy drives, in action order."""
    mimic_joints: tuple[MimicJoint, ...]
    wrist_gains: tuple[float, float, float, float]
    """(kp_lin [N/m], kd_lin [N s/m], kp_ang [N m/rad], kd_ang [N m s/rad])."""
    finger_gains: tuple[float, float]
    """(kp [N m/rad], kd [N m s/rad]) for every finger joint; paper default 100 / 10."""
    fingertips: tuple[Keypoint, ...]
    """One per finger: the tip points (also listed in ``keypoints``)."""
    keypoints: tuple[Keypoint, ...]
    """Mapping M: robot points <-> MANO 21-keypoint indices (wrist, mano_index 0, included), as
    the model names them: the points the palm alignment is fitted to. The env tracks
    :attr:`tracked_keypoints`."""
    contact_bodies: tuple[str, ...]
    """Bodies reported by the binary contact C (all finger links + palm)."""
    mano_wrist_to_root: tuple[float, ...]
    """7 floats: pose (pos [m], quat xyzw) of the robot root frame in the MANO wrist
    frame (:mod:`dexplore.assets.hand_mano`): palm alignment."""
    model_joints: tuple[str, ...] = ()
    """Movable non-wrist joints in model-file order (filled by the loader; empty =>
    ``actuated_joints`` then mimic joints)."""
    spec_path: Path | None = None
    """The spec file this came from (for error messages); None for built-in code specs."""
    finger_effort_limit: float | None = None
    """Largest actuator torque of every finger joint [N m] (the PD force is clamped to it), as
    a real hand's motors are; None: unlimited (only kp x error bounds it)."""
    wrist_rest_quat: tuple[float, float, float, float] | None = None
    """Only for specs without ``wrist_joints``: the world orientation (quat xyzw) of the root
    body at zero wrist coordinates, i.e. the frame the added wrist hinges turn in (palm pose
    = rest * Rx(rx) Ry(ry) Rz(rz), singular at ry = +-pi/2). None: the model's own root
    orientation (a URDF's: identity). A hand whose fingers point along the root's +z (most
    URDFs) is far from the singularity over human grasps with ``[0, 0.7071068, 0, 0.7071068]``
    (Ry(+90 deg): fingers along world +x), the built-in hands' rest frame."""

    # ------------------------------------------------------------------ tracked keypoints
    @property
    def mano_wrist_in_root(self) -> tuple[float, float, float]:
        """Where the palm alignment puts the MANO wrist (keypoint 0) in the root-body frame [m]:
        the origin of the MANO wrist frame seen from the root, ``-R^T t`` for
        ``mano_wrist_to_root = (t, R)``."""
        t, (x, y, z, w) = self.mano_wrist_to_root[:3], self.mano_wrist_to_root[3:]
        # rows of R^T = columns of R (unit quaternion xyzw)
        cols = ((1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)),
                (2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)),
                (2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)))
        return tuple(-sum(c[i] * t[i] for i in range(3)) for c in cols)

    @property
    def tracked_keypoints(self) -> tuple[Keypoint, ...]:
        """Mapping M as the env tracks it (the robot keypoints of rewards, criterion I, D and the
        start cache): :attr:`keypoints` with the wrist (mano_index 0) moved onto the root body at
        :attr:`mano_wrist_in_root`, so a hand whose palm sits on the reference palm pose has no
        wrist error. The model's own wrist landmark (``keypoints``) stays the fit's input: it
        misses the MANO wrist by the fit's residual (4.9 cm Inspire, 3.5 cm Allegro)."""
        return tuple(Keypoint(k.name, self.root_body, self.mano_wrist_in_root, 0) if k.mano_index == 0 else k
                     for k in self.keypoints)

    # ------------------------------------------------------------------ derived counts
    @property
    def finger_joints(self) -> tuple[str, ...]:
        """Actuated + mimic joints, in model order."""
        names = set(self.actuated_joints) | {m.joint for m in self.mimic_joints}
        if self.model_joints:
            return tuple(j for j in self.model_joints if j in names)
        return self.actuated_joints + tuple(m.joint for m in self.mimic_joints)

    @property
    def num_actions(self) -> int:
        """6 wrist + one per actuated finger joint."""
        return WRIST_JOINT_COUNT + len(self.actuated_joints)

    @property
    def num_actuated(self) -> int:
        return len(self.actuated_joints)

    @property
    def num_mimic(self) -> int:
        return len(self.mimic_joints)

    @property
    def num_finger_dofs(self) -> int:
        return len(self.finger_joints)

    @property
    def num_dofs(self) -> int:
        """Finger DoFs + the 6 floating-wrist DoFs."""
        return WRIST_JOINT_COUNT + self.num_finger_dofs

    # ------------------------------------------------------------------ validation
    def _fail(self, problem: str) -> None:
        raise HandSpecError(f"{self.spec_path or self.model_path}: {problem}")

    def validate(self, check_model: bool = True) -> None:
        """Check internal consistency and (``check_model``) every name against the
        model file. Raises :class:`HandSpecError` naming the spec (or model) file."""
        f = self._fail
        if not self.name:
            f("name is empty")
        if self.model_format not in ("mjcf", "urdf", "usd"):
            f(f"model_format must be 'mjcf', 'urdf' or 'usd'; got {self.model_format!r}")
        if self.side not in ("right", "left"):
            f(f"side must be 'right' or 'left'; got {self.side!r}")
        if self.wrist_joints is not None and len(self.wrist_joints) != WRIST_JOINT_COUNT:
            f(f"wrist_joints must name 6 joints (x, y, z slide; rx, ry, rz hinge); got {len(self.wrist_joints)}")
        if not self.actuated_joints:
            f("actuated_joints is empty")
        for label, names in (("actuated_joints", self.actuated_joints), ("wrist_joints", self.wrist_joints or ()),
                             ("contact_bodies", self.contact_bodies)):
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                f(f"{label} repeats {dup}")
        wrist = set(self.wrist_joints or ())
        if wrist & set(self.actuated_joints):
            f(f"joints {sorted(wrist & set(self.actuated_joints))} are both wrist and actuated finger joints")
        seen: set[str] = set()
        for m in self.mimic_joints:
            if m.driver not in self.actuated_joints:
                f(f"mimic joint {m.joint!r}: driver {m.driver!r} is not an actuated joint")
            if m.joint in self.actuated_joints or m.joint in wrist:
                f(f"mimic joint {m.joint!r} is also actuated or a wrist joint")
            if m.joint in seen:
                f(f"mimic joint {m.joint!r} listed twice")
            if not (math.isfinite(m.multiplier) and math.isfinite(m.offset)):
                f(f"mimic joint {m.joint!r}: multiplier/offset must be finite")
            seen.add(m.joint)
        if len(self.wrist_gains) != 4 or any(not (g >= 0 and math.isfinite(g)) for g in self.wrist_gains):
            f(f"wrist_gains must be 4 finite non-negative numbers (kp_lin, kd_lin, kp_ang, kd_ang); got {self.wrist_gains}")
        if len(self.finger_gains) != 2 or any(not (g >= 0 and math.isfinite(g)) for g in self.finger_gains):
            f(f"finger_gains must be 2 finite non-negative numbers (kp, kd); got {self.finger_gains}")
        names = [k.name for k in self.keypoints]
        if len(set(names)) != len(names):
            f(f"keypoint names repeat: {sorted({n for n in names if names.count(n) > 1})}")
        for k in self.keypoints + self.fingertips:
            if len(k.offset) != 3 or not all(math.isfinite(v) for v in k.offset):
                f(f"keypoint {k.name!r}: offset must be 3 finite numbers [m]")
            if not 0 <= k.mano_index <= 20:
                f(f"keypoint {k.name!r}: mano_index {k.mano_index} outside 0..20")
        idx = [k.mano_index for k in self.keypoints]
        if len(set(idx)) != len(idx):
            f(f"two keypoints map to the same MANO index: {sorted({i for i in idx if idx.count(i) > 1})}")
        if 0 not in idx:
            f("keypoints must include the wrist (mano_index 0)")
        if not self.fingertips:
            f("fingertips is empty")
        for t in self.fingertips:
            if t not in self.keypoints:
                f(f"fingertip {t.name!r} is not one of the keypoints")
        if not self.contact_bodies:
            f("contact_bodies is empty")
        pose = self.mano_wrist_to_root
        if len(pose) != 7 or not all(math.isfinite(v) for v in pose):
            f(f"mano_wrist_to_root must be 7 finite floats (pos xyz, quat xyzw); got {pose}")
        if abs(math.sqrt(sum(v * v for v in pose[3:])) - 1.0) > 1e-4:
            f("mano_wrist_to_root quaternion is not unit length")
        rest = self.wrist_rest_quat
        if rest is not None:
            if self.wrist_joints is not None:
                f("wrist_rest_quat is only for specs without wrist_joints (the model's wrist joints place the rest frame)")
            if len(rest) != 4 or not all(math.isfinite(v) for v in rest):
                f(f"wrist_rest_quat must be 4 finite floats (quat xyzw); got {rest}")
            if abs(math.sqrt(sum(v * v for v in rest)) - 1.0) > 1e-4:
                f(f"wrist_rest_quat {rest} is not a unit quaternion")
        if check_model:
            self._validate_against_model()

    def _validate_against_model(self) -> None:
        from dexplore.assets.hand_model_file import read_model_info

        f = self._fail
        info = read_model_info(self.model_path, self.model_format)
        where = f"model {self.model_path.name}"
        bodies, joints = set(info.bodies), set(info.joints)
        if self.root_body not in bodies:
            f(f"root_body {self.root_body!r} is not a body of {where}")
        for j in (self.wrist_joints or ()) + self.actuated_joints + tuple(m.joint for m in self.mimic_joints):
            if j not in joints:
                f(f"joint {j!r} is not in {where}")
            if info.joint_type(j) not in ("hinge", "slide"):
                f(f"joint {j!r} in {where} is {info.joint_type(j)}, not a hinge/slide joint")
        if self.wrist_joints is not None:
            types = tuple(info.joint_type(j) for j in self.wrist_joints)
            if types != ("slide",) * 3 + ("hinge",) * 3:
                f(f"wrist_joints must be 3 slide then 3 hinge joints; {where} has {types}")
        covered = set(self.finger_joints) | set(self.wrist_joints or ())
        loose = [j for j in info.movable_joints if j not in covered]
        if loose:
            f(f"joints {loose} of {where} are neither wrist, actuated nor mimic joints")
        self._check_model_mimics(info.mimics, where)
        for k in self.keypoints:
            if k.body not in bodies:
                f(f"keypoint {k.name!r}: body {k.body!r} is not in {where}")
        for b in self.contact_bodies:
            if b not in bodies:
                f(f"contact body {b!r} is not in {where}")

    def _check_model_mimics(self, mimics: tuple[tuple[str, str, float, float], ...], where: str) -> None:
        """The model's own mimic tags (URDF ``<mimic>``) and the spec's must describe the same
        couplings: same joints, drivers, multipliers and offsets (to 1e-4)."""
        ours = {m.joint: m for m in self.mimic_joints}
        for joint, driver, mult, off in mimics:
            m = ours.get(joint)
            if m is None:
                self._fail(f"joint {joint!r} is a mimic of {driver!r} in {where} (<mimic multiplier={mult:g} "
                           f"offset={off:g}>) but not a mimic joint of the spec")
            if m.driver != driver or abs(m.multiplier - mult) > 1e-4 or abs(m.offset - off) > 1e-4:
                self._fail(f"mimic joint {joint!r}: the spec has {m.driver!r} x {m.multiplier:g} + {m.offset:g}, "
                           f"{where} has {driver!r} x {mult:g} + {off:g}")
        if mimics:
            extra = sorted(set(ours) - {j for j, *_ in mimics})
            if extra:
                self._fail(f"mimic joints {extra} of the spec have no <mimic> tag in {where}")
