"""The behaviour-tree engine: the tree language, the node spec, the runner and its records.

It loads YAML trees into py_trees behaviours, ticks them on a clock and records what happened.
It knows nothing of grippers: no module here imports ``skills``, ``drivers`` or the domain
packages of ``bt_gripper`` (trials, commands, classify, control, perception).
"""
