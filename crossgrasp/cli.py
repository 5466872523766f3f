"""The `crossgrasp` command: one entry point with verbs, each a thin call into the library.

crossgrasp hands list                      one hand name a line
crossgrasp hands show NAME [--out PNG]     DOF, fingers, key points, and a picture of the rest pose
crossgrasp hands check PATH.yaml           validate a user's hand (exit 0 valid, 2 with the errors)
crossgrasp hands gallery [--out PNG]       all shipped hands in one picture
crossgrasp ibs show [--hand H] [--object NAME] [--out PNG]   a hand, an object and their IBS coloured by component
crossgrasp transfer --hand NAME|YAML [--recipe YAML] [--updates N]   a new hand's adapter (policy frozen)
crossgrasp synth --hand NAME --objects SET [--recipe YAML] [--limit N] [--workers N]   validated grasps into a store
crossgrasp demos record --hand NAME [--store DIR] [--episodes N] [--out DIR]   demo buffer + the expert's success rate
crossgrasp demos gif --hand NAME [--store DIR] [--object NAME] [--out GIF]     a GIF of one demonstration
crossgrasp train RECIPE.yaml [--resume] [section.field=value ...]   SAC training (recipes/train/)
crossgrasp plot-run RUN_DIR... [--out PNG]  the learning curve of a training run (eval.json, log/), or runs compared
crossgrasp evaluate --policy PT --hand NAME [--adapter PT] [--objects SET] [--object-limit N] [--poses ...]
                                           success rate and mean Q1 on the fixed test poses
crossgrasp demo [--out DIR]                the main job available today: the hand gallery and a summary
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

__all__ = ["build_parser", "main"]

log = logging.getLogger("crossgrasp")

PRESETS = ("mano_like", "rutgers_like")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="crossgrasp", description="One grasping policy, many dexterous hands.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    verbs = parser.add_subparsers(dest="verb", required=True)

    hands = verbs.add_parser("hands", help="list, show, check and picture hand models")
    hv = hands.add_subparsers(dest="action", required=True)
    hv.add_parser("list", help="one shipped hand name a line")
    show = hv.add_parser("show", help="DOF, fingers, key points and a rest-pose picture")
    show.add_argument("name", help="a hand name or a path to a hand YAML")
    show.add_argument("--out", type=Path, default=None, help="PNG path (default: runs/hands/NAME.png)")
    check = hv.add_parser("check", help="validate a hand YAML and its URDF")
    check.add_argument("path", help="a hand YAML (or a shipped hand name)")
    gen = hv.add_parser("generate", help="write a procedural hand (URDF, meshes, YAML) from a preset")
    gen.add_argument("preset", choices=sorted(PRESETS), help="the preset to start from")
    gen.add_argument("--out", type=Path, required=True, help="folder to write into")
    gen.add_argument("--name", default=None, help="name of the new hand (default: the preset's)")
    gal = hv.add_parser("gallery", help="all shipped hands in one picture")
    gal.add_argument("--out", type=Path, default=Path("runs/hands/gallery.png"))

    env = verbs.add_parser("env", help="the grasping environment")
    ev = env.add_subparsers(dest="action", required=True)
    echeck = ev.add_parser("check", help="run a few random episodes; print steps/s and the flags seen")
    echeck.add_argument("--hand", default="shadow", help="a hand name or YAML path")
    echeck.add_argument("--objects", default="smoke", help="an object set name")
    echeck.add_argument("--split", default="train", choices=["train", "test"])
    echeck.add_argument("--episodes", type=int, default=3)
    echeck.add_argument("--max-steps", type=int, default=50, help="steps per episode (truncation)")
    echeck.add_argument("--seed", type=int, default=0)

    ibs = verbs.add_parser("ibs", help="the interaction bisector surface")
    iv = ibs.add_subparsers(dest="action", required=True)
    ishow = iv.add_parser("show", help="picture of a hand, an object and their IBS coloured by component (PNG)")
    ishow.add_argument("--hand", default="shadow", help="a hand name or YAML path")
    ishow.add_argument("--objects", default="ycb", help="an object set name")
    ishow.add_argument("--object", default="005_tomato_soup_can", help="an object of that set")
    ishow.add_argument("--distance", type=float, default=0.08, help="palm centre to object centre (m)")
    ishow.add_argument("--elevation", type=float, default=40.0, help="degrees")
    ishow.add_argument("--azimuth", type=float, default=20.0, help="degrees")
    ishow.add_argument("--out", type=Path, default=Path("runs/ibs/ibs.png"))

    tr = verbs.add_parser("transfer", help="train a new hand's adapter, the policy frozen (recipes/transfer/)")
    tr.add_argument("--hand", required=True, help="a shipped hand name or a path to your hand's YAML")
    tr.add_argument("--recipe", type=Path, default=None, help="default: recipes/transfer/<hand>.yaml or default.yaml")
    tr.add_argument("--updates", type=int, default=None, help="override the recipe's number of updates")
    tr.add_argument("--out", type=Path, default=None, help="override the recipe's output folder")
    tr.add_argument("--threads", type=int, default=1, help="torch intra-op threads (the recipes were timed with 1)")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")

    sy = verbs.add_parser("synth", help="synthesise and validate static grasps of a hand into a grasp store")
    sy.add_argument("--hand", default=None, help="a hand name or YAML path (default: the recipe's)")
    sy.add_argument("--objects", default=None, help="an object set name (default: the recipe's)")
    sy.add_argument("--recipe", type=Path, default=None, help="default: recipes/synth/<hand>.yaml or default.yaml")
    sy.add_argument("--limit", type=int, default=None, help="only the first N objects of the set")
    sy.add_argument("--workers", type=int, default=None, help="worker processes (default: the recipe's)")
    sy.add_argument("--out", type=Path, default=None, help="the store's root folder (default: the recipe's)")
    sy.add_argument("--no-progress", action="store_true", help="no progress bar")

    dm = verbs.add_parser("demos", help="interpolated demonstrations from a grasp store")
    dv = dm.add_subparsers(dest="action", required=True)
    for name, helptext in (("record", "record demos into a replay buffer; print the expert's success rate"),
                           ("gif", "a GIF of one demonstration episode")):  # fmt: skip
        p = dv.add_parser(name, help=helptext)
        p.add_argument("--hand", default="shadow", help="a hand name or YAML path")
        p.add_argument("--store", type=Path, default=Path("data/grasps"), help="the grasp store's root")
        p.add_argument("--objects", default="train", help="the object set the grasps are of")
        p.add_argument("--ibs-v", type=int, default=10, help="IBS grid resolution of the recorded observations")
        p.add_argument("--ibs-points", type=int, default=512, help="IBS points of the recorded observations")
        p.add_argument(
            "--start", choices=("initial", "pregrasp"), default="initial",
            help="initial: from the env's start distribution via the pre-grasp (the paper); pregrasp: at the pre-grasp",
        )  # fmt: skip
        p.add_argument("--seed", type=int, default=0, help="seeds the env and the demonstrations' starts")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
    rec = dv.choices["record"]
    rec.add_argument("--episodes", type=int, default=None, help="at most this many episodes")
    rec.add_argument("--per-object", type=int, default=20, help="at most this many grasps per object")
    rec.add_argument("--out", type=Path, default=None, help="default: runs/demos/<hand>")
    gif = dv.choices["gif"]
    gif.add_argument("--object", default=None, help="an object with grasps (default: the first in the store)")
    gif.add_argument("--grasp", type=int, default=0, help="which of its grasps (with --object)")
    gif.add_argument("--tries", type=int, default=10, help="without --object: the first demo that lifts, of this many")
    gif.add_argument("--out", type=Path, default=None, help="default: runs/demos/<hand>.gif")

    tn = verbs.add_parser("train", help="SAC training of the policy from a recipe (recipes/train/)")
    tn.add_argument("recipe", type=Path, help="a training recipe, e.g. recipes/train/smoke.yaml")
    tn.add_argument("overrides", nargs="*", help="section.field=value overrides, e.g. collector.total_frames=200")
    tn.add_argument("--resume", action="store_true", help="continue from the run folder's checkpoint")
    tn.add_argument("--no-progress", action="store_true", help="no progress bar")

    pr = verbs.add_parser("plot-run", help="the learning curve of a training run (or several, compared) as a PNG")
    pr.add_argument("run", type=Path, nargs="+", help="a training run's folder (checkpoint.out); several: compared")
    pr.add_argument("--out", type=Path, default=None, help="default: RUN/learning_curve.png (one run)")
    pr.add_argument("--labels", nargs="*", default=None, help="one legend label per run (comparing; default: names)")

    ev = verbs.add_parser("evaluate", help="a policy on the fixed test poses of held-out objects: success rate, Q1")
    ev.add_argument("--policy", type=Path, required=True, help="a policy file (a training run's policy.pt)")
    ev.add_argument("--hand", required=True, help="the hand to drive (a name or a YAML)")
    ev.add_argument("--adapter", type=Path, default=None, help="its learned adapter checkpoint (default: Jacobian)")
    ev.add_argument(
        "--threads", type=int, default=1,
        help="torch intra-op threads (1: a one-observation step gains nothing from more, and beside other work "
        "2 threads ran 20x slower, OpenMP spinning)",
    )  # fmt: skip
    ev.add_argument("--objects", default="ycb", help="the object set (default: the YCB test objects)")
    ev.add_argument("--object-limit", type=int, default=None, help="its first N objects")
    ev.add_argument("--poses", type=int, nargs="*", default=None, help="test pose indices 0..23 (default: all)")
    ev.add_argument("--max-steps", type=int, default=200)
    ev.add_argument("--seed", type=int, default=12345)
    ev.add_argument("--out", type=Path, default=None, help="write the result (with per-episode records) as JSON")
    ev.add_argument("--gif", type=Path, default=None, help="a GIF of the first successful episode (else the first)")

    demo = verbs.add_parser("demo", help="run the main job available today")
    demo.add_argument("--out", type=Path, default=Path("runs/demo"))
    return parser


def _show(name: str, out: Path | None) -> int:
    from crossgrasp.hands import HandKinematics, load_hand
    from crossgrasp.viz.hands import render_hand

    spec = load_hand(name)
    kin = HandKinematics(spec, num_surface_points=2000)
    kp = kin.key_points(kin.rest_pose().unsqueeze(0))[0].detach().double().numpy()
    print(f"hand {spec.name}: {spec.num_fingers} fingers, {spec.dof} actuated joints, s_key has {spec.key_dim} numbers")
    print(f"  urdf: {spec.urdf_path}")
    print(f"  palm: link {spec.palm.link}, centre (hand frame) {kin.palm_centre.double().numpy().round(4).tolist()}")
    if spec.coupled:
        print("  coupled: " + ", ".join(f"{c.joint} = {c.ratio:g} x {c.driver}" for c in spec.coupled))
    print("  key points at rest (hand frame, m):")
    print(f"    p_0 {kp[0].round(4).tolist()}")
    for k, f in enumerate(spec.fingers):
        print(f"    {f.name}: joints {', '.join(f.joints)}")
        print(
            f"      middle ({f.middle.link}) {kp[1 + 2 * k].round(4).tolist()}  tip ({f.tip.link}) {kp[2 + 2 * k].round(4).tolist()}"
        )
    path = render_hand(spec, out or Path("runs/hands") / f"{spec.name}.png")
    print(f"  picture: {path}")
    return 0


def _check(path: str) -> int:
    from crossgrasp.hands import HandKinematics, HandSpecError, UrdfError, load_hand

    try:
        spec = load_hand(path)
        kin = HandKinematics(spec, num_surface_points=2000)
    except (HandSpecError, UrdfError, ValueError) as exc:
        print(f"INVALID: {exc}", file=sys.stderr)
        return 2
    from crossgrasp.hands.urdf import read_urdf
    from crossgrasp.sim.check import fk_agreement

    try:
        fk_err = fk_agreement(kin)
    except Exception as exc:  # PyBullet reports load failures as a bare "error" exception
        print(f"INVALID: PyBullet could not load {spec.urdf_path}: {exc}", file=sys.stderr)
        return 2
    if fk_err > 1e-5:
        print(f"INVALID: PyBullet and pytorch_kinematics disagree on link positions by {fk_err:.2e} m", file=sys.stderr)
        return 2
    model = read_urdf(spec.urdf_path)
    no_mass = [n for n, link in model.links.items() if link.collisions and link.mass is None]
    rest = float(kin.self_collision(kin.rest_pose().unsqueeze(0))[0])
    print(f"OK: {spec.name}: {spec.num_fingers} fingers, {spec.dof} actuated joints, {len(kin.link_names)} links")
    print(f"  PyBullet vs pytorch_kinematics link positions agree to {fk_err:.1e} m")
    if no_mass:
        print(f"  warning: links without <inertial> (PyBullet then assumes 1 kg each): {no_mass}")
    print(f"  self-collision at rest: {rest:.2e} m ({len(kin.pair_m)} link pairs tested)")
    if kin.rest_contact_pairs:
        print(
            f"  note: {len(kin.rest_contact_pairs)} link pairs touch at the rest pose and are not tested: {kin.rest_contact_pairs}"
        )
    return 0


def _generate(preset: str, out: Path, name: str | None) -> int:
    import dataclasses

    import yaml

    from crossgrasp.hands import procedural

    params = getattr(procedural, preset)()
    if name:
        params = dataclasses.replace(params, name=name)
    urdf = procedural.generate_hand(params, out)
    config = procedural.hand_config(params, urdf.name)
    yaml_path = out / f"{params.name}.yaml"
    text = yaml.safe_dump(config, sort_keys=False, default_flow_style=None)
    yaml_path.write_text(
        f"# generated by `crossgrasp hands generate {preset}`; edit, then `crossgrasp hands check`\n{text}"
    )
    print(f"wrote {urdf} and {yaml_path}")
    return _check(str(yaml_path))


def _gallery(out: Path) -> Path:
    from crossgrasp.hands import list_hands, load_hand
    from crossgrasp.viz.hands import render_gallery

    return render_gallery([load_hand(n) for n in list_hands()], out)


def _env_check(args) -> int:
    import dataclasses
    import time
    from collections import Counter

    import torch
    from torchrl.envs.utils import check_env_specs
    from tqdm import tqdm

    from crossgrasp import keys
    from crossgrasp.envs import EnvConfig, GraspEnv

    env = GraspEnv(
        hand=args.hand, objects=args.objects, split=args.split, seed=args.seed,
        config=dataclasses.replace(EnvConfig(), max_steps=args.max_steps),
    )  # fmt: skip
    try:
        check_env_specs(env, seed=args.seed)
        flags: Counter = Counter()
        g = torch.Generator().manual_seed(args.seed)
        high = env.action_spec.space.high
        steps, t0 = 0, time.perf_counter()
        for _ in tqdm(range(args.episodes), desc=f"{env.spec.name} on {env.objects.name}", unit="episode"):
            td = env.reset()
            flags["episodes"] += 1
            while True:
                td["action"] = (torch.rand(high.shape, generator=g) * 2 - 1) * high
                td = env.step(td)["next"]
                steps += 1
                flags["near_contact_steps"] += int((td[keys.NEAR_CONTACT] > 3).any())
                flags["collision_steps"] += int(td[keys.COLLISION].any())
                if td["done"].item():
                    for key in (keys.STOPPED, keys.SUCCESS, keys.OBJECT_LOST, "truncated"):
                        flags[key] += int(td[key].item())
                    break
        rate = steps / (time.perf_counter() - t0)
    finally:
        env.close()
    print(
        f"OK: {steps} steps in {flags['episodes']} episodes, {rate:.0f} steps/s (episode resets and lift tests included)"
    )
    print("flags: " + ", ".join(f"{k}={v}" for k, v in flags.items()))
    return 0


def _ibs_show(hand: str, objects: str, name: str, distance: float, elevation: float, azimuth: float, out: Path):
    from crossgrasp.envs.static_scene import make_static_scene
    from crossgrasp.objects import load_object_set
    from crossgrasp.viz.ibs import render_ibs

    objs = load_object_set(objects)
    if name not in objs.names:
        print(f"error: no object {name!r} in set {objects!r}; some valid names: {', '.join(objs.names[:8])}, ...")
        return 2
    scene = make_static_scene(hand, objs.get(name), distance=distance, elevation_deg=elevation, azimuth_deg=azimuth)
    return render_ibs(scene, out)


RECIPES = Path(__file__).resolve().parent.parent / "recipes"


def _transfer(args) -> int:
    import torch
    import yaml

    from crossgrasp.adaptation import save_adapter, train_adapter
    from crossgrasp.adaptation.evaluate import evaluate_adapter
    from crossgrasp.adaptation.train import adapter_meta
    from crossgrasp.hands import HandKinematics, load_hand
    from crossgrasp.io import atomic_write_json
    from crossgrasp.provenance import code_version

    spec = load_hand(args.hand)
    path = args.recipe
    if path is None:
        own = RECIPES / "transfer" / f"{spec.name}.yaml"
        path = own if own.exists() else RECIPES / "transfer" / "default.yaml"
    if not Path(path).exists():
        print(f"error: recipe {path} not found; the shipped ones are in {RECIPES / 'transfer'}")
        return 2
    recipe = yaml.safe_load(Path(path).read_text()) or {}
    unknown = set(recipe) - {"hand", "adapter", "train", "eval", "out"}
    if unknown:
        print(f"error: recipe {path} has unknown sections {sorted(unknown)}; valid: adapter, train, eval, out, hand")
        return 2
    train_kw = dict(recipe.get("train") or {})
    if args.updates is not None:
        train_kw["updates"] = args.updates
    out = Path(args.out or recipe.get("out") or Path("runs/transfer") / spec.name)
    out.mkdir(parents=True, exist_ok=True)
    if args.threads < 1:
        print(f"error: --threads must be >= 1, got {args.threads}")
        return 2
    torch.set_num_threads(args.threads)
    kin = HandKinematics(spec, num_surface_points=500, dtype=torch.float32)
    print(f"transfer to {spec.name} ({spec.num_fingers} fingers, {spec.dof} DOF): recipe {path}, output {out}")
    adapter, _ = train_adapter(
        kin,
        checkpoint=out / "train.pt",
        progress=not args.no_progress,
        adapter_kwargs=recipe.get("adapter"),
        **train_kw,
    )
    meta = adapter_meta(
        out / "train.pt", recipe=str(path), adapter_kwargs=recipe.get("adapter") or {}, threads=args.threads,
        code=code_version(),
    )  # fmt: skip
    save_adapter(out / "adapter.pt", adapter, meta)
    ev = recipe.get("eval") or {}
    report = evaluate_adapter(kin, adapter, samples=int(ev.get("samples", 2048)), seed=int(ev.get("seed", 12345)))
    report.update({k: meta[k] for k in ("recipe", "updates", "code", "hand", "train_seconds", "contact_bank")})
    atomic_write_json(out / "report.json", report, indent=2)
    print(
        f"adapter: {out / 'adapter.pt'}\n"
        f"held-out reachable requests: median residual {100 * report['median_residual']:.1f}% of the request "
        f"(zero action: 100%), self-collision after the step in {100 * report['self_collision_rate']:.2f}% of samples "
        f"(starts and exact targets collision-free); report: {out / 'report.json'}"
    )
    return 0


def _synth(args) -> int:
    import json

    from crossgrasp.demos.pipeline import synthesize_objects
    from crossgrasp.demos.recipe import load_synth_recipe, recipe_objects
    from crossgrasp.demos.store import GraspStore

    try:
        recipe = load_synth_recipe(args.recipe, hand=args.hand)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}")
        return 2
    hand = args.hand or recipe.hand
    objects_name = args.objects or recipe.objects
    from crossgrasp.hands import load_hand

    spec = load_hand(hand)
    objects = recipe_objects(recipe, set_name=objects_name, limit=args.limit)
    out = args.out or recipe.out
    store = GraspStore(out, spec.name)
    workers = args.workers if args.workers is not None else recipe.workers
    print(
        f"synth {spec.name} on {objects_name} ({len(objects)} objects, {len(store.done())} already in {store.folder}); "
        f"recipe {recipe.path}, {workers} worker(s)"
    )
    stats = synthesize_objects(spec, objects, store, recipe.options, workers=workers, progress=not args.no_progress)
    summary = store.summary()
    print(
        f"this run: {stats['objects_done']} objects, {stats['grasps']} grasps kept of {stats['validated']} validated "
        f"({stats['proposed']} proposed) in {stats['seconds']:.0f} s = {stats['grasps_per_minute']:.0f} grasps/min"
    )
    print(json.dumps(summary, indent=2))
    return 0


def _train(args) -> int:
    from crossgrasp.io import CheckpointError
    from crossgrasp.training import Trainer, load_train_config

    try:
        cfg = load_train_config(args.recipe, args.overrides)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}")
        return 2
    trainer = Trainer(cfg, progress=not args.no_progress)
    try:
        result = trainer.run(resume=args.resume)
    except CheckpointError as exc:
        print(f"error: {exc}")
        return 2
    print(
        f"{cfg.checkpoint.out}: {result['frames']} frames, {result['updates']} updates, {result['episodes']} episodes "
        f"({result['successes']} lifted), demo transitions {result['demo_transitions']}; "
        + ", ".join(f"{k} {result[k]:.3g}" for k in ("loss_actor", "loss_qvalue", "alpha") if k in result)
    )
    return 0


def _evaluate(args) -> int:
    import torch

    from crossgrasp.io import CheckpointError, atomic_write_json
    from crossgrasp.training.evaluate import evaluate_policy_file

    if args.threads < 1:
        print(f"error: --threads must be >= 1, got {args.threads}")
        return 2
    torch.set_num_threads(args.threads)
    try:
        result = evaluate_policy_file(
            str(args.policy), args.hand, adapter=str(args.adapter) if args.adapter else None, objects=args.objects,
            object_limit=args.object_limit, poses=args.poses, max_steps=args.max_steps, seed=args.seed, progress=True,
            gif=str(args.gif) if args.gif else None,
        )  # fmt: skip
    except (FileNotFoundError, ValueError, CheckpointError) as exc:
        print(f"error: {exc}")
        return 2
    if args.out is not None:
        atomic_write_json(args.out, result)
    print(
        f"{result['hand']} on {result['objects']} ({result['episodes']} episodes): success "
        f"{100 * result['success_rate']:.1f} %, mean Q1 of the successes {result['mean_q1']:.3f}"
    )
    return 0


def _demos(args) -> int:
    from crossgrasp.demos.episodes import DemoConfig
    from crossgrasp.demos.record import RecordConfig, record_demos
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.geometry.ibs import IBSConfig
    from crossgrasp.hands import load_hand
    from crossgrasp.io import atomic_write_json
    from crossgrasp.objects import load_object_set

    spec = load_hand(args.hand)
    store = GraspStore(args.store, spec.name)
    have = [n for n in store.done() if len(store.load(n))]
    if not have:
        print(f"error: no grasps of {spec.name} in {store.folder}; make some with: crossgrasp synth --hand {spec.name}")
        return 2
    objects = load_object_set(args.objects)
    missing = [n for n in have if n not in objects]
    if missing:
        print(f"error: {len(missing)} objects of the store are not in set {args.objects!r} (e.g. {missing[0]})")
        return 2
    ibs = IBSConfig(v=args.ibs_v, num_points=args.ibs_points)
    demo = DemoConfig(start=args.start)
    if args.action == "gif":
        from crossgrasp.viz.episode import follow_object, save_gif

        names = [args.object] if args.object else have
        if args.object and args.object not in have:
            print(
                f"error: no grasps of {spec.name} on {args.object!r} in {store.folder}; objects with grasps: {have[:5]}"
            )
            return 2

        tries = [(n, i) for n in names for i in range(len(store.load(n)))]
        tries = tries[args.grasp : args.grasp + 1] if args.object else tries[: args.tries]
        for k, (name, i) in enumerate(tries):
            frames: list = []
            one = RecordConfig(grasps_per_object=1, ibs=ibs, demo=demo, seed=args.seed + k)
            _, stats = record_demos(
                spec, _OneGrasp(store, name, i), objects.subset([name]), one,
                on_step=lambda env, frames=frames: frames.append(follow_object(env.base_env.world)),
            )  # fmt: skip
            if stats["successes"] or k == len(tries) - 1:
                break
        frames += [frames[-1]] * 10  # hold the last frame (after the lift) for a moment
        out = save_gif(frames[::2], args.out or Path("runs/demos") / f"{spec.name}.gif", fps=15)
        verdict = "lifted it" if stats["successes"] else "did not lift it"
        print(
            f"{out}: {spec.name} on {name}, grasp {i}: {stats['mean_steps']:.0f} steps, {verdict} "
            f"(demo {k + 1} of the {len(tries)} tried)"
        )
        return 0
    from crossgrasp.demos.replay import DemoSeededReplay

    cfg = RecordConfig(grasps_per_object=args.per_object, ibs=ibs, demo=demo, seed=args.seed)
    trajectories, stats = record_demos(
        spec, store, objects.subset(have), cfg, progress=not args.no_progress, max_episodes=args.episodes
    )
    out = args.out or Path("runs/demos") / spec.name
    import torch

    data = torch.cat([t.reshape(-1) for t in trajectories])
    rb = DemoSeededReplay(env_capacity=1, demo_capacity=max(len(data), 1))
    rb.extend_demos(data)
    rb.save(out / "buffer")
    from crossgrasp.demos.replay import transition_bytes

    stats["transition_bytes"] = transition_bytes(data)
    atomic_write_json(out / "expert.json", stats, indent=2)
    print(
        f"{stats['episodes']} demonstrations of {spec.name} on {stats['objects']} objects: expert success "
        f"{100 * stats['success_rate']:.1f}% ({stats['successes']}), {stats['steps']} transitions "
        f"({stats['transition_bytes'] / 1024:.1f} KiB each) in {out / 'buffer'}; stats {out / 'expert.json'}"
    )
    return 0


class _OneGrasp:
    """A read-only view of one grasp of a store (for `crossgrasp demos gif`)."""

    def __init__(self, store, name: str, index: int) -> None:
        self._g, self._name = store.load(name), name
        if not 0 <= index < len(self._g):
            raise SystemExit(f"error: {name} has {len(self._g)} grasps; --grasp must be in [0, {len(self._g) - 1}]")
        self._i = index

    def done(self) -> list[str]:
        return [self._name]

    def load(self, name: str):
        import dataclasses

        g, i = self._g, self._i
        return dataclasses.replace(
            g, hand_pose=g.hand_pose[i : i + 1], q=g.q[i : i + 1], q_closed=g.q_closed[i : i + 1],
            q1=g.q1[i : i + 1], rise=g.rise[i : i + 1],
        )  # fmt: skip


def _demo(out: Path) -> int:
    from crossgrasp.hands import HandKinematics, list_hands, load_hand

    print("crossgrasp demo: the shipped hands, a demonstration, and the shipped policy driving two hands")
    print(f"{'hand':<12}{'K':>3}{'DOF':>5}{'s_key':>7}{'links':>7}{'L_self(rest)':>14}")
    for name in list_hands():
        spec = load_hand(name)
        kin = HandKinematics(spec, num_surface_points=2000)
        rest = float(kin.self_collision(kin.rest_pose().unsqueeze(0))[0])
        print(f"{name:<12}{spec.num_fingers:>3}{spec.dof:>5}{spec.key_dim:>7}{len(kin.link_names):>7}{rest:>14.2e}")
    path = _gallery(out / "hand_gallery.png")
    print(f"gallery: {path}")
    print(f"IBS picture: {_ibs_show('shadow', 'ycb', '005_tomato_soup_can', 0.08, 40.0, 20.0, out / 'ibs.png')}")
    _demo_grasps()
    grasps = RECIPES.parent / "data" / "grasps"
    if (grasps / "shadow").exists():
        print("an interpolated demonstration of a synthesised Shadow grasp (data/grasps), as a GIF:")
        gif = ["demos", "gif", "--hand", "shadow", "--store", str(grasps), "--tries", "3"]
        gif += ["--out", str(out / "demo_shadow.gif")]
        _demos(build_parser().parse_args(gif))
    _demo_policy(out)
    return 0


SHIPPED_POLICY = RECIPES.parent / "checkpoints" / "policy" / "shadow_cpu" / "policy.pt"


def _demo_policy(out: Path, object_index: int = 2, poses: tuple[int, ...] = (0, 9)) -> None:
    """The shipped policy on one YCB object: the Shadow hand (its co-trained adapter) and a transferred hand."""
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.evaluate import evaluate_policy_file

    if not SHIPPED_POLICY.exists():
        print(f"no shipped policy at {SHIPPED_POLICY}: skipping the policy demo")
        return
    ycb = load_object_set("ycb")
    name = ycb.names[object_index]
    adapters = RECIPES.parent / "checkpoints" / "adapters"
    policy_dir = SHIPPED_POLICY.parent
    from crossgrasp.training.policy import read_policy

    counters = read_policy(SHIPPED_POLICY)["meta"].get("counters", {})
    print(
        f"the shipped policy ({policy_dir}: trained on Shadow only, {counters.get('frames', '?')} frames, "
        f"{counters.get('updates', '?')} SAC updates) on YCB {name}, test poses {list(poses)}:"
    )
    for hand, adapter in (("shadow", policy_dir / "adapter.pt"), ("schunk_svh", adapters / "schunk_svh.pt")):
        res = evaluate_policy_file(
            str(SHIPPED_POLICY), hand, adapter=str(adapter), objects="ycb", object_limit=object_index + 1,
            poses=poses, gif=str(out / f"policy_{hand}.gif"), episodes_of=[object_index],
        )  # fmt: skip
        q1 = res["mean_q1"]
        print(
            f"  {hand:<12} success {res['success_rate'] * 100:5.1f} % of {res['episodes']}, mean Q1 "
            + ("-" if q1 != q1 else f"{q1:.3f}")
            + f", GIF {res['gif']['path']}"
        )


def _demo_grasps(object_name: str = "005_tomato_soup_can") -> None:
    """A scripted side grasp of a YCB object by every hand, judged by the lift test (no policy involved)."""
    import torch

    from crossgrasp.hands import HandKinematics, list_hands, load_hand
    from crossgrasp.objects import load_object_set
    from crossgrasp.sim.scripted import scripted_side_grasp
    from crossgrasp.sim.world import GraspWorld

    asset = load_object_set("ycb").get(object_name)
    print(
        f"one fixed scripted side grasp of YCB {object_name} per hand, then the lift test (close, squeeze, lift 0.6 m;"
    )
    print("pass at 0.2 m). No policy is involved: finding a grasp that holds, for every hand, is the policy's job.")
    for name in list_hands():
        spec = load_hand(name)
        world = GraspWorld(spec)
        try:
            world.set_object(asset.urdf_path())
            kin = HandKinematics(spec, num_surface_points=500, dtype=torch.float64)
            result = world.lift_test(scripted_side_grasp(world, kin))
        finally:
            world.close()
        verdict = "holds" if result.success else "drops"
        print(f"  {name:<12}{verdict:>6}  object rose {result.rise:+.3f} m, {result.touching_joints} joints touching")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    if args.verb == "hands":
        if args.action == "list":
            from crossgrasp.hands import list_hands

            print("\n".join(list_hands()))
            return 0
        if args.action == "show":
            return _show(args.name, args.out)
        if args.action == "check":
            return _check(args.path)
        if args.action == "generate":
            return _generate(args.preset, args.out, args.name)
        if args.action == "gallery":
            print(_gallery(args.out))
            return 0
    if args.verb == "env" and args.action == "check":
        return _env_check(args)
    if args.verb == "ibs" and args.action == "show":
        res = _ibs_show(args.hand, args.objects, args.object, args.distance, args.elevation, args.azimuth, args.out)
        if isinstance(res, int):
            return res
        print(res)
        return 0
    if args.verb == "transfer":
        return _transfer(args)
    if args.verb == "synth":
        return _synth(args)
    if args.verb == "demos":
        return _demos(args)
    if args.verb == "train":
        return _train(args)
    if args.verb == "evaluate":
        return _evaluate(args)
    if args.verb == "plot-run":
        from crossgrasp.viz.curves import plot_learning_curve, plot_run_comparison

        bad = [str(r) for r in args.run if not r.is_dir()]
        if bad:
            print(f"error: {', '.join(bad)}: not a training run's folder")
            return 2
        if len(args.run) == 1:
            print(plot_learning_curve(args.run[0], args.out or args.run[0] / "learning_curve.png"))
            return 0
        if args.out is None:
            print("error: comparing runs needs --out PNG")
            return 2
        try:
            print(plot_run_comparison(args.run, args.out, labels=args.labels))
        except ValueError as exc:
            print(f"error: {exc}")
            return 2
        return 0
    if args.verb == "demo":
        return _demo(args.out)
    return 2  # pragma: no cover - argparse rejects unknown verbs


if __name__ == "__main__":
    sys.exit(main())
