"""What `crossgrasp hands check` and `crossgrasp hands show` report about a hand, as data.

`check_hand_model` loads a hand (a shipped name or a user's YAML), builds its kinematics and collects what a user
must know before using it: the errors that make it unusable (every problem of the YAML or URDF, one string each),
links without inertial data, and the self-collision measure at the rest pose. It touches no simulator; the
cross-check of the kinematics against PyBullet is `crossgrasp.sim.check.check_hand`, which adds to this report.
`summarize_hand` gives the numbers `crossgrasp hands show` prints: DOF, fingers, couplings and the key points at rest.

Example:
    >>> report = check_hand_model("allegro")
    >>> report.ok, report.num_fingers, report.dof
    (True, 4, 16)
    >>> check_hand_model("no_such_hand").errors[0].startswith("unknown hand")
    True
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import torch

from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.hands.registry import load_hand
from crossgrasp.hands.spec import HandSpec, HandSpecError
from crossgrasp.hands.urdf import UrdfError, read_urdf

__all__ = ["FingerSummary", "HandReport", "HandSummary", "check_hand_model", "summarize_hand"]


@dataclasses.dataclass(frozen=True)
class HandReport:
    """The verdict on a hand description.

    Attributes:
        source: the name or path checked.
        errors: what makes the hand unusable (empty when it is valid).
        name, num_fingers, dof, num_links: the hand, once it loaded.
        links_without_mass: links with collision geometry but no ``<inertial>`` (PyBullet assumes 1 kg each).
        rest_self_collision: the self-collision measure (m) at the rest pose; ~0 for a sound hand.
        pairs_tested: link pairs the self-collision measure tests.
        rest_contact_pairs: link pairs that touch at the rest pose (and are therefore not tested).
        warnings: what loaded but looks wrong (the spec's own, e.g. a palm normal far from perpendicular).
        flex_lift: per finger, how far (m) the fingertip moves along the palm normal (+z of the hand frame) from the
            rest pose to `HandKinematics.flexed_pose`; a hand whose normal points out of the back of the palm has
            these mostly negative and is refused.
        fk_error: max distance (m) between PyBullet's and pytorch_kinematics' link origins (set by
            `crossgrasp.sim.check.check_hand`; None until then).
        kin: the built kinematics (None when the hand did not load).
    """

    source: str
    errors: tuple[str, ...] = ()
    name: str | None = None
    num_fingers: int = 0
    dof: int = 0
    num_links: int = 0
    links_without_mass: tuple[str, ...] = ()
    rest_self_collision: float | None = None
    pairs_tested: int = 0
    rest_contact_pairs: tuple = ()
    warnings: tuple[str, ...] = ()
    flex_lift: tuple[float, ...] = ()
    fk_error: float | None = None
    kin: HandKinematics | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        """True when nothing makes the hand unusable."""
        return not self.errors


def check_hand_model(name_or_path: str | Path, *, num_surface_points: int = 2000) -> HandReport:
    """Load and inspect a hand; a hand that does not load gives a report whose `errors` say why (never raises for a
    bad description: an unknown name, a malformed YAML, a missing URDF or mesh, a wrong link or joint name)."""
    try:
        spec = load_hand(name_or_path)
        kin = HandKinematics(spec, num_surface_points=num_surface_points)
    except (HandSpecError, UrdfError, ValueError) as exc:
        return HandReport(source=str(name_or_path), errors=(str(exc),))
    model = read_urdf(spec.urdf_path)
    no_mass = tuple(n for n, link in model.links.items() if link.collisions and link.mass is None)
    with torch.no_grad():
        rest = float(kin.self_collision(kin.rest_pose().unsqueeze(0))[0])
    lift = flex_lift(kin)
    return HandReport(
        source=str(name_or_path), errors=_normal_errors(spec, lift), name=spec.name, num_fingers=spec.num_fingers,
        dof=spec.dof, num_links=len(kin.link_names), links_without_mass=no_mass, rest_self_collision=rest,
        pairs_tested=len(kin.pair_m), rest_contact_pairs=tuple(kin.rest_contact_pairs), warnings=spec.warnings,
        flex_lift=lift, kin=kin,
    )  # fmt: skip


def flex_lift(kin: HandKinematics) -> tuple[float, ...]:
    """Per finger, the fingertip's move (m) along the hand frame's +z (the palm normal) from rest to the flexed pose."""
    with torch.no_grad():
        kp = kin.key_points(torch.stack([kin.rest_pose(), kin.flexed_pose()]))
    return tuple(float(v) for v in kp[1, 2::2, 2] - kp[0, 2::2, 2])


def _normal_errors(spec: HandSpec, lift: tuple[float, ...]) -> tuple[str, ...]:
    """The palm normal must point where the fingers close: most fingertips rise along it when the fingers flex."""
    if not all(math.isfinite(v) for v in lift):
        return (
            "the kinematics give non-finite (NaN) fingertip positions at the rest or flexed pose: a joint's axis or "
            "origin in the URDF is degenerate (a zero axis, a NaN); every position must be finite",
        )
    if sum(v < 0 for v in lift) * 2 <= len(lift) and sum(lift) >= 0:
        return ()
    flipped = [round(-v, 3) + 0.0 for v in spec.palm.normal]
    moves = ", ".join(f"{f.name} {v * 100:+.1f} cm" for f, v in zip(spec.fingers, lift, strict=True))
    return (
        f"palm.normal points out of the back of the hand: flexing the fingers (each joint toward the far end of its "
        f"range) moves the fingertips away from it ({moves}); it must point to the grasping side, where the "
        f"fingers close (palm.normal {flipped}, in the palm link's frame, if the rest of the palm block is right)",
    )


@dataclasses.dataclass(frozen=True)
class FingerSummary:
    """One finger: its joints proximal -> distal and its key points at rest (hand frame, m)."""

    name: str
    joints: tuple[str, ...]
    middle_link: str
    middle: tuple[float, float, float]
    tip_link: str
    tip: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class HandSummary:
    """What `crossgrasp hands show` prints about a hand (positions in the hand frame, m)."""

    spec: HandSpec
    num_links: int
    palm_centre: tuple[float, float, float]
    p0: tuple[float, float, float]
    fingers: tuple[FingerSummary, ...]
    couplings: tuple[str, ...]  # "joint = ratio x driver"
    rest_self_collision: float


def _point(x) -> tuple[float, float, float]:
    return tuple(round(float(v), 4) for v in x)  # type: ignore[return-value]


def summarize_hand(hand: str | Path | HandSpec, *, num_surface_points: int = 2000) -> HandSummary:
    """The key facts of a hand: DOF, fingers and their joints, couplings, the palm centre and the key points at rest.

    Raises:
        ValueError: an unknown hand name. HandSpecError: a description that does not load.
    """
    spec = hand if isinstance(hand, HandSpec) else load_hand(hand)
    kin = HandKinematics(spec, num_surface_points=num_surface_points)
    with torch.no_grad():
        rest = kin.rest_pose().unsqueeze(0)
        kp = kin.key_points(rest)[0].double().numpy()
        collision = float(kin.self_collision(rest)[0])
    fingers = tuple(
        FingerSummary(f.name, tuple(f.joints), f.middle.link, _point(kp[1 + 2 * k]), f.tip.link, _point(kp[2 + 2 * k]))
        for k, f in enumerate(spec.fingers)
    )
    return HandSummary(
        spec=spec, num_links=len(kin.link_names), palm_centre=_point(kin.palm_centre.double().numpy()),
        p0=_point(kp[0]), fingers=fingers, couplings=tuple(f"{c.joint} = {c.ratio:g} x {c.driver}" for c in spec.coupled),
        rest_self_collision=collision,
    )  # fmt: skip
