"""Finger actuators on a Pololu Maestro: compact-protocol codec, calibration, driver."""
