"""A small, strict reader of the URDF subset crossgrasp hands use.

Only what the hand layer needs: the link tree, revolute/prismatic/fixed joints with limits, and the collision and visual
geometry of each link as trimesh meshes in the link frame. Pure Python (xml + numpy + trimesh); no PyBullet.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> model = read_urdf(load_hand("shadow").urdf_path)
    >>> model.root_link
    'rh_palm'
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh

__all__ = ["UrdfError", "UrdfGeometry", "UrdfJoint", "UrdfLink", "UrdfModel", "read_urdf", "rpy_to_matrix"]

MOVABLE = ("revolute", "prismatic", "continuous")


class UrdfError(ValueError):
    """A URDF that cannot be used: missing, malformed, or outside the supported subset."""


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (URDF convention, fixed axes x then y then z) to a 3x3 rotation matrix."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(el: ET.Element | None) -> np.ndarray:
    """4x4 transform of an `<origin>` element (identity when absent)."""
    T = np.eye(4)
    if el is None:
        return T
    xyz = np.array([float(v) for v in el.get("xyz", "0 0 0").split()])
    rpy = np.array([float(v) for v in el.get("rpy", "0 0 0").split()])
    if xyz.shape != (3,) or rpy.shape != (3,):
        raise UrdfError(f"<origin> needs 3 numbers in xyz and rpy, got xyz={el.get('xyz')!r} rpy={el.get('rpy')!r}")
    T[:3, :3] = rpy_to_matrix(rpy)
    T[:3, 3] = xyz
    return T


@dataclasses.dataclass(frozen=True)
class UrdfGeometry:
    """One `<collision>` or `<visual>` element: its kind, its pose in the link frame and its parameters."""

    kind: str  # "mesh" | "box" | "sphere" | "cylinder" | "capsule"
    origin: np.ndarray  # (4, 4) in the link frame
    params: dict

    def to_trimesh(self, base_dir: Path) -> trimesh.Trimesh:
        import trimesh  # here, not at the module's top: reading a URDF or listing the hands needs no mesh library

        """The geometry as a triangle mesh in the link frame."""
        if self.kind == "mesh":
            path = (base_dir / self.params["filename"]).resolve()
            if not path.is_file():
                raise UrdfError(f"mesh file {path} named by the URDF does not exist")
            mesh = trimesh.load(path, force="mesh", process=False)
            if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
                raise UrdfError(f"mesh file {path} holds no triangles")
            mesh = mesh.copy()
            mesh.apply_scale(self.params.get("scale", np.ones(3)))
        elif self.kind == "box":
            mesh = trimesh.creation.box(extents=self.params["size"])
        elif self.kind == "sphere":
            mesh = trimesh.creation.icosphere(subdivisions=2, radius=self.params["radius"])
        elif self.kind == "cylinder":
            mesh = trimesh.creation.cylinder(radius=self.params["radius"], height=self.params["length"], sections=24)
        elif self.kind == "capsule":
            mesh = trimesh.creation.capsule(height=self.params["length"], radius=self.params["radius"], count=[12, 12])
        else:  # pragma: no cover - guarded in the parser
            raise UrdfError(f"unsupported geometry {self.kind}")
        mesh.apply_transform(self.origin)
        return mesh


@dataclasses.dataclass(frozen=True)
class UrdfLink:
    """A link: its name and geometry."""

    name: str
    collisions: tuple[UrdfGeometry, ...]
    visuals: tuple[UrdfGeometry, ...]
    mass: float | None


@dataclasses.dataclass(frozen=True)
class UrdfJoint:
    """A joint between two links; `lower`/`upper` are None for fixed and continuous joints."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) child joint frame in the parent link frame
    axis: np.ndarray  # (3,)
    lower: float | None
    upper: float | None

    @property
    def movable(self) -> bool:
        return self.type in MOVABLE


@dataclasses.dataclass(frozen=True)
class UrdfModel:
    """A parsed URDF: links by name, joints in file order, and the tree's root."""

    path: Path
    name: str
    links: dict[str, UrdfLink]
    joints: tuple[UrdfJoint, ...]
    root_link: str

    @property
    def movable_joints(self) -> tuple[UrdfJoint, ...]:
        return tuple(j for j in self.joints if j.movable)

    @property
    def parents_first(self) -> bool:
        """True when every link comes after its parent in the file (PyBullet's URDF_MAINTAIN_LINK_ORDER needs it:
        with links listed before their parents it poses them with NaN or crashes)."""
        order = {name: i for i, name in enumerate(self.links)}
        return all(order[j.parent] < order[j.child] for j in self.joints if j.parent in order and j.child in order)

    def joint(self, name: str) -> UrdfJoint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    def parent_joint(self, link: str) -> UrdfJoint | None:
        """The joint whose child is `link` (None for the root)."""
        for j in self.joints:
            if j.child == link:
                return j
        return None

    def children(self, link: str) -> list[UrdfJoint]:
        return [j for j in self.joints if j.parent == link]

    def descendants(self, link: str) -> list[str]:
        """`link` and every link below it, depth first."""
        out, stack = [], [link]
        while stack:
            cur = stack.pop()
            out.append(cur)
            stack.extend(j.child for j in reversed(self.children(cur)))
        return out

    def chain_to_root(self, link: str) -> list[UrdfJoint]:
        """Joints from `link` up to the root, nearest first."""
        out, cur = [], link
        while (j := self.parent_joint(cur)) is not None:
            out.append(j)
            cur = j.parent
        return out


