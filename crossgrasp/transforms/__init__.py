"""TorchRL transforms that turn raw state into the gripper-agnostic observation and gripper-agnostic actions into
joint actions. They read declared keys (`crossgrasp.keys`) and a hand description, never PyBullet, so any env that
emits those keys can use them.

Example:
    >>> from crossgrasp.transforms import grasp_transforms
    >>> chain = grasp_transforms("allegro", num_surface_points=2000)
    >>> [type(t).__name__ for t in chain]
    ['KeyPointTransform', 'IBSTransform', 'AdapterTransform']
"""

from __future__ import annotations

from crossgrasp.transforms.adapter import AdapterTransform
from crossgrasp.transforms.chain import grasp_transforms
from crossgrasp.transforms.depth import DepthSceneTransform
from crossgrasp.transforms.ibs import ContactMapTransform, IBSTransform
from crossgrasp.transforms.keypoints import KeyPointTransform

__all__ = [
    "AdapterTransform",
    "ContactMapTransform",
    "DepthSceneTransform",
    "IBSTransform",
    "KeyPointTransform",
    "grasp_transforms",
]
