"""`crossgrasp demo`: the main job available today, printed step by step (`crossgrasp.showcase`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from crossgrasp.cli.args import add_verb

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`demo [--out DIR]`."""
    demo = add_verb(verbs, "demo", help="run the main job available today")
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="the folder for its pictures and GIFs")
    demo.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp import showcase
    from crossgrasp.viz.hands import render_shipped_gallery
    from crossgrasp.viz.ibs import ibs_picture

    out: Path = args.out
    print("crossgrasp demo: the shipped hands, the teacher lifting with each, a demonstration, and the shipped student")
    print(f"{'hand':<12}{'K':>3}{'DOF':>5}{'s_key':>7}{'links':>7}{'L_self(rest)':>14}")
    for h in showcase.shipped_hands():
        s = h.spec
        print(f"{s.name:<12}{s.num_fingers:>3}{s.dof:>5}{s.key_dim:>7}{h.num_links:>7}{h.rest_self_collision:>14.2e}")
    print(f"gallery: {render_shipped_gallery(out / 'hand_gallery.png')}")
    print(f"IBS picture: {ibs_picture('shadow', showcase.DEMO_OBJECT, out / 'ibs.png')}")

    print("the closed-loop teacher (privileged state, a stored grasp) reaching and lifting with every shipped hand:")
    demos = showcase.teacher_demos(out)
    if not demos:
        print("  no shipped grasps (data/grasps): skipping the teacher GIFs")
    for d in demos:
        verdict = "lifted it" if d.success else "did not lift it"
        print(
            f"  {d.hand:<12} {d.object}, grasp {d.grasp}: {d.steps} steps, {verdict} (episode {d.tried}); GIF {d.gif}"
        )

    gif = showcase.demonstration_gif(out / "demo_shadow.gif")
    if gif is None:
        print("no shipped Shadow grasps (data/grasps/shadow): skipping the demonstration GIF")
    else:
        verdict = "lifted it" if gif["success"] else "did not lift it"
        print("an interpolated demonstration of a synthesised Shadow grasp (data/grasps), as a GIF:")
        print(
            f"{gif['path']}: shadow on {gif['object']}, grasp {gif['grasp']}: {gif['steps']:.0f} steps, {verdict} "
            f"(demo {gif['tried']} of the {gif['tries']} tried)"
        )

    print("the shipped student (one policy for every hand, distilled from the teacher) on YCB test episodes:")
    shipped = showcase.student_demo(out)
    if shipped is None:
        print("  no shipped student (checkpoints/policy/student_cpu/policy.pt): skipping the student's GIFs")
        return 0
    policy, meta, demos = shipped
    print(
        f"  ({policy.parent}: trained on {', '.join(meta.get('trained_on', []))} by DAgger, rounds 0-"
        f"{meta.get('round', '?')}, {meta.get('updates', '?')} cloning updates; its validation "
        "and YCB figures: its README.md; the episodes below are tried in order until one lifts)"
    )
    for d in demos:
        verdict = f"lifted it after {d.tried} tried" if d.success else f"lifted none of the {d.tried} tried"
        print(f"  {d.hand:<12} {d.object} pose {d.pose}, {d.steps} steps: {verdict} ({d.adapter} adapter); GIF {d.gif}")
    return 0
