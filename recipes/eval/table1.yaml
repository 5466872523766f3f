# Table 1 on the whole YCB test split: 73 objects x the 24 fixed poses x the five shipped hands, each episode seeded on
# its own, in chunks of 4 objects written as they finish (resumable). `make table1` runs it, then its report:
#   crossgrasp table1 eval/table1 --resume --workers 2
#   crossgrasp table1 eval/table1 --report --plot docs/img/table1_full.png
# A quick look at another policy: crossgrasp table1 eval/table1 policy=runs/train/cpu/policy.pt objects=4 out=q.json
policy: null          # the shipped policy (checkpoints/policy/shadow_cpu/policy.pt)
hands: [shadow, schunk_svh, mano, rutgers, allegro]
objects: 73
poses: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23]
max_steps: 200
workers: 2
episode_seed: 1
chunk: 4
out: benchmarks/results/table1_full.json
lift_procedure: legacy  # the lift test these records ran (SimConfig.lift_procedure); grip and a new out re-measure
