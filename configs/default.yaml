# The simulated cell: used when no --config is given, so a fresh clone runs with no hardware.
# Files named under `include:` are merged first (paths relative to this file); keys here win.
include: [mpc.yaml]

backend: sim            # sim | real
rate_hz: 60             # default tick rate of trees that do not set rate_hz
seed: 0                 # seeds the simulated cell (noise, object placement, faults)

records:
  dir: runs             # run records go to runs/<UTC stamp>-<tree>/ unless --record/--no-record

trees:
  path: [trees]         # search path for tree files named without a path (relative to the repo)

# Fault injection (simulated cell): a list of {kind, at_s} or {kind, probability}; --fault adds to it.
faults: []

# ---- device layer: limits, poses, simulated cell (owned by the device layer) ----
