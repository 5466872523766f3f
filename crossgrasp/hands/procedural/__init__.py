"""Procedural dexterous hands: capsule phalanges on a convex palm, written as URDF + OBJ.

Describe a hand with :class:`HandParams` (palm and fingers) and :class:`FingerParams` (one kinematic chain per
finger, thumb first), then call :func:`generate_hand` to write ``<name>.urdf`` and ``meshes/*.obj``. Two presets ship
with the package: :func:`mano_like` (MANO's kinematic layout with anthropometric link lengths) and
:func:`rutgers_like` (an approximation of the Rutgers hand used by She et al., ECCV 2024; no official model exists).

Frame convention (all presets; every length in metres, every angle in radians):

* The palm link (``palm``, the URDF root; no world link, no floating joint) has its origin at the wrist end of the
  palm's centre line, on the palm's mid-plane.
* ``+x`` is the forward axis (wrist -> fingers).
* ``+z`` is the palm's outward normal ``d_up``: the side the palm faces. Flexion curls fingers toward ``+z``.
* ``+y = z x x`` (right-handed). A right hand seen from its palm side with the fingers pointing up has ``+y`` on the
  viewer's left, so the presets (right hands) put the thumb on the ``-y`` side and the little finger on ``+y``.

Finger frames. Each finger starts at ``FingerParams.base_position`` with orientation ``base_rpy`` (URDF roll-pitch-yaw
about the palm's fixed x, y, z axes: ``R = Rz(yaw) Ry(pitch) Rx(roll)``). In a finger's local frame the bone runs
along ``+x`` and ``+z`` is its palmar (pad) side. Joint axes in that frame:

* ``"flexion"``: axis ``-y``; a positive angle curls the finger toward its local ``+z``.
* ``"abduction"``: axis ``+z``; a positive angle swings the finger toward its local ``+y`` (the little-finger side
  for an unrotated finger of a right hand).
* ``"twist"``: axis ``+x``; rotation about the bone.
* ``"fixed"``: no motion (a rigid joint, e.g. a distal phalanx fused to the middle one).

Joint layout. ``FingerParams.joints`` is a flat sequence such as ``[abduction, flexion, flexion, flexion]``. Joints
are grouped per phalanx: ``"abduction"`` and ``"twist"`` joints share their location with the next joint of the
sequence, and a ``"flexion"`` or ``"fixed"`` joint closes the group and carries the next phalanx. So the example
gives a 2-DOF MCP (abduction then flexion, through a 1 g intermediate link) followed by PIP and DIP. The number of
groups must equal the number of phalanges.

Names. Joint ``<finger>_<joint name>`` (``index_mcp_abd``, ``index_mcp_flex``, ``index_pip``, ``index_dip``);
phalanx link ``<finger>_<link name>`` (``index_proximal``, ``index_middle``, ``index_distal``; the thumb of the
presets has ``thumb_metacarpal``, ``thumb_proximal``, ``thumb_distal``); the intermediate link of a multi-DOF joint is
``<finger>_<joint name>_link`` (``index_mcp_abd_link``).

Geometry. Phalanx ``i`` of length ``L`` and radius ``r`` is a capsule on the segment from its joint (``x = 0``) to
the next joint (``x = L``); the last phalanx's segment ends at ``x = L - r``, so its tip lies exactly at
``(L, 0, 0)`` in its link frame. Neighbouring phalanges of a finger therefore overlap only around their shared joint
centre, for every joint angle. Each capsule is tessellated to a convex OBJ used for both visual and collision. The
palm is the convex prism (thickness ``palm_thickness``, centred on ``z = 0``) over an outline that runs from the wrist
edge (``x = 0``, ``|y| <= palm_width / 2``) to a front edge at ``x = palm_length`` minus an optional lateral setback
profile (to follow the arc of the knuckles). Inertials: mass, centre of mass and inertia tensor of each link's own
mesh (exact for the polyhedron that PyBullet collides with; a ``(16, 12)`` capsule has about 95% of the ideal
capsule's volume) at ``finger_density`` / ``palm_density``; intermediate links carry 1 g.

PyBullet notes: load the URDF with ``flags=pybullet.URDF_USE_INERTIA_FROM_FILE`` to keep these inertias, and read
link frames (``getLinkState(...)[4:6]``), not centres of mass, when comparing with the URDF. PyBullet inflates each
convex mesh by a collision margin of about 1 mm, so its ``getClosestPoints`` distances are about 2 mm below the true
gaps: the presets leave at least about 3 mm between non-adjacent links at rest (see :func:`rest_pose_clearances`).
"""

from crossgrasp.hands.procedural.files import PRESETS, write_preset
from crossgrasp.hands.procedural.geometry import _capsule_mesh as _capsule_mesh
from crossgrasp.hands.procedural.kinematics import link_transforms, rest_pose_clearances
from crossgrasp.hands.procedural.model import _build as _build
from crossgrasp.hands.procedural.params import JOINT_KINDS, FingerParams, HandParams, JointParams
from crossgrasp.hands.procedural.presets import BUCHHOLZ_1992, MANO_REFERENCES, mano_like, rutgers_like
from crossgrasp.hands.procedural.summary import describe_hand, dimension_rows, hand_config
from crossgrasp.hands.procedural.urdf import generate_hand, urdf_text

__all__ = [
    "BUCHHOLZ_1992",
    "JOINT_KINDS",
    "MANO_REFERENCES",
    "PRESETS",
    "FingerParams",
    "HandParams",
    "JointParams",
    "describe_hand",
    "dimension_rows",
    "generate_hand",
    "hand_config",
    "link_transforms",
    "mano_like",
    "rest_pose_clearances",
    "rutgers_like",
    "urdf_text",
    "write_preset",
]
