"""UR5e through ur_rtde: unit conversions, configuration, the Arm driver."""
