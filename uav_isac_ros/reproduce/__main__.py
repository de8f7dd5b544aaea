"""``python -m uav_isac_ros.reproduce``."""
import sys

from uav_isac_ros.reproduce.run import main

sys.exit(main())
