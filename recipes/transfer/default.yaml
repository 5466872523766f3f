# Transfer recipe: a new adapter for any hand (used for a hand without its own recipe), the policy frozen (paper: 50k
# updates from scratch). The same settings as the shipped hands' recipes, which produced checkpoints/adapters/*.pt.
# The adapter is trained self-supervised (crossgrasp/adaptation/train.py: the cycle loss through differentiable FK,
# plus w = 1 x the self-collision loss on contact requests), so no environment or policy runs here.
#   crossgrasp transfer --hand my.yaml                     # this recipe
#   crossgrasp transfer --hand my.yaml --updates 2000      # a quick run (label its numbers as such)
hand: null          # set by --hand (a shipped name or a path to your YAML)
adapter:            # crossgrasp.adaptation.LearnedAdapter keyword arguments (its defaults)
  hidden: [96, 96]
  structure: finger   # one MLP per finger, batched block-diagonally
  context: all        # each finger's MLP sees the whole input, its own request first
  activation: relu
  head: bilinear      # dq = A(x) [d; 1]
  bound: clamp        # |dq| <= max_joint, then the joint limits
  normalize: true
train:              # crossgrasp.adaptation.train_adapter keyword arguments (TrainSettings; its defaults)
  updates: 50000
  batch: 96
  lr: 3.0e-3
  lr_final: 1.0e-5            # cosine decay over the updates
  weight_decay: 0.0
  self_collision_weight: 1.0  # w in L = L_point + w L_self (the paper: 1)
  self_collision_every: 20    # an L_self step every 20 updates ...
  self_collision_batch: 16    # ... on 16 contact requests ...
  contact_bank: 256           # ... drawn from 256 cases searched before training
  self_collision_optimizer: separate
  reachable_fraction: 0.75
  policy_weight: 0.1
  max_joint: 0.025
  max_keypoint: 0.005
  grad_clip: 0.0
  sample_reuse: 8
  pool_batches: 16
  seed: 0
eval:               # held-out reachable requests, start and exact target collision-free (crossgrasp.eval.adapter)
  samples: 2048
  seed: 12345
out: null           # runs/transfer/<hand name> when null
