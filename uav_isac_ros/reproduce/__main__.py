"""``python -m uav_isac_ros.reproduce``."""
import sys

from .run import main

sys.exit(main())
