# Table 1 of the shipped distilled student on the whole YCB test split: 73 objects x the 24 fixed poses x the five
# shipped hands, each hand through the adapter the student's recipe names (the Jacobian adapter for every hand), each
# episode seeded on its own, in chunks of 4 objects written as they finish (resumable). `make table1` runs it:
#   crossgrasp table1 eval/table1_student --resume --workers 2
#   crossgrasp table1 eval/table1_student --report --plot docs/img/table1_student.png
# The old behaviour clone's table (the SAC-era shipped policy): recipes/eval/table1.yaml (`make table1 TABLE1=eval/table1`).
policy: checkpoints/policy/student_cpu/policy.pt
hands: [shadow, schunk_svh, mano, rutgers, allegro]
objects: 73
poses: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23]
max_steps: 200
workers: 2
episode_seed: 1
chunk: 4
out: benchmarks/results/table1_student.json
lift_procedure: grip  # the lift test the student was trained and validated with (SimConfig's default)