def _geometry(el: ET.Element, link: str, what: str) -> UrdfGeometry | None:
    geom = el.find("geometry")
    if geom is None or len(geom) == 0:
        raise UrdfError(f"link {link!r}: a <{what}> has no <geometry>")
    g = geom[0]
    origin = _origin(el.find("origin"))
    try:
        if g.tag == "mesh":
            scale = np.array([float(v) for v in g.get("scale", "1 1 1").split()])
            filename = g.get("filename", "")
            if filename.startswith("package://"):
                raise UrdfError(
                    f"link {link!r}: mesh {filename!r} uses package://; crossgrasp needs paths relative to the URDF"
                )
            return UrdfGeometry("mesh", origin, {"filename": filename, "scale": scale})
        if g.tag == "box":
            return UrdfGeometry("box", origin, {"size": np.array([float(v) for v in g.get("size").split()])})
        if g.tag == "sphere":
            return UrdfGeometry("sphere", origin, {"radius": float(g.get("radius"))})
        if g.tag in ("cylinder", "capsule"):
            return UrdfGeometry(g.tag, origin, {"radius": float(g.get("radius")), "length": float(g.get("length"))})
    except (TypeError, ValueError, AttributeError) as exc:
        raise UrdfError(f"link {link!r}: bad <{g.tag}> attributes in a <{what}>: {exc}") from exc
    raise UrdfError(f"link {link!r}: unsupported geometry <{g.tag}>; valid: mesh, box, sphere, cylinder, capsule")


def read_urdf(path: str | Path) -> UrdfModel:
    """Parse a URDF file.

    Args:
        path: the URDF file.

    Returns:
        The model, with its single root link found.

    Raises:
        UrdfError: the file is missing, is not XML, or is not a single tree of links and joints.
    """
    path = Path(path)
    if not path.is_file():
        raise UrdfError(f"URDF file {path} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise UrdfError(f"URDF {path} is not well-formed XML: {exc}") from exc
    if root.tag != "robot":
        raise UrdfError(f"URDF {path}: the top element is <{root.tag}>, expected <robot>")
    links: dict[str, UrdfLink] = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name or name in links:
            raise UrdfError(f"URDF {path}: link with a missing or repeated name {name!r}")
        inertial = el.find("inertial/mass")
        links[name] = UrdfLink(
            name=name,
            collisions=tuple(g for c in el.findall("collision") if (g := _geometry(c, name, "collision"))),
            visuals=tuple(g for c in el.findall("visual") if (g := _geometry(c, name, "visual"))),
            mass=float(inertial.get("value")) if inertial is not None else None,
        )
    joints = []
    for el in root.findall("joint"):
        name, jtype = el.get("name"), el.get("type")
        if jtype not in ("fixed", *MOVABLE):
            raise UrdfError(f"URDF {path}: joint {name!r} has type {jtype!r}; valid: fixed, {', '.join(MOVABLE)}")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise UrdfError(f"URDF {path}: joint {name!r} lacks <parent> or <child>")
        p, c = parent.get("link"), child.get("link")
        for role, lk in (("parent", p), ("child", c)):
            if lk not in links:
                raise UrdfError(f"URDF {path}: joint {name!r} names {role} link {lk!r}, which is not a <link>")
        axis_el = el.find("axis")
        axis = (
            np.array([float(v) for v in axis_el.get("xyz").split()]) if axis_el is not None else np.array([1.0, 0, 0])
        )
        lower = upper = None
        if jtype in ("revolute", "prismatic"):
            lim = el.find("limit")
            if lim is None:
                raise UrdfError(f"URDF {path}: {jtype} joint {name!r} has no <limit>")
            lower, upper = float(lim.get("lower", 0.0)), float(lim.get("upper", 0.0))
        joints.append(
            UrdfJoint(name, jtype, p, c, _origin(el.find("origin")), axis / np.linalg.norm(axis), lower, upper)
        )
    children = {j.child for j in joints}
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise UrdfError(f"URDF {path}: expected one root link, found {roots}")
    if len(children) != len(joints):
        raise UrdfError(f"URDF {path}: a link is the child of several joints")
    return UrdfModel(path=path, name=root.get("name", path.stem), links=links, joints=tuple(joints), root_link=roots[0])
