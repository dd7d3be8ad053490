# experiments/benchmark.py: speed and memory of KinePose.fit (throughput, real clip, scaling).
#   python experiments/benchmark.py --threads 1 --methods lm,slsqp --dtypes float32
methods: lm,lbfgs,slsqp
out: experiments/results/
seed: 0
threads: 2
dtypes: float32,float64
devices: auto                   # auto = cpu, plus cuda when available; or e.g. cpu,cuda
device: null                    # one device (e.g. cuda): overrides devices
large_frames: 1000,10000,100000,1000000   # section 'large': B x T frames per row
slsqp_frames: 10
max_iter: null                  # solver cap (smoke runs)
sections: throughput,real,scaling    # also: large (B x T up to 10^6, for a GPU)
quick: false                    # 30-frame clips, batch 6, float32 only, scaling at 30, 300
