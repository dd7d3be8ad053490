# experiments/lifter_study.py: a lifter trained four ways (configs/experiments/lifter_*.yaml),
# several seeds, evaluated on held-out Bandai clips raw and after KinePose.fit.
#   python experiments/lifter_study.py
#   python experiments/lifter_study.py --seeds 0 --epochs 2 --jobs 1 --plot null --cost false
seeds: "0,1,2"
ways: mpjpe,bones,kinepose,kinepose_danskin
epochs: null                 # null: each config's max_epochs
jobs: 3                      # seed workers at a time (1 torch thread each)
out: experiments/results/lifter_study
plot: docs/images/lifter_study.png
eval_chunk: 64               # frames per fitted chunk of a held-out clip
eval_max_chunks: 1           # chunks per clip (null: all)
cost: true                   # the step-cost table (CPU s per step, side by side)
cost_steps: 9                # steps 1..9 timed (a multiple of 3: every-3rd-step variants amortised exactly)
aggregate_only: false
worker: null
