# Transfer recipe: a new adapter for the rutgers hand, the policy frozen (paper: 50k updates from scratch).
# The adapter is trained self-supervised (crossgrasp/adaptation/train.py: cycle loss through differentiable FK plus
# the self-collision loss, w = 1), so no environment or policy runs here; the policy later drives the hand through it.
#   crossgrasp transfer --hand rutgers                      # this recipe
#   crossgrasp transfer --hand rutgers --updates 2000       # a quick run (label its numbers as such)
hand: rutgers
adapter:            # crossgrasp.adaptation.LearnedAdapter keyword arguments
  hidden: [128, 128]
train:              # crossgrasp.adaptation.train_adapter keyword arguments (TrainSettings)
  updates: 50000
  batch: 256
  lr: 1.0e-3
  self_collision_weight: 1.0
  self_collision_every: 10
  self_collision_batch: 32
  seed: 0
eval:               # held-out reachable requests at the policy's per-step scale
  samples: 2048
  seed: 12345
out: runs/transfer/rutgers   # adapter.pt (the adapter), train.pt (resumable training state), report.json
