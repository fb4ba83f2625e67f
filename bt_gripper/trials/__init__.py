"""Seeded trials of a tree over the objects of the paper's Table I, and their report.

- :mod:`.plan`: which trials (objects, seeds), the paper's object groups and numbers;
- :mod:`.trial`: one trial in this process and what counts as a success;
- :mod:`.executor`: many trials, in this process, on a process pool or a Dask cluster;
- :mod:`.operator`: trials on the real cell with the operator in the loop;
- :mod:`.report`: the success table, confusion matrices, failures, ``trials.jsonl``;
- :mod:`.progress`: the progress bar.

The command is ``python main.py trials`` (:mod:`bt_gripper.commands.trials`).
"""
