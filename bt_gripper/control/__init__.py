"""Pure control algorithms (numpy, scipy, OSQP; no I/O): the tactile MPC and the rub law.

- :class:`~bt_gripper.control.tactile_mpc.TactileMpc`: the 60 Hz controller (estimate, solve,
  fallback, WSG goal), configured by :class:`~bt_gripper.control.mpc_config.MpcConfig`.
- :class:`~bt_gripper.control.mpc_solver.TactileMpcSolver`: the paper's eq. 2-5 (closed form,
  OSQP), :class:`~bt_gripper.control.condensed_mpc.CondensedMpcSolver`: the LeTac-style form.
- :func:`~bt_gripper.control.rub.rub_plan`: the rub law, :class:`~bt_gripper.control.rub.RubConfig`.
- :class:`~bt_gripper.control.contact_plant.ContactPlant`: a reference plant for tests and benches.
- :mod:`~bt_gripper.control.card`: the card skills' rules (the exploration's 8/4/2 mm steps, ...).
"""

# The modules are imported where they are used (``from bt_gripper.control.mpc_config import
# MpcConfig``), not here: checking a config must not load OSQP, SciPy's FFT or OpenCV.
