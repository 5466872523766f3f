"""The closed-loop teacher's settings (`crossgrasp.demos.teacher` describes what each one does in the teacher's steps)."""

from __future__ import annotations

import dataclasses

from crossgrasp.config import setting

__all__ = ["HAND_SETTINGS", "STOP_MOVES", "TeacherConfig", "teacher_config"]


STOP_MOVES = ("press", "squeeze", "back", "+x", "-x", "+y", "-y", "+rz", "-rz")
"""The moves `TeacherConfig.stop_moves` may name."""


@dataclasses.dataclass(frozen=True)
class TeacherConfig:
    """The teacher's settings (m, rad; per-step bounds are `ActionLayout`'s, used at `margin` x each).

    Attributes:
        pregrasp_distance: the pre-grasp is the grasp backed off this far along its approach (at least).
        pregrasp_clearance, max_pregrasp_distance: with the object's mesh given to `reset`, each grasp's pre-grasp is
            backed off farther (1 cm at a time, at most `max_pregrasp_distance`) until the open hand's surface points
            clear the object by `pregrasp_clearance`.
        slow_distance, slow_speed: over the last `slow_distance` of the approach the hand moves at `slow_speed` x the
            translation bound.
        open_amounts: the approach's open hand: each closing joint backed off one of these from the grasp's (rad; the
            first whose approach clears the object, see `sweep_clearance`).
        sweep_clearance: the open hand swept along the approach must clear the object by this.
        line_tolerance, angle_tolerance: the palm is on the approach line within this lateral offset and angle.
        funnel: the lateral offset that still counts as on the line grows by this much per metre the palm is back
            from the grasp along it (0: a cylinder of `line_tolerance`): a hand a little off the line approaches,
            correcting as it goes, instead of reaching back to the pre-grasp, so that the labels near the object
            form one field a student can follow (the teacher's own lifts: BENCHMARKS.md "Distillation").
        arrive_tolerance, arrive_angle: the hand is at the grasp within these.
        track_tolerance: the measured joints track their targets within this (rad, every joint) before the stop.
        close_tolerance, close_keypoints: the joint targets within `close_tolerance` of the grasp's (rad, every joint),
            or (when `close_keypoints` > 0) their key points within `close_keypoints` of the grasp's (m, every
            coordinate), have closed. A teacher whose steps reach the env through an adapter (DAgger's collection:
            key point displacements turned into joint changes) needs the key point test: its joint targets never
            land on the grasp's, as key points do not see every joint (what they leave free drifts).
        settle_steps: at most this many steps waiting at the grasp for the joints to track.
        min_settle_steps, still_distance: before the stop, wait at least `min_settle_steps` with the joint targets at
            the grasp's, until the object moves less than `still_distance` per step (the defaults: off; waiting
            longer did not lift more, BENCHMARKS.md "Teacher").
        push_tolerance: the object moving this far during the approach (before the closing) sends the hand back to
            the pre-grasp.
        contact_distance: on the approach, a hand touching the object within this of the grasp starts the closing
            there (a real hand's contact-triggered grasp); touching it farther out sends it back when
            `retreat_on_touch` (else only moving the object by `push_tolerance` does).
        hold_distance: once closing, the teacher keeps closing on the re-targeted grasp unless the palm ends up
            farther than this from it (then it starts over).
        max_retries: at most this many such retreats per episode.
        knocked_retry: a palm knocked more than `hold_distance` off the grasp while closing starts over from another
            grasp (the knocked one is tried last) instead of the same one.
        stall_steps: a hand that has come less than one translation bound closer to its grasp over this many steps
            (a reach held off by the table or the object, an approach pushing the object ahead or swinging between
            reach and approach as the object rocks) gives that grasp up: a reach re-selects, an approach counts it as
            a push; an approach with no retry left closes where it is if it touches the object (0: off).
        push_retry: after a push, reach "other" grasps first (the pushed one is tried last) or the "same" grasp
            again, re-targeted on the object where it now lies (the nearest in orientation, so the quickest).
        push_deadline: a push retreats only while `retry_steps` steps are left in the episode (else the approach
            goes on: a retreat with no time for another reach can only end truncated).
        close_at: where the base holds while the fingers close after a touch near the grasp: "touch" (where the hand
            touched) or "grasp" (it goes on to the grasp's pose of that moment, within the step bounds).
        lookahead: before each stop, ask the episode's probe (`GraspEnv.lookahead_stop`, a privileged simulation of the
            stop's step, close, squeeze and lift) whether it would lift; if not, try `stop_moves`, then the presses,
            then open the fingers, back off and try another grasp (a retry, while `max_retries` and `retry_steps`
            allow; else stop anyway). Without a probe (a teacher labelling states outside an env) it stops unasked.
        retry_steps: a retry needs at least this many steps left in the episode (the default, more than an
            episode has, never gives a grasp up after a look-ahead: giving up cost more than it won, BENCHMARKS.md).
        lookahead_presses, press_distance: before giving a grasp up, at most this many times per episode the base
            presses `press_distance` further along the approach and the fingers close one `squeeze_step` further,
            then the stop is simulated again.
        stop_moves: with `lookahead`, a stop the probe says would drop is first varied by these one-step moves of the
            stop's action, each asked about in turn, and the first that would lift is sent instead: "press" / "back"
            (the base one translation bound further along / back along the approach), "+x", "-x", "+y", "-y" (across
            it, in the grasp frame), "+rz", "-rz" (one rotation bound about it) and "squeeze" (the fingers one
            `squeeze_step` further closed). The stop's outcome turns on millimetres (RESULTS.md), so a neighbouring
            stop often lifts where this one drops. Empty: off.
        release_tolerance: giving a grasp up, the fingers open to within this (rad) before the base backs off.
        close_fraction: the closing takes the joints this share of the way from the open pose to the grasp's before
            the stop (the env's stop then closes the hand on the object, as the lift test does).
        preshape_distance, preshape_share: over the approach's last `preshape_distance` the joints already close
            `preshape_share` of that way, in proportion (0: off).
        swing_clearance, swing_arc: the reach keeps the palm up to `swing_clearance` farther from the object's centre
            than the pre-grasp while the direction or the orientation is more than `swing_arc` (rad) from the
            pre-grasp's (in proportion below that), so that the open fingers clear the object as the hand swings.
        reach_pivot: the point of the hand that the reach swings around the object ("palm": the palm centre; "root":
            the root link's origin, which the base action moves, so that turning the hand costs no translation).
        reach_clearance: with the object's mesh, a reach step that would bring the hand's surface points within this
            of the object moves the hand away from the object's centre instead, and one that would take a point
            more than `table_clearance` below the table is raised (0: both off).
        squeeze_step: after a refused stop, the joint targets move this much per step along the closing directions.
        switch_ratio: re-selecting takes another grasp only if its cost is below this share of the current one's.
        rise_weight, rise_reference: choosing a grasp, one whose stored lift test raised the object less than
            `rise_reference` (m) counts `rise_weight` more steps per cm short (a grasp that slipped in its lift test is
            a weaker one; 0: off).
        robust_weight: choosing a grasp, one that failed a share f of its perturbed lift tests (the store's
            ``robustness`` meta, `crossgrasp synth --robustness`) counts `robust_weight` x f more steps (0: off).
        table_clearance: a grasp is reachable if its hand's surface points stay above z = -table_clearance.
        margin: the share of each per-step bound the teacher uses.
        grasps: which grasps the teacher reaches for: the object's "stored" ones, "straight" ones made at `reset`
            from the episode's start, or "both" (the straight ones first, the stored ones once every straight one has
            failed: each stored one counts `stored_penalty` more steps). A straight grasp keeps the start's
            orientation (rolled about the palm normal by one of `straight_rolls`, each roll but the first counting
            `roll_penalty` more steps), its palm centre on the line from the start's palm centre to the object's
            centre, moved `straight_shift` along the hand's x (the fingers' way; < 0: the object sits nearer the
            fingers) and advanced until the palm's surface comes within `straight_touch` of the object, the joints
            `straight_close` of each range from rest along the closing directions (the env's stop closes the rest
            of the way); the approach opens them to rest. A student sees what such a grasp is (straight on, no
            turn), where it cannot see which stored grasp a teacher chose (RESULTS.md "Issue 22, fourth session").
        label_joints: where the label's key point displacements are taken: at the "measured" joints (a student whose
            adapter stands at the measured joints, `keys.QPOS`) or at the joint "target"s (an adapter taken at
            `keys.JOINT_TARGET`: there the label is the exact image of the joint change the env adds to its targets).
        servo: how a step heads for its joint goal: in "joints" (each joint's change bounded on its own) or in
            "keypoints" (the key points' way to the goal's, scaled into the key point bound, turned into the joint
            change by damped least squares at the targets: the path an adapter takes, so that the joints that key
            points do not see stay where the adapter leaves them instead of being steered where no label can say).
    """

    pregrasp_distance: float = setting(0.06, gt=0)
    pregrasp_clearance: float = setting(0.03, ge=0)
    max_pregrasp_distance: float = setting(0.09, gt=0)
    slow_distance: float = setting(0.02, ge=0)
    slow_speed: float = setting(0.6, gt=0, le=1)
    open_amounts: tuple[float, ...] = (0.4, 0.2, 0.0, 0.6)
    sweep_clearance: float = setting(0.003, ge=0)
    line_tolerance: float = setting(0.01, gt=0)
    funnel: float = setting(0.0, ge=0)
    angle_tolerance: float = setting(0.25, gt=0)
    arrive_tolerance: float = setting(0.003, gt=0)
    arrive_angle: float = setting(0.05, gt=0)
    track_tolerance: float = setting(0.05, gt=0)
    close_tolerance: float = setting(1e-6, gt=0)
    close_keypoints: float = setting(0.0, ge=0)
    settle_steps: int = setting(8, ge=0)
    min_settle_steps: int = setting(0, ge=0)
    still_distance: float = setting(1.0, gt=0)
    push_tolerance: float = setting(0.015, gt=0)
    hold_distance: float = setting(0.02, gt=0)
    contact_distance: float = setting(0.015, ge=0)
    retreat_on_touch: bool = False
    close_at: str = setting("grasp", choices=("touch", "grasp"))
    lookahead: bool = True
    retry_steps: int = setting(1000, ge=0)
    lookahead_presses: int = setting(3, ge=0)
    press_distance: float = setting(0.003, ge=0)
    stop_moves: tuple[str, ...] = STOP_MOVES
    release_tolerance: float = setting(0.1, gt=0)
    close_fraction: float = setting(1.0, ge=0, le=1)
    preshape_distance: float = setting(0.04, ge=0)
    preshape_share: float = setting(1.0, ge=0, le=1)
    swing_clearance: float = setting(0.05, ge=0)
    swing_arc: float = setting(0.6, gt=0)
    reach_pivot: str = setting("palm", choices=("palm", "root"))
    reach_clearance: float = setting(0.01, ge=0)
    max_retries: int = setting(2, ge=0)
    knocked_retry: bool = False
    stall_steps: int = setting(0, ge=0)
    push_retry: str = setting("other", choices=("other", "same"))
    push_deadline: bool = False
    label_joints: str = setting("measured", choices=("measured", "target"))
    servo: str = setting("joints", choices=("joints", "keypoints"))
    squeeze_step: float = setting(0.025, ge=0)
    switch_ratio: float = setting(0.7, gt=0, le=1)
    rise_weight: float = setting(0.0, ge=0)
    rise_reference: float = setting(0.6, ge=0)
    robust_weight: float = setting(0.0, ge=0)
    table_clearance: float = setting(0.005, ge=0)
    margin: float = setting(1.0, gt=0, le=1)
    grasps: str = setting("stored", choices=("stored", "straight", "both"))
    straight_rolls: tuple[float, ...] = (0.0, 0.4, -0.4)
    straight_shift: float = -0.04
    straight_touch: float = setting(0.004, ge=0)
    straight_close: float = setting(0.3, ge=0, le=1)
    roll_penalty: float = setting(5.0, ge=0)
    stored_penalty: float = setting(1000.0, ge=0)

    def __post_init__(self) -> None:
        unknown = [m for m in self.stop_moves if m not in STOP_MOVES]
        if unknown:
            raise ValueError(f"stop_moves: {unknown} not among the moves {list(STOP_MOVES)}")
        if self.servo == "keypoints" and self.close_keypoints <= 0:
            raise ValueError(
                "servo: keypoints needs close_keypoints > 0 (e.g. 0.005): stepping in key point space, the joint "
                "targets never land exactly on the grasp's"
            )
        if self.grasps != "stored" and not self.straight_rolls:
            raise ValueError(f"grasps: {self.grasps} needs at least one of straight_rolls (e.g. [0.0])")


HAND_SETTINGS: dict[str, dict] = {}
"""Per hand, the settings that differ from `TeacherConfig`'s defaults (`teacher_config`)."""


def teacher_config(hand: str, overrides=()) -> TeacherConfig:
    """The teacher's settings for the hand named `hand`: the defaults, then its `HAND_SETTINGS` entry, then the dotted
    ``key=value`` `overrides`.

    Raises:
        crossgrasp.config.ConfigError: an override that does not fit `TeacherConfig`.
    """
    from crossgrasp.config import load_config

    return load_config(TeacherConfig, data=dict(HAND_SETTINGS.get(hand, {})), overrides=list(overrides))
