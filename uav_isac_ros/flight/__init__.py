"""Flying a plan (CONTRACT section 5, "Tracking tolerance"), without ROS: ``follower_dynamics`` (the simulated
vehicle of the ``follower`` node and of ``bench/bench_follower.py``) and ``tracking_monitor`` (what the planner's
``planner: tracking`` diagnostics decide from the flown poses)."""
