"""Weiss WSG 32 gripper: frame codec (protocol), TCP link, command client, gripper driver."""
