"""bt-gripper engine: YAML behaviour trees on py_trees, run on a clock."""
