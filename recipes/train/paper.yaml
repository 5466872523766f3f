# paper: the paper's sizes (PAPER_FACTS.md sections 2, 3 and 8), for a GPU machine or a cluster; not run here.
#   crossgrasp train recipes/train/paper.yaml collector.workers=8
#   crossgrasp train recipes/train/paper.yaml collector.backend=ray collector.ray_address=auto adapter.train=false
# Memory budget: a transition at 4096 IBS points is ~0.42 MiB (benchmarks/bench_training.py measures it at 512 and
# scales), so 100k env + 50k demo transitions are ~62 GiB: the buffers are memory-mapped (replay.memmap) under
# runs/train/paper/memmap, and a checkpoint copies them (another ~62 GiB of disk).
# Ray: the env processes are Ray actors; the adapter cannot be trained beside SAC there (its weights reach local env
# processes through shared memory), so a Ray run freezes it (adapter.train=false with adapter.init) or runs local.
hand: shadow
objects: train
objects_from_store: true
seed: 123456
observation:               # crossgrasp.geometry.ibs.IBSConfig under ibs, the posed hand cloud's size
  ibs: {v: 20, num_points: 4096, radius: 0.18}
  num_surface_points: 13000
model:                     # the "paper-like" widths of benchmarks/bench_models.py (the predecessor: hidden 512)
  d_model: 256
  ff_dim: 512
  point_widths: [64, 128, 512]
  key_hidden: 256
  head_hidden: 256
sac:
  gamma: 0.99
  tau: 0.005
  lr_actor: 3.0e-4
  lr_critic: 3.0e-4
  lr_alpha: 3.0e-5
  batch_size: 32
  updates_per_frame: 1.0   # 1 update per env step ...
  init_random_frames: 0
replay:
  env_capacity: 100000
  demo_capacity: 50000
  memmap: true
demos:
  store: data/grasps
  episodes: 1000           # ~50k demo transitions (the predecessor: the first 50k env steps)
  per_object: 20
adapter:                   # joint training from scratch, as many updates as SAC's
  kind: learned
  init: null
  updates_per_frame: 1.0
  replay_fraction: 0.25
  settings: {updates: 800000}
env:                       # crossgrasp.envs.grasp_env.EnvConfig: the episode cap and the reward terms
  max_steps: 200
collector:
  frames_per_batch: 1000
  total_frames: 800000     # ... so 800k updates
  workers: 8
eval:
  every_frames: 20000
  objects: ycb
  object_limit: null
  poses: null              # all 24 fixed poses per object
  max_steps: 200
checkpoint:
  out: runs/train/paper
  every_seconds: 900
log:
  wandb: true
