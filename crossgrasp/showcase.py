"""The main job available today (`crossgrasp demo`), as steps that each return what they found.

1. `shipped_hands`: every shipped hand's summary (fingers, DOF, key point size, links, self-collision at rest);
2. `crossgrasp.viz.hands.render_shipped_gallery` and `crossgrasp.viz.ibs.ibs_picture`: the hand gallery and an IBS;
3. `teacher_demos`: the closed-loop privileged teacher (`crossgrasp.demos.teacher`) reaching and lifting a training
   object with every shipped hand, from the env's own start, as a GIF per hand;
4. `demonstration_gif`: an interpolated demonstration of a synthesised Shadow grasp (the shipped grasp store);
5. `policy_demo`: the shipped policy (trained on Shadow only) driving Shadow and a transferred hand on a YCB object.

Steps 3 to 5 need the shipped data (``data/grasps``, ``checkpoints/``: `crossgrasp.paths`) and return None without it.
The caller (the `demo` verb) prints each step's result as it arrives.

Example:
    >>> [h.spec.name for h in shipped_hands()][:2]
    ['allegro', 'mano']
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from crossgrasp.hands.check import HandSummary, summarize_hand
from crossgrasp.paths import GRASP_STORE, SHIPPED_ADAPTERS, SHIPPED_POLICY, find_shipped

__all__ = [
    "DEMO_OBJECT",
    "TRANSFER_HAND",
    "PolicyDemo",
    "TeacherDemo",
    "demonstration_gif",
    "policy_demo",
    "shipped_hands",
    "teacher_demos",
]

DEMO_OBJECT = "005_tomato_soup_can"  # the YCB object of the IBS picture
TRANSFER_HAND = "schunk_svh"  # the hand the shipped policy drives through its transfer adapter


def shipped_hands() -> list[HandSummary]:
    """`summarize_hand` of every shipped hand, by name."""
    from crossgrasp.hands import list_hands

    return [summarize_hand(name) for name in list_hands()]


@dataclasses.dataclass(frozen=True)
class TeacherDemo:
    """One teacher episode of a hand: the object, the grasp, whether the env's lift test passed, steps, the GIF."""

    hand: str
    object: str
    grasp: int
    success: bool
    steps: int
    tried: int
    gif: Path


def teacher_demos(out: str | Path, *, tries: int = 6, objects: int = 12, progress: bool = True) -> list[TeacherDemo]:
    """Per shipped hand with grasps in the shipped store: teacher episodes from GraspEnv's own starts (seeds 0, 1, ...;
    over the hand's first `objects` stored training objects) until one lifts (at most `tries`), as
    ``out/teacher_<hand>.gif`` (the camera following the object). Hands without shipped grasps are left out."""
    from tqdm.auto import tqdm

    from crossgrasp.demos.export import stored_objects
    from crossgrasp.demos.rollout import TeacherExpert, expert_episode
    from crossgrasp.demos.store import GraspStore, GraspStoreError
    from crossgrasp.demos.teacher import GraspTeacher
    from crossgrasp.envs import GraspEnv
    from crossgrasp.hands import list_hands, load_hand
    from crossgrasp.viz.episode import ending, episode_gif, follow_object

    root = find_shipped(GRASP_STORE)
    if root is None:
        return []
    results = []
    for name in tqdm(list_hands(), desc="teacher episodes", unit="hand", disable=not progress, leave=False):
        spec = load_hand(name)
        store = GraspStore(root, spec.name)
        try:
            objs = stored_objects(store, "train")
        except GraspStoreError:
            continue
        env = GraspEnv(hand=spec, objects=objs.subset(objs.names[:objects]), seed=0)
        expert = TeacherExpert(GraspTeacher(spec))
        try:
            for k in range(tries):
                frames: list = []
                _, info = expert_episode(
                    env, expert, store, seed=k, on_step=lambda e, f=frames: f.append(follow_object(e.world))
                )
                if info["success"] or k == tries - 1:
                    gif = episode_gif(  # the lifted object held a moment
                        frames, Path(out) / f"teacher_{spec.name}.gif", every=2, hold=12,
                        title=f"teacher, {spec.name} | {info['object']} grasp {info['grasp']}",
                        ending=ending(info),
                    )  # fmt: skip
                    results.append(
                        TeacherDemo(
                            spec.name, info["object"], info["grasp"], info["success"], info["steps"], k + 1, gif
                        )
                    )
                    break
        finally:
            env.close()
    return results


def demonstration_gif(out: str | Path, *, hand: str = "shadow", tries: int = 3) -> dict[str, Any] | None:
    """`crossgrasp.demos.export.save_demo_gif` of the shipped grasps of `hand` (the first of `tries` demos that
    lifts); None when the shipped grasp store has no grasps of it."""
    from crossgrasp.demos.export import save_demo_gif
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.hands import load_hand

    root = find_shipped(GRASP_STORE)
    spec = load_hand(hand)
    if root is None or not (root / spec.name).is_dir():
        return None
    return save_demo_gif(spec, GraspStore(root, spec.name), out, tries=tries)


@dataclasses.dataclass(frozen=True)
class PolicyDemo:
    """The shipped policy on one YCB object: what it is, and `crossgrasp.eval.evaluate_policy_file`'s
    result per hand (``success_rate``, ``episodes``, ``mean_q1``, ``gif``, ...)."""

    policy: Path
    frames: Any
    updates: Any
    object: str
    poses: tuple[int, ...]
    results: dict[str, dict]


def policy_demo(
    out: str | Path, *, object_index: int = 2, poses: tuple[int, ...] = (0, 9), progress: bool = True
) -> PolicyDemo | None:
    """The shipped policy on YCB object `object_index` at test `poses`: the Shadow hand through its co-trained
    adapter, and `TRANSFER_HAND` through its transfer adapter, with a GIF each (``out/policy_<hand>.gif``). None
    when the policy is not shipped here."""
    from crossgrasp.eval.episodes import evaluate_policy_file
    from crossgrasp.objects import load_object_set
    from crossgrasp.paths import shipped_path
    from crossgrasp.training.policy import read_policy

    policy = find_shipped(SHIPPED_POLICY)
    if policy is None:
        return None
    out = Path(out)
    adapters = {
        "shadow": policy.parent / "adapter.pt",
        TRANSFER_HAND: shipped_path(f"{SHIPPED_ADAPTERS}/{TRANSFER_HAND}.pt"),
    }
    counters = read_policy(policy)["meta"].get("counters", {})
    results = {}
    for hand, adapter in adapters.items():
        results[hand] = evaluate_policy_file(
            str(policy), hand, adapter=str(adapter), objects="ycb", object_limit=object_index + 1, poses=poses,
            gif=str(out / f"policy_{hand}.gif"), episodes_of=[object_index], progress=progress,
        )  # fmt: skip
    return PolicyDemo(
        policy=policy, frames=counters.get("frames", "?"), updates=counters.get("updates", "?"),
        object=load_object_set("ycb").names[object_index], poses=tuple(poses), results=results,
    )  # fmt: skip
