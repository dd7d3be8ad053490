# experiments/slsqp_compare.py: lm and lbfgs against the SLSQP reference on small sequences.
#   python experiments/slsqp_compare.py --frames 12
frames: 12
methods: lm,lbfgs,slsqp
algorithms: 1a,1b,2_5,seq
out: experiments/results
