"""Reading a hand YAML: every name checked against the URDF in one place, every problem reported at once.

A hand is a URDF plus one YAML file. The YAML names, by link and joint name, everything the rest of crossgrasp needs: the palm
frame, the fingers in a fixed order (thumb first) with their key-point links, coupled joints, PD gains, contact candidates for
Q1, and the joint correspondence to the Shadow hand used by the joint-matching baselines. Every name is checked against the
URDF when the YAML is loaded; all problems are reported together, each naming its field and the valid choices.

YAML layout (paths relative to the YAML file; vectors in the palm link frame, metres)::

    name: shadow
    urdf: ../assets/shadow/shadow.urdf
    palm:
      link: rh_palm            # rigidly attached to the URDF root
      root: [0, 0, 0]          # key point p_0: origin of the hand frame
      centre: [0, -0.01, 0.1]  # palm centre: the IBS sphere centre
      forward: [0, 0, 1]       # wrist -> fingers: the hand frame's +x
      normal: [0, -1, 0]       # d_up, the palm's outward normal (grasping side): the hand frame's +z
    fingers:                   # thumb first, then index, middle, ring, little
      - name: thumb
        joints: [rh_THJ5, rh_THJ4, rh_THJ3, rh_THJ2, rh_THJ1]   # proximal -> distal
        middle: {link: rh_thmiddle, offset: [0, 0, 0]}          # key point p_k^0
        tip: {link: rh_thdistal, offset: [0, 0, 0.03]}          # key point p_k^1
    palm_joints: []            # movable joints inside the palm (e.g. Schunk SVH's palm arch); actuated after the fingers
    coupled_joints:            # joints that follow another (not actuated)
      - {joint: rh_FFJ1, driver: rh_FFJ2, ratio: 0.8}
    rest_pose: {}              # joint -> angle; others 0 clipped into the limits
    joint_limits: {}           # joint -> [lower, upper], overriding the URDF
    pd: {position_gain: 0.2, velocity_gain: 1.0, force: 500}
    contact_points: {per_link: 6}                   # Q1 candidates on the inner side of each link
    shadow_joint_map: {rh_FFJ3: {shadow: rh_FFJ3, scale: 1.0, offset: 0.0}}
    physics: {}                # overrides of the standard physics (discouraged: hands are compared under one standard)

Example:
    >>> from crossgrasp.hands import load_hand
    >>> spec = load_hand("allegro")
    >>> spec.num_fingers, spec.dof
    (4, 16)
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from crossgrasp.hands.spec import (
    CoupledJoint,
    FingerSpec,
    HandSpec,
    HandSpecError,
    JointSpec,
    KeyPointSpec,
    PalmSpec,
    PDGains,
    PhysicsSpec,
    ShadowJointMatch,
)
from crossgrasp.hands.urdf import UrdfError, UrdfModel, read_urdf

__all__ = ["REQUIRED_KEYS", "TOP_LEVEL_KEYS", "parse_hand_yaml"]

TOP_LEVEL_KEYS = (
    "name",
    "urdf",
    "palm",
    "fingers",
    "palm_joints",
    "coupled_joints",
    "rest_pose",
    "joint_limits",
    "pd",
    "contact_points",
    "shadow_joint_map",
    "physics",
    "description",
)
REQUIRED_KEYS = ("name", "urdf", "palm", "fingers")
NORMAL_TOLERANCE_DEG = 20.0  # palm.normal further than this from perpendicular to palm.forward is warned about


class _Collector:
    """Gathers errors so that one load reports every problem, not just the first."""

    def __init__(self) -> None:
        self.errors: list[str] = []
        self.warnings: list[str] = []

    def add(self, msg: str) -> None:
        self.errors.append(msg)

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)

    def vector(self, value: Any, field: str, *, nonzero: bool = False) -> tuple[float, float, float] | None:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            self.add(f"{field}: expected a list of 3 numbers, got {value!r}")
            return None
        if arr.shape != (3,):
            self.add(
                f"{field}: expected a list of 3 numbers (x, y, z in metres), got {len(np.atleast_1d(arr))}: {value!r}"
            )
            return None
        if not np.all(np.isfinite(arr)):
            self.add(f"{field}: values must be finite, got {value!r}")
            return None
        if nonzero and np.linalg.norm(arr) < 1e-9:
            self.add(f"{field}: must be a non-zero direction")
            return None
        return tuple(float(v) for v in arr)

    def number(self, value: Any, field: str, *, positive: bool = False) -> float | None:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            self.add(f"{field}: expected a finite number, got {value!r}")
            return None
        if positive and value <= 0:
            self.add(f"{field}: must be > 0, got {value!r}")
            return None
        return float(value)

    def mapping(self, value: Any, field: str, valid: tuple[str, ...] | None = None) -> dict:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.add(f"{field}: expected a mapping, got {type(value).__name__}")
            return {}
        if valid is not None:
            for key in value:
                if key not in valid:
                    self.add(f"{field}: unknown key {key!r}; valid keys: {', '.join(valid)}")
        return value


def _names(valid: list[str], limit: int = 40) -> str:
    shown = ", ".join(valid[:limit])
    return shown + (f", ... ({len(valid)} in all)" if len(valid) > limit else "")


def _load_yaml(path: Path) -> dict:
    if not path.is_file():
        raise HandSpecError(str(path), [f"file not found: {path}"])
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise HandSpecError(str(path), [f"malformed YAML: {exc}"]) from exc
    if not isinstance(data, dict):
        raise HandSpecError(
            str(path), [f"the file must hold a mapping with keys {', '.join(REQUIRED_KEYS)}, got {type(data).__name__}"]
        )
    return data


def parse_hand_yaml(path: str | Path) -> HandSpec:
    """Load and validate one hand YAML (and the URDF it names).

    Raises:
        HandSpecError: listing every problem found.
    """
    path = Path(path).resolve()
    data = _load_yaml(path)
    c = _Collector()
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            c.add(f"unknown top-level key {key!r}; valid keys: {', '.join(TOP_LEVEL_KEYS)}")
    for key in REQUIRED_KEYS:
        if key not in data:
            c.add(f"missing required key {key!r}")
    if c.errors and ("urdf" not in data or "fingers" not in data):
        raise HandSpecError(str(path), c.errors)

    name = data.get("name")
    if not isinstance(name, str) or not name:
        c.add(f"name: expected a non-empty string, got {name!r}")
    urdf_rel = data.get("urdf")
    if not isinstance(urdf_rel, str):
        raise HandSpecError(str(path), [*c.errors, f"urdf: expected a path (relative to the YAML), got {urdf_rel!r}"])
    urdf_path = (path.parent / urdf_rel).resolve()
    try:
        model = read_urdf(urdf_path)
    except UrdfError as exc:
        raise HandSpecError(str(path), [*c.errors, f"urdf: {exc}"]) from exc
    spec = _build(path, data, model, c)
    if c.errors:
        raise HandSpecError(str(path), c.errors)
    return spec


def _build(path: Path, data: dict, model: UrdfModel, c: _Collector) -> HandSpec | None:
    link_names = list(model.links)
    movable = [j.name for j in model.movable_joints]
    by_name = {j.name: j for j in model.joints}

    def check_link(link: Any, field: str) -> bool:
        if link not in model.links:
            c.add(f"{field}: link {link!r} is not in {model.path.name}; valid links: {_names(link_names)}")
            return False
        return True

    def check_joint(joint: Any, field: str) -> bool:
        if joint not in by_name or not by_name[joint].movable:
            what = "is a fixed joint" if joint in by_name else "does not exist"
            c.add(f"{field}: joint {joint!r} {what} in {model.path.name}; valid joints: {_names(movable)}")
            return False
        return True

    # palm ------------------------------------------------------------------------------------------------------------
    palm_d = c.mapping(data.get("palm"), "palm", ("link", "root", "centre", "forward", "normal"))
    palm = None
    plink = palm_d.get("link")
    if check_link(plink, "palm.link"):
        moving = [j.name for j in model.chain_to_root(plink) if j.movable]
        if moving:
            c.add(
                f"palm.link: {plink!r} must be rigidly attached to the root link {model.root_link!r}, but joints {moving} move it"
            )
        if not model.links[plink].collisions:
            solid = [n for n, link in model.links.items() if link.collisions]
            c.add(
                f"palm.link: {plink!r} has no collision geometry (a massless frame such as a world or base frame); "
                f"name the link of the palm's body, one of the links with geometry: {_names(solid)}"
            )
    vecs = {
        k: c.vector(palm_d.get(k), f"palm.{k}", nonzero=k in ("forward", "normal"))
        for k in ("root", "centre", "forward", "normal")
    }
    if all(v is not None for v in vecs.values()):
        fwd = np.asarray(vecs["forward"]) / np.linalg.norm(vecs["forward"])
        nrm = np.asarray(vecs["normal"])
        nrm = nrm - fwd * (nrm @ fwd)
        if np.linalg.norm(nrm) < 1e-6 * np.linalg.norm(vecs["normal"]) + 1e-12:
            c.add(
                "palm.normal: is parallel to palm.forward; the palm normal must be (close to) perpendicular to the forward axis"
            )
        else:
            off = math.degrees(math.asin(min(1.0, abs(float(fwd @ vecs["normal"])) / np.linalg.norm(vecs["normal"]))))
            nrm = nrm / np.linalg.norm(nrm)
            if off > NORMAL_TOLERANCE_DEG:
                c.warn(
                    f"palm.normal: {list(vecs['normal'])} is {off:.0f} deg from perpendicular to palm.forward "
                    f"(tolerance {NORMAL_TOLERANCE_DEG:.0f} deg) and was orthogonalised to "
                    f"{[round(v, 3) for v in nrm.tolist()]}; give the palm's outward normal (grasping side), at right "
                    "angles to the wrist -> fingers axis"
                )
            palm = PalmSpec(plink, vecs["root"], vecs["centre"], tuple(fwd.tolist()), tuple(nrm.tolist()))

    # joint limits -------------------------------------------------------------------------------------------------------
    limits: dict[str, tuple[float, float]] = {}
    for j in model.movable_joints:
        lo, hi = (j.lower, j.upper) if j.lower is not None else (-math.pi, math.pi)
        limits[j.name] = (lo, hi)
    for jn, lim in c.mapping(data.get("joint_limits"), "joint_limits").items():
        field = f"joint_limits.{jn}"
        if check_joint(jn, field):
            if not (isinstance(lim, list | tuple) and len(lim) == 2):
                c.add(f"{field}: expected [lower, upper] in radians, got {lim!r}")
                continue
            lo, hi = c.number(lim[0], f"{field}[0]"), c.number(lim[1], f"{field}[1]")
            if lo is not None and hi is not None:
                limits[jn] = (lo, hi)
    for jn, (lo, hi) in limits.items():
        if not lo < hi:
            c.add(f"joint {jn!r}: limits reversed or empty (lower={lo}, upper={hi}); lower must be < upper")

    # fingers -------------------------------------------------------------------------------------------------------------
    fingers: list[FingerSpec] = []
    link_component = dict.fromkeys(model.links, 0)
    owner: dict[str, str] = {}
    raw_fingers = data.get("fingers")
    if not isinstance(raw_fingers, list) or not raw_fingers:
        c.add("fingers: expected a non-empty list of fingers (thumb first)")
        raw_fingers = []
    for k, fd in enumerate(raw_fingers):
        field = f"fingers[{k}]"
        fd = c.mapping(fd, field, ("name", "joints", "middle", "tip"))
        fname = fd.get("name", f"finger{k}")
        field = f"fingers[{k}] ({fname})"
        if any(f.name == fname for f in fingers):
            c.add(f"{field}.name: repeated finger name {fname!r}")
        joints = fd.get("joints")
        if not isinstance(joints, list) or not joints:
            c.add(f"{field}.joints: a finger needs at least one joint (proximal -> distal)")
            joints = []
        ok = True
        for jn in joints:
            if not check_joint(jn, f"{field}.joints"):
                ok = False
            elif jn in owner:
                c.add(f"{field}.joints: joint {jn!r} is already in finger {owner[jn]!r}")
                ok = False
            else:
                owner[jn] = fname
        keypoints = []
        for role in ("middle", "tip"):
            kd = c.mapping(fd.get(role), f"{field}.{role}", ("link", "offset"))
            link = kd.get("link")
            off = c.vector(kd.get("offset", [0.0, 0.0, 0.0]), f"{field}.{role}.offset")
            if check_link(link, f"{field}.{role}.link") and off is not None:
                keypoints.append(KeyPointSpec(link, off))
        if ok and joints:
            sub = model.descendants(by_name[joints[0]].child)
            for kp, role in zip(keypoints, ("middle", "tip"), strict=False):
                if kp.link not in sub:
                    c.add(
                        f"{field}.{role}.link: {kp.link!r} is not moved by the finger's first joint {joints[0]!r}; links it moves: {_names(sub)}"
                    )
            for ln in sub:
                link_component[ln] = k + 1
        if len(keypoints) == 2 and joints:
            fingers.append(FingerSpec(fname, tuple(joints), keypoints[0], keypoints[1]))
    palm_joints = data.get("palm_joints") or []
    if not isinstance(palm_joints, list):
        c.add("palm_joints: expected a list of joint names")
        palm_joints = []
    for jn in palm_joints:
        if check_joint(jn, "palm_joints"):
            if jn in owner:
                c.add(f"palm_joints: joint {jn!r} is already in finger {owner[jn]!r}")
            else:
                owner[jn] = "palm"
    unowned = [j for j in movable if j not in owner]
    if raw_fingers and unowned:
        c.add(f"fingers: every movable joint must belong to a finger (or palm_joints); not listed: {_names(unowned)}")

    # coupled joints ----------------------------------------------------------------------------------------------------
    coupled: list[CoupledJoint] = []
    raw_coupled = data.get("coupled_joints") or []
    if not isinstance(raw_coupled, list):
        c.add("coupled_joints: expected a list of {joint, driver, ratio}")
        raw_coupled = []
    coupled_names = set()
    for i, cd in enumerate(raw_coupled):
        field = f"coupled_joints[{i}]"
        cd = c.mapping(cd, field, ("joint", "driver", "ratio", "offset"))
        jn, dn = cd.get("joint"), cd.get("driver")
        ratio = c.number(cd.get("ratio", 1.0), f"{field}.ratio")
        off = c.number(cd.get("offset", 0.0), f"{field}.offset")
        if (
            check_joint(jn, f"{field}.joint") & check_joint(dn, f"{field}.driver")
            and ratio is not None
            and off is not None
        ):
            if jn == dn:
                c.add(f"{field}: a joint cannot drive itself ({jn!r})")
            coupled.append(CoupledJoint(jn, dn, ratio, off))
            coupled_names.add(jn)
    for cj in coupled:
        if cj.driver in coupled_names:
            c.add(
                f"coupled_joints: driver {cj.driver!r} of {cj.joint!r} is itself coupled; drivers must be actuated joints"
            )

    ordered = [jn for f in fingers for jn in f.joints] + [jn for jn in palm_joints if owner.get(jn) == "palm"]
    actuated = [JointSpec(jn, *limits[jn]) for jn in ordered if jn not in coupled_names and jn in limits]
    if fingers and not actuated:
        c.add("fingers: no actuated joints remain once coupled joints are removed")

    # rest pose -----------------------------------------------------------------------------------------------------------
    rest = {j.name: float(np.clip(0.0, j.lower, j.upper)) for j in actuated}
    for jn, v in c.mapping(data.get("rest_pose"), "rest_pose").items():
        if jn not in rest:
            c.add(f"rest_pose: {jn!r} is not an actuated joint; valid: {_names(list(rest))}")
            continue
        val = c.number(v, f"rest_pose.{jn}")
        if val is not None:
            lo, hi = limits[jn]
            if not lo <= val <= hi:
                c.add(f"rest_pose.{jn}: {val} is outside the joint limits [{lo}, {hi}]")
            rest[jn] = val

    # gains, physics, contacts, shadow map -------------------------------------------------------------------------------
    def gains(cls, field: str, may_be_zero: tuple[str, ...] = ()):
        names = tuple(f.name for f in dataclasses.fields(cls))
        raw = c.mapping(data.get(field), field, names)
        vals = {k: c.number(v, f"{field}.{k}", positive=k not in may_be_zero) for k, v in raw.items() if k in names}
        for k in may_be_zero:
            if vals.get(k) is not None and vals[k] < 0:
                c.add(f"{field}.{k}: must be >= 0, got {vals[k]}")
        return cls(**{k: v for k, v in vals.items() if v is not None})

    pd = gains(PDGains, "pd")
    physics = gains(PhysicsSpec, "physics", may_be_zero=("joint_damping", "rolling_friction", "spinning_friction"))
    cp_d = c.mapping(data.get("contact_points"), "contact_points", ("per_link",))
    per_link = cp_d.get("per_link", 6)
    if isinstance(per_link, bool) or not isinstance(per_link, int) or per_link < 1:
        c.add(f"contact_points.per_link: expected a positive integer, got {per_link!r}")
        per_link = 6

    shadow_map: dict[str, ShadowJointMatch] = {}
    for jn, md in c.mapping(data.get("shadow_joint_map"), "shadow_joint_map").items():
        field = f"shadow_joint_map.{jn}"
        if not check_joint(jn, field):
            continue
        md = c.mapping(md, field, ("shadow", "scale", "offset"))
        sh = md.get("shadow")
        if not isinstance(sh, str):
            c.add(f"{field}.shadow: expected a Shadow joint name, got {sh!r}")
            continue
        scale = c.number(md.get("scale", 1.0), f"{field}.scale")
        off = c.number(md.get("offset", 0.0), f"{field}.offset")
        if scale is not None and off is not None:
            shadow_map[jn] = ShadowJointMatch(sh, scale, off)

    if c.errors or palm is None:
        return None
    return HandSpec(
        name=data["name"],
        yaml_path=path,
        urdf_path=model.path.resolve(),
        root_link=model.root_link,
        palm=palm,
        fingers=tuple(fingers),
        joints=tuple(actuated),
        coupled=tuple(coupled),
        rest_pose=tuple(rest[j.name] for j in actuated),
        pd=pd,
        physics=physics,
        contact_per_link=per_link,
        shadow_joint_map=shadow_map,
        link_component=link_component,
        all_joint_limits=limits,
        description=str(data.get("description", "")),
        warnings=tuple(c.warnings),
    )
