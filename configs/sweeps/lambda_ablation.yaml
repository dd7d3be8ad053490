# The lambda ablation of experiments/paper_tables.py as a sweep: its grid of 8 lambdas x
# algorithms 2 (M = 5) and whole sequence on the 12 ablation sequences (seed 0), lm, float64;
# every grid point once (16 trials), objective mean MPJAS (rad) as the script's E_mean.
#   kinepose sweep configs/sweeps/lambda_ablation.yaml --trials 16 --out sweeps/lambda_ablation
name: lambda_ablation
direction: minimize
sampler: {type: grid, seed: 0}
objective:
  kind: synthetic_mpjas
  data: {set: ablation, frames: 30, seed: 0, dtype: float64}
  fit: {method: lm}
space:
  temporal_weight: {type: categorical, choices: [0.0, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0]}
  algorithm: {type: categorical, choices: ["2_5", "seq"]}
