# Grasps for any hand mapped from the Shadow hand's store by key point IK (crossgrasp.demos.map_pipeline), then
# validated exactly as synthesised ones (the same filter, lift test and Q1 threshold). Objects the Shadow store has no
# grasps of are left out (no file), so that synthesis can still do them.
# Library: crossgrasp.demos.recipe.map_store(hand="allegro"); CLI: crossgrasp synth --recipe synth/map_default --hand NAME
hand: allegro     # any hand without its own map_<hand>.yaml (the CLI's --hand wins)
objects:
  set: train
  every: 2        # Shadow's recipe's objects (recipes/synth/shadow.yaml): those with Shadow grasps get mapped
  limit: 600
synth:            # crossgrasp.demos.SynthConfig: only the surface sample, the signed distance grid and the filter
  hand_points: 1024
  contact_tolerance: 0.01
  min_contact_fingers: 2
  max_penetration: 0.005
  max_self_collision: 0.001
select:           # crossgrasp.demos.pipeline.SynthOptions, as in synthesis
  grasps_per_object: 10
  max_rounds: 1   # one round: later rounds only jitter the same starts, which mostly converge to the same solutions
  max_validate: 12
  min_q1: 0.04
map:              # crossgrasp.demos.mapping.MapConfig
  source: shadow
  source_root: null   # the store root holding data/grasps/shadow: the recipe's out
  source_joints: q_closed   # Shadow's joints after the lift test's closing (measured: kept / validated 0.45 vs 0.26
                            # for the joints before it, Allegro; 0.65 vs 0.58 Schunk SVH; 6 objects each)
  fingers: null       # by order: the target's k-th finger takes Shadow's k-th (Allegro: thumb, index, middle, ring)
  starts: 4
  fit_iterations: 30
  steps: 100
seed: 0
workers: 2
out: data/grasps  # data/grasps/<hand>/<object>.npz
