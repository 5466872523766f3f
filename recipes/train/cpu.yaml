# cpu: what this machine (2 cores, 24 GiB, no GPU) trains, in resumable chunks.
#   crossgrasp train recipes/train/cpu.yaml            # starts, or with --resume continues runs/train/cpu
#   crossgrasp train recipes/train/cpu.yaml --resume   # every chunk after the first
# Smaller than the paper (labelled wherever its numbers appear): IBS v = 10 and 512 points instead of 20 and 4096,
# the CPU-sized transformer (crossgrasp.models.ModelConfig defaults) instead of hidden 512, replay 60k + 40k instead
# of 100k + 50k.
# Memory budget (benchmarks/bench_training.py measures a transition): ~53 KiB per transition at 512 IBS points, so
# the two buffers at capacity hold 100k x 53 KiB ~ 5.0 GiB of RAM; each checkpoint writes them to replay-<frames>/
# (same size on disk) plus ~10 MB of networks and optimiser states.
hand: shadow
objects: train
objects_from_store: true   # train on the objects that have demonstrations (data/grasps/shadow)
seed: 123456               # the predecessor's seed
observation:               # crossgrasp.geometry.ibs.IBSConfig under ibs, the posed hand cloud's size
  ibs: {v: 10, num_points: 512, radius: 0.18}
  num_surface_points: 4000
model: {}                  # crossgrasp.models.ModelConfig defaults (transformer, d_model 64, 2 layers)
sac:                       # the predecessor's SAC (PAPER_FACTS.md section 8) ...
  gamma: 0.99
  tau: 0.005
  lr_actor: 3.0e-4
  lr_critic: 3.0e-4
  lr_alpha: 3.0e-5
  batch_size: 32
  updates_per_frame: 0.5   # ... except 1 update per 2 frames: updates are this machine's bottleneck
  init_random_frames: 0    # the demo buffer replaces random exploration
  bc_updates: 15000        # NOT the paper: behaviour cloning of the actor on the demo buffer before SAC, because
  bc_batch_size: 64        # this budget is ~1/6 of the paper's updates (SAC then trains the clone; BENCHMARKS.md);
                           # 3000 (run v2) left the cloning loss at 0.37, still falling
  bc_stop_weight: 1.0      # the stop's error as its own term (a plain mean over 37 coordinates never learnt to stop)
  bc_weight: 5.0           # NOT the paper: cloning beside SAC (TD3+BC's normalisation), because SAC alone traded
                           # the clone away within 10k frames (run v2: 42 % -> 0 % stops, no lifts); 0.5 (runs
                           # v3-v10) let the motion leave the demos (v10: 0 % stops at 5k frames), 5.0 kept it (v11)
  terminal_share: 0.125    # NOT the paper: 1/8 of each SAC batch are terminal transitions (stops), which are ~0.5 %
                           # of the replay: v4's critic scored stopping below going on where stopping had paid
                           # (benchmarks/critic_probe.py; RESULTS.md "Runs v10-v11")
  critic_warmup: 2000      # NOT the paper: critic-only updates on the demos before the first frame (~4 min)
  bootstrap_reach: false   # the predecessor's code: the reaching reward is not bootstrapped (crossgrasp.training.loss);
                           # runs v1-v3 bootstrapped it, and SAC traded the clone's stops for touching on (v3: 79 -> 21 %)
  # init_policy: checkpoints/policy/shadow_cpu/policy.pt   # start from a clone already made (then bc_updates: 0)
  # Tried and left off (RESULTS.md, "Runs v4-v8"): bc_scale_weight (fit the spread), alpha_init,
  # target_entropy_per_dim, a 10x slower actor: with them the held-out stops fell to 12-17 % by 10k frames (v8, v9)
  # against 75 % without (v4). This file is run v11's configuration (v11 started from the v3 clone via init_policy).
replay:
  env_capacity: 60000
  demo_capacity: 40000
demos:
  store: data/grasps
  episodes: 250            # recorded before the first frame (~160 steps each: ~40k transitions)
  per_object: 3
  # from_replay: runs/demos/shadow_cpu_buffer   # reuse a saved demo buffer instead of recording (checked)
  start: initial           # each demo starts from the env's own start distribution (the paper's interpolation
                           # initial pose -> pre-grasp -> grasp); "pregrasp" is the predecessor's code
adapter:                   # trained beside SAC, starting from the shipped self-supervised Shadow adapter
  kind: learned
  init: checkpoints/adapters/shadow.pt
  updates_per_frame: 0.25
  replay_fraction: 0.25
  settings: {lr: 3.0e-4, lr_final: 1.0e-5, updates: 250000}
env:                       # crossgrasp.envs.grasp_env.EnvConfig: the episode cap and the reward terms
  max_steps: 200
collector:
  frames_per_batch: 200
  total_frames: 500000
  workers: 1
  sync: false              # one env process beside the learner: 7.5 frames/s against 6.8 in process (BENCHMARKS.md)
eval:                      # held-out: 4 YCB objects x 6 of their fixed test poses, every 10k frames
  every_frames: 10000
  objects: ycb
  object_limit: 4
  poses: [0, 3, 9, 14, 18, 23]
  max_steps: 200
checkpoint:
  out: runs/train/cpu
  every_seconds: 600
log:
  wandb: true              # offline: runs/train/cpu/wandb (wandb sync it to upload)
