"""ahbm_ros: a live active human body model of a car occupant (Östh 2014) for ROS 2."""

__version__ = '0.1.0'
