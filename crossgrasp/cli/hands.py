"""`crossgrasp hands list|show|check|generate|gallery`: the shipped hands and a user's own."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from crossgrasp.cli.args import add_verb

__all__ = ["add_parser", "run"]

PRESETS = ("mano_like", "rutgers_like")  # crossgrasp.hands.procedural.PRESETS (kept here so --help imports nothing)


def add_parser(verbs) -> None:
    """`hands` and its actions."""
    hands = add_verb(verbs, "hands", help="list, show, check and picture hand models")
    actions = hands.add_subparsers(dest="action", required=True, metavar="ACTION")
    add_verb(actions, "list", help="one shipped hand name a line")
    show = add_verb(actions, "show", help="DOF, fingers, key points and a rest-pose picture")
    show.add_argument("name", help="a hand name or a path to a hand YAML")
    show.add_argument("--out", type=Path, default=None, help="PNG path (default: runs/hands/NAME.png)")
    check = add_verb(actions, "check", help="validate a hand YAML and its URDF (exit 0 valid, 2 with the errors)")
    check.add_argument("path", help="a hand YAML (or a shipped hand name)")
    gen = add_verb(actions, "generate", help="write a procedural hand (URDF, meshes, YAML) from a preset")
    gen.add_argument("preset", choices=PRESETS, help="the preset to start from")
    gen.add_argument("--out", type=Path, required=True, help="folder to write into")
    gen.add_argument("--name", default=None, help="name of the new hand (default: the preset's)")
    gal = add_verb(actions, "gallery", help="all shipped hands in one picture")
    gal.add_argument("--out", type=Path, default=Path("runs/hands/gallery.png"))
    hands.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.action == "list":
        from crossgrasp.hands import list_hands

        print("\n".join(list_hands()))
        return 0
    if args.action == "show":
        return _show(args.name, args.out)
    if args.action == "check":
        return _check(args.path)
    if args.action == "generate":
        from crossgrasp.hands.procedural import write_preset

        urdf, yaml_path = write_preset(args.preset, args.out, name=args.name)
        print(f"wrote {urdf} and {yaml_path}")
        return _check(str(yaml_path))
    from crossgrasp.viz.hands import render_shipped_gallery

    print(render_shipped_gallery(args.out))
    return 0


def _show(name: str, out: Path | None) -> int:
    from crossgrasp.hands.check import summarize_hand
    from crossgrasp.viz.hands import render_hand

    s = summarize_hand(name)
    spec = s.spec
    print(f"hand {spec.name}: {spec.num_fingers} fingers, {spec.dof} actuated joints, s_key has {spec.key_dim} numbers")
    print(f"  urdf: {spec.urdf_path}")
    print(f"  palm: link {spec.palm.link}, centre (hand frame) {list(s.palm_centre)}")
    if s.couplings:
        print("  coupled: " + ", ".join(s.couplings))
    print("  key points at rest (hand frame, m):")
    print(f"    p_0 {list(s.p0)}")
    for f in s.fingers:
        print(f"    {f.name}: joints {', '.join(f.joints)}")
        print(f"      middle ({f.middle_link}) {list(f.middle)}  tip ({f.tip_link}) {list(f.tip)}")
    print(
        f"  picture (rest and flexed): {render_hand(spec, out or Path('runs/hands') / f'{spec.name}.png', flexed=True)}"
    )
    return 0


def _check(path: str) -> int:
    """The report of `crossgrasp.sim.check.check_hand`: OK and the facts on stdout (0), or INVALID and why on
    stderr (2)."""
    from crossgrasp.sim.check import check_hand

    r = check_hand(path)
    if not r.ok:
        for error in r.errors:
            print(f"INVALID: {error}", file=sys.stderr)
        return 2
    print(f"OK: {r.name}: {r.num_fingers} fingers, {r.dof} actuated joints, {r.num_links} links")
    print(f"  PyBullet vs pytorch_kinematics link positions agree to {r.fk_error:.1e} m")
    lift = ", ".join(f"{v * 100:+.1f}" for v in r.flex_lift)
    print(f"  flexing the fingers moves the fingertips along the palm normal by {lift} cm (toward the grasping side)")
    for warning in r.warnings:
        print(f"  warning: {warning}")
    if r.links_without_mass:
        print(f"  warning: links without <inertial> (PyBullet then assumes 1 kg each): {list(r.links_without_mass)}")
    print(f"  self-collision at rest: {r.rest_self_collision:.2e} m ({r.pairs_tested} link pairs tested)")
    if r.rest_contact_pairs:
        pairs = list(r.rest_contact_pairs)
        print(f"  note: {len(pairs)} link pairs touch at the rest pose and are not tested: {pairs}")
    return 0
