# experiments/bench_layer.py: time / memory of the differentiable layer's backward modes and
# their gradient error against finite differences.
#   python experiments/bench_layer.py --threads 1
frames: 30,300,900
threads: 1
repeat: 2
unroll_steps: 5
fd_seeds: 3
device: cpu
skip_accuracy: false
