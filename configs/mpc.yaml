# The tactile MPC's set-point (included by default.yaml, so every configuration has it).
# Every other key of mpc: (the paper's Table II), tactile: (the perception's thresholds) and
# rub: (the rub law) has its one default in its model (bt_gripper/control/mpc_config.py,
# bt_gripper/perception/config.py, bt_gripper/control/rub.py), listed with units and ranges in
# docs/configuration.md and as a JSON Schema in docs/config.schema.json. To change one, name it
# here or in your own --config file (e.g. tactile: {contact: {method: depth, calibration: sim}});
# an unknown key is an error.

mpc:
  c_desired_px: 5500          # contact-area set-point, px of the 320x240 frame (Table II)
