"""Protocol-faithful fake peers of the real cell's devices, for tests and dry runs.

- :mod:`drivers.fakes.wsg_server`: a WSG 32 speaking the binary protocol on 127.0.0.1.
- :mod:`drivers.fakes.maestro_pty`: a Pololu Maestro on a pseudo-terminal pair.
- :mod:`drivers.fakes.ur_rtde_standin`: Python stand-ins of ur_rtde's two interfaces.
- :mod:`drivers.fakes.recorded_camera`: recorded GelSight frames as a video file / folder.

Fakes listen on loopback only; nothing here ever opens a connection to the cell's network.
"""
