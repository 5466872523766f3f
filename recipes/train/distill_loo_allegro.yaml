# distill without allegro (leave-one-hand-out): the recipe of distill.yaml with allegro held out of training and validated
# zero-shot beside the four training hands (crossgrasp.training.distill).
#   crossgrasp train recipes/train/distill_loo_allegro.yaml            # starts runs/distill/loo_allegro
#   crossgrasp train recipes/train/distill_loo_allegro.yaml --resume   # every chunk after the first
# Smaller than the paper (labelled wherever its numbers appear): IBS v = 10 and 512 points instead of 20 and 4096, the
# CPU-sized transformer (crossgrasp.models.ModelConfig defaults). The student is the paper's network; what differs from
# the paper is how it learns (DAgger from a teacher instead of 800k SAC updates; CrossDex, ICLR 2025, does the same).
# Memory: a labelled state keeps s_key, the IBS in float16 and the label (LabelBuffer.bytes_per_state; BENCHMARKS.md),
# 13.3 KiB at 512 IBS points: the four buffers at capacity (4 x 60k) ~ 3.0 GiB of memory-mapped disk; each collection's
# checkpoint is a copy of them (runs/distill/loo_allegro/buffer).
kind: distill
hands: [shadow, schunk_svh, mano, rutgers]
held_out: [allegro]       # leave-one-hand-out: validated zero-shot through its adapter, never trained on
objects: train
store: data/grasps
adapters: ""               # the damped-least-squares Jacobian adapter (no file): through it the teacher lifts more
                           # than through the learned adapters (BENCHMARKS.md "Distillation", adapters)
seed: 20240
observation:
  ibs: {v: 10, num_points: 512, radius: 0.18}
  num_surface_points: 4000
  adapter_joints: target   # the adapter stands at the joint targets, where the env adds its joint change
  key_points_at: target    # the state's key points where the hand is driven to (the IBS: where it is)
model: {}
rounds:
  rounds: 20
  first_episodes: 240      # round 0: the teacher alone, a broad start (40 episodes are memorised, not generalised)
  episodes: 120            # per round after it, over the four training hands
  teacher_share: [1.0, 0.5, 0.25, 0.0]   # DAgger's beta per round; 0 from the fourth round on
  updates: 4000            # per round (the student underfits: at 1,500 updates its error was ~half the label)
  batch_size: 64
  lr: 3.0e-4
  stop_weight: 1.0
  balance_parts: true      # key points, dp and dr a third each of the cloning loss (else dp, dr: 6 of 36 coordinates)
  stop_share: 0.125
  teacher_in: adapter      # the teacher's requests through the adapter: the path a student that copies it takes
  processes: 2             # collection workers (the 2-core box: one per core)
  clone_threads: 2         # the cloning updates on both cores (the workers wait meanwhile)
teacher: [close_keypoints=0.005, servo=keypoints, funnel=1.0, swing_clearance=0.0, switch_ratio=1.0, grasps=straight]
                       # the teacher steps in key point space through the student's adapter and labels its own
                       # requests; closed when the key points are within 5 mm of the grasp's. grasps: straight: its
                       # grasps are made at each start, straight in along the palm normal with the start's
                       # orientation (TeacherConfig.grasps; RESULTS.md "Issue 22, fourth session"): a student sees
                       # what they are, where it could not see which stored grasp a teacher chose (runs v3-v5), and
                       # the episodes are drawn from every training object but the validation split's, not only the
                       # ~320 a store holds grasps of. The rest keeps the labels a function of the state: funnel: a
                       # hand off the approach line by up to the distance it is back along it approaches, correcting
                       # on the way; swing_clearance 0: no swing out around the object; switch_ratio 1: at every reach
                       # step the grasp is the one reachable soonest from where the hand is
buffer_capacity: 60000     # per hand: 20 rounds (240 + 19 x 120 episodes, ~150 states each) ~75k; the last 60k kept
validation:                # training-distribution objects no grasp store holds (the odd-numbered blobs; checked)
  objects: [blob_001, blob_003, blob_005, blob_007, blob_009, blob_011, blob_013, blob_015, blob_017, blob_019, blob_021, blob_023, blob_025, blob_027, blob_029, blob_031, blob_033, blob_035, blob_037, blob_039, blob_041, blob_043, blob_045, blob_047, blob_049, blob_051, blob_053, blob_055, blob_057, blob_059, blob_061, blob_063, blob_065, blob_067, blob_069, blob_071, blob_073, blob_075, blob_077, blob_079, blob_081, blob_083, blob_085, blob_087, blob_089, blob_091, blob_093, blob_095]
  poses: [0, 8, 16]        # 48 objects x 3 poses = 144 episodes per hand
  max_steps: 200
  every: 3                 # rounds: a validation is 720 episodes (the held-out hand too) of up to 200 steps (~1 h of
                           # one core while the student seldom stops), a round ~5-10 min
  processes: 2             # hands validated at once, one process each
env:
  max_steps: 200
out: runs/distill/loo_allegro
