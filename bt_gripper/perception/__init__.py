"""Pure tactile perception (numpy, OpenCV, scipy; scikit-learn for calibration; no I/O).

- :class:`~bt_gripper.perception.reference.Reference`: the averaged no-contact image.
- :class:`~bt_gripper.perception.contact.ContactDetector`: contact mask, area, centroid, ellipse
  (``method: difference``, the default, or ``method: depth`` with a calibration).
- :class:`~bt_gripper.perception.depth.DepthCalibration`: a sensor's colour-to-slope table, and
  :mod:`~bt_gripper.perception.calibration` which fits it from ball presses.
- :class:`~bt_gripper.perception.card.CardDetector`: card contact edges and digit presence;
  :class:`~bt_gripper.perception.card.SlideTracker`: how far a held card's imprint slid.
- :class:`~bt_gripper.perception.config.TactileConfig`: the ``tactile:`` configuration.
"""

# The modules are imported where they are used (``from bt_gripper.control.mpc_config import
# MpcConfig``), not here: checking a config must not load OSQP, SciPy's FFT or OpenCV.
