# Temporal weight lambda of mode=sequence on the 12 synthetic ablation sequences (seed 0),
# objective MPJAS vs ground truth (rad). A trial takes a few seconds on one CPU core.
#   kinepose sweep configs/sweeps/temporal_weight.yaml --trials 8 --out sweeps/temporal_weight
name: temporal_weight
direction: minimize
sampler: {type: tpe, seed: 0}
objective:
  kind: synthetic_mpjas
  data: {set: ablation, frames: 30, seed: 0, dtype: float32}
  fit: {mode: sequence, method: lm}
space:
  temporal_weight: {type: float, low: 0.01, high: 4.0, log: true}
