# A study to copy: the min throughput against the CRB limit xi_l over 10 random user drops.
#   uav-isac-sweep examples/sweep.yaml --output sweep-out                          # local cluster, one worker per core
#   uav-isac-sweep examples/sweep.yaml --output sweep-out --scheduler tcp://HOST:8786   # a running dask scheduler
# Writes sweep-out/plans/<run id>.json (each the PLAN.json of uav-isac-plan, with its whole scenario),
# sweep-out/results.csv (one row per run) and sweep-out/summary.png. Run it again on the same folder:
# the runs whose plan exists are skipped. 6 limits x 10 drops x 1 method = 60 plans.
base: ../config/paper.yaml          # relative to this file; or a scenario mapping written here
grid:                               # scenario key: values (the Cartesian product of every key listed)
  crb_max_m2: [1.0, 2.5, 5.0, 7.5, 10.0, 20.0]
user_drops:                         # random layouts: drop k draws its users from numpy default_rng([seed, k])
  count: 10
  seed: 0
  box: [-200.0, -200.0, 200.0, 200.0]   # [xmin, ymin, xmax, ymax] in metres, the paper's 400 m x 400 m area
  users: 5
methods: [default]                  # any of: default, scp, paper, taylor-adaptive, taylor-fixed
