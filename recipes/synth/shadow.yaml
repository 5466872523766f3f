# Grasp synthesis for the Shadow hand's training demonstrations (issue 5's dataset: >= 10 validated grasps on >= 200
# training objects). crossgrasp synth --hand shadow   (resumable: finished objects are skipped)
hand: shadow
objects:
  set: train
  every: 2        # a spread over the set's families (random_urdfs blobs and the procedural shapes): 632 objects
  limit: 600       # ~44 % of objects reach 10 grasps (first 100 done): 600 for >= 200 such objects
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
