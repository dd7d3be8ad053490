# experiments/refiner_curve.py: validation curve of a kinepose-lightning refiner run.
run: lightning_logs/refiner/version_0
train_config: configs/experiments/refiner.yaml
out: experiments/results
