# experiments/paper_tables.py: the paper's Table 1, Table 2, Fig. 6 and the lambda ablation.
# Every key is an option of the script; override on the command line, e.g.
#   python experiments/paper_tables.py --methods lm --dtype float32 --threads 1
#   python experiments/paper_tables.py --config my_tables.yaml --quick true
methods: lm,lbfgs,slsqp         # comma-separated: lm, lbfgs, slsqp
algorithms: 1a,1b,2_3,2_5,seq   # the paper's 1a 1b 2_3 2_5, and seq (whole sequence)
out: experiments/results/
seed: 0
quick: false                    # 1 sequence per speed and kind, lambda grid (0, 0.5, 2)
lam: null                       # a lambda to use instead of running the ablation
per_group: 4                    # sequences per speed and kind
slsqp_per_group: null           # fewer sequences for slsqp (null: per_group)
slsqp_seq: false                # also run slsqp in mode=sequence
dtype: float64                  # float32 or float64
threads: 2
max_iter: null                  # solver iteration cap (null: the solver's)
fit: "{}"                       # extra KinePose.fit keywords as JSON, e.g. '{"temporal": "paper"}'
