"""The main job available today (`crossgrasp demo`), as steps that each return what they found.

1. `shipped_hands`: every shipped hand's summary (fingers, DOF, key point size, links, self-collision at rest);
2. `crossgrasp.viz.hands.render_shipped_gallery` and `crossgrasp.viz.ibs.ibs_picture`: the hand gallery and an IBS;
3. `teacher_demos`: the closed-loop privileged teacher (`crossgrasp.demos.teacher`) reaching and lifting a training
   object with every shipped hand, from the env's own start, as a GIF per hand;
4. `demonstration_gif`: an interpolated demonstration of a synthesised Shadow grasp (the shipped grasp store);
5. `student_demo`: the shipped distilled student (one policy, trained on the five hands at once) driving several hands
   on YCB test episodes until each lifts.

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
from crossgrasp.paths import GRASP_STORE, SHIPPED_POLICY, find_shipped

__all__ = [
    "DEMO_OBJECT",
    "STUDENT_HANDS",
    "StudentDemo",
    "TeacherDemo",
    "demonstration_gif",
    "shipped_hands",
    "student_demo",
    "teacher_demos",
]

DEMO_OBJECT = "005_tomato_soup_can"  # the YCB object of the IBS picture
STUDENT_HANDS = ("shadow", "mano", "allegro")  # the hands the demo drives the shipped student with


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
class StudentDemo:
    """The shipped student's episodes with one hand: the GIF is of the first that lifted (else of the last tried)."""

    hand: str
    adapter: str
    tried: int
    lifted: int
    object: str
    pose: int
    success: bool
    steps: int
    gif: Path


def student_demo(
    out: str | Path, *, hands: tuple[str, ...] = STUDENT_HANDS, objects: int = 12, poses: tuple[int, ...] = (0, 12),
    tries: int = 16, seed: int = 1, progress: bool = True,
) -> tuple[Path, dict, list[StudentDemo]] | None:  # fmt: skip
    """The shipped student (`SHIPPED_POLICY`) on the YCB test episodes of the first `objects` objects at test
    `poses`, in that order, with each of `hands` through the adapter its recipe names
    (`crossgrasp.eval.runner.adapter_for`), until one lifts (at most `tries` per hand), as ``out/student_<hand>.gif``.

    Every episode is seeded on its own (`seed`, as `crossgrasp table1 ... episode_seed`), so each is the one Table 1
    plays at that index. Returns (the policy file, its meta, a `StudentDemo` per hand); None when it is not shipped.
    """
    from crossgrasp.adaptation.checkpoint import load_adapter
    from crossgrasp.eval.episodes import NUM_TEST_POSES, evaluate_policy
    from crossgrasp.eval.runner import adapter_for
    from crossgrasp.hands import load_hand
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.config import ObservationSettings
    from crossgrasp.training.env import make_grasp_env
    from crossgrasp.training.policy import load_policy, read_policy
    from crossgrasp.viz.episode import ending, episode_gif, follow_object

    policy = find_shipped(SHIPPED_POLICY)
    if policy is None:
        return None
    payload = read_policy(policy)
    obs = ObservationSettings.from_dict(payload["observation"])
    ycb = load_object_set("ycb")
    ycb = ycb.subset(ycb.names[:objects])
    order = [o * NUM_TEST_POSES + p for p in poses for o in range(len(ycb.names))][:tries]
    results = []
    for name in hands:
        spec = load_hand(name)
        adapter = adapter_for(spec.name, policy)
        env = make_grasp_env(
            spec, obs, ycb, 12345, adapter=None if adapter is None else load_adapter(adapter, spec), split="test"
        )
        try:
            actor = load_policy(policy, spec, example=env.reset())
            lifted = 0
            for k, index in enumerate(order):
                r = evaluate_policy(actor, env, [index], frames=follow_object, episode_seed=seed, progress=False)
                rec = r["records"][0]
                lifted += rec["success"]
                if progress:
                    print(f"  {spec.name:<12} {rec['object']} pose {rec['pose']}: "
                          + ("lifted" if rec["success"] else "no lift"), flush=True)  # fmt: skip
                if rec["success"] or k == len(order) - 1:
                    gif = episode_gif(
                        rec["frames"], Path(out) / f"student_{spec.name}.gif", every=2, hold=12,
                        title=f"student, {spec.name} | {rec['object']} pose {rec['pose']}", ending=ending(rec),
                    )  # fmt: skip
                    via = "jacobian" if adapter is None else str(adapter)
                    demo = StudentDemo(
                        spec.name, via, k + 1, lifted, rec["object"], rec["pose"], rec["success"], rec["steps"], gif
                    )
                    results.append(demo)
                    break
        finally:
            env.close()
    return policy, payload["meta"], results
