# Grasp synthesis defaults for any hand (used when recipes/synth/<hand>.yaml does not exist).
# crossgrasp synth --hand NAME --limit 20
hand: shadow   # default: any hand without its own recipe (the CLI's --hand wins)
objects:
  set: train
  every: 4        # a spread over the set's families (random_urdfs blobs and the procedural shapes), 316 objects
  limit: 40
synth:            # crossgrasp.demos.SynthConfig
  batch: 32
  steps: 150
  w_fc: 1.0
  w_palm: 100.0   # the palm touches too (measured: kept 28.5 % of candidates vs 27.7 % without, 8 objects)
select:           # crossgrasp.demos.pipeline.SynthOptions
  grasps_per_object: 10
  max_rounds: 3
  max_validate: 12
  min_q1: 0.04
seed: 0
workers: 2
out: data/grasps  # data/grasps/shadow/<object>.npz
