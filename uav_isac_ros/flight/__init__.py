"""Flying a plan (CONTRACT sections 5 and 6), without ROS: ``follower_dynamics`` (the second-order simulated
vehicle of the ``follower`` node and of ``bench/bench_follower.py``), ``rotorpy_vehicle`` (RotorPy's multirotor,
the independent vehicle) and ``tracking_monitor`` (what the trajectory server's tracking diagnostics decide from
the flown poses)."""
