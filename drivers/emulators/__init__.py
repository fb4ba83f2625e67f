"""Wire-level emulators of the cell's devices, served on loopback for the real client libraries.

- :mod:`drivers.emulators.ur`: a UR5e controller that the unmodified ur_rtde connects to.
- :mod:`drivers.emulators.loopback`: loopback-only checks and a free-address allocator.

``python -m drivers.emulators ur [--host 127.0.0.N]`` serves one for another process.
Emulators never listen beyond 127.0.0.0/8.
"""
