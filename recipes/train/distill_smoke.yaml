# distill_smoke: seconds of DAgger end to end on two hands of K = 5 and 4 (collection, labels, cloning, validation,
# checkpoint). It runs in `make test` (tests/test_distill.py).
#   crossgrasp train recipes/train/distill_smoke.yaml
kind: distill
hands: [shadow, allegro]
objects: train
object_limit: 2
store: data/grasps
adapters: ""               # the damped-least-squares Jacobian adapter (no file): through it the teacher lifts more
                           # than through the learned adapters (BENCHMARKS.md "Distillation", adapters)
seed: 0
observation:
  ibs: {v: 6, num_points: 64}
  num_surface_points: 1000
  adapter_joints: target   # the adapter stands at the joint targets, where the env adds its joint change
  key_points_at: target    # the state's key points where the hand is driven to (the IBS: where it is)
model:
  d_model: 32
  point_widths: [16, 32]
  ff_dim: 64
rounds:
  rounds: 2
  episodes: 2
  teacher_share: [1.0, 0.0]
  updates: 10
  batch_size: 16
teacher: [close_keypoints=0.005, servo=keypoints]   # the teacher steps in key point space through the student's
                       # adapter and labels its own requests; closed when the key points are within 5 mm of the grasp's
buffer_capacity: 2000
validation:
  objects: [blob_001]
  poses: [0]
  max_steps: 10
env:
  max_steps: 40
out: runs/distill/smoke
