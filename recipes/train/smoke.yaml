# Smoke: seconds of training end to end (demos from the committed Shadow grasps, collection, SAC updates, checkpoint).
# It runs in `make test` (tests/test_training.py), which asserts finite losses and that both buffers fill.
#   crossgrasp train recipes/train/smoke.yaml
hand: shadow
objects: train
objects_from_store: true   # the env's objects: those with grasps in demos.store
object_limit: 2
seed: 0
observation:               # crossgrasp.geometry.ibs.IBSConfig under ibs, the posed hand cloud's size
  ibs: {v: 6, num_points: 64}
  num_surface_points: 1000
model:                     # crossgrasp.models.ModelConfig: a small network
  d_model: 32
  point_widths: [16, 32]
  ff_dim: 64
sac:
  batch_size: 8
  updates_per_frame: 0.5
  init_random_frames: 16
  bc_updates: 30           # behaviour cloning on the demos first (not the paper's; see recipes/train/cpu.yaml)
  bc_batch_size: 16
replay:
  env_capacity: 1000
  demo_capacity: 1000
demos:
  store: data/grasps
  episodes: 2
  per_object: 1
env:                       # crossgrasp.envs.grasp_env.EnvConfig: the episode cap and the reward terms
  max_steps: 30
collector:
  frames_per_batch: 16
  total_frames: 48
checkpoint:
  out: runs/train/smoke
  every_seconds: 0
adapter:                   # the learned adapter, trained beside SAC (a few small updates)
  kind: learned
  init: checkpoints/adapters/shadow.pt
  updates_per_frame: 0.25
  settings: {batch: 16, self_collision_every: 4, contact_bank: 4, pool_batches: 4}
eval:                      # one held-out episode, short
  every_frames: 32
  objects: ycb
  object_limit: 1
  poses: [0]
  max_steps: 8
