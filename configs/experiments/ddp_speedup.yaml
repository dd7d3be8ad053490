# experiments/ddp_speedup.py: kinepose fit DIR --devices N --strategy ddp against 1 process.
files: 8
frames: 300
devices: 1,2
mode: sequence
out: experiments/results
