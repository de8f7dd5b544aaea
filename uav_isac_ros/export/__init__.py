"""``uav-isac-export``: a PLAN.json as files that ground stations and autopilots read (CONTRACT section 5).

``source`` (PLAN.json -> ``ExportPlan``), ``timing`` (leg speeds and the predicted lap of a mission
flown by an autopilot), ``mission`` (the MAVLink item sequence), ``fence`` (a polygon inside Omega),
one module per format (``wpl``, ``qgc``, ``geojson_file``) and ``cli``. Nothing here imports ROS.
"""
