"""Where the classifier commands get labelled frames: data folders and the simulated cell.

Shared by ``train-classifier``, ``evaluate-classifier`` and ``render-dataset``. A source yields
``(label, frame, reference)`` triples and appends a name for each frame (its file, or object and
seed) to a list the caller keeps, so that errors and reports can say which frame they mean.

The simulated cell gives two kinds of frames, both labelled by the object the cell was set up
with (the only place the true object is used):

- **grasp frames** (``--seeds``, ``--frames-per-grasp``): for each object of the catalogue (``objects:``)
  and each seed of the range, ``grasp_images`` in ``drivers.sim.objects`` holds the object at a
  seeded random roll, twist and offset and renders ``count`` frames with their no-contact
  references. The squeeze is set as a trial sets it: by default (``--area perception``) until
  the contact area that the *perception* measures (``ContactDetector`` with the config's
  ``tactile.contact``, the quantity the MPC regulates to ``mpc.c_desired_px``) reaches the
  setpoint times a factor drawn per grasp, log-uniformly from ``--area-range`` (default 0.35
  to 1.8: at the classify step of held singulation trials the measured area spans about 0.3 to
  1.8 times the setpoint, as a rolling nut or strawberry, a soft ball or grains pull it off
  while the MPC follows); ``--area true`` uses the true contact area instead. In a
  ``grain_share`` of the grasps 1 to 3 residual rice grains stay between gel and object. Grains
  and area factor are drawn per object and seed, so independent of order and range. Cheap
  (about 40 ms a frame), so they cover many poses.
- **trial frames** (``--n``, ``--seed``, ``--tree``): the frame the ``classify`` skill
  reads in a real run of the singulation tree in the simulated cell: buried, grasped by the MPC,
  lifted, rubbed, with the grains the rub left, the roll and offset the strokes gave and the
  servos' turn for small objects. Trial ``i`` of object ``o`` uses the seed
  ``trial_seed(S, o, i)`` of the ``trials`` command (``bt_gripper.trials.plan``) with series seed
  ``S = --seed``, so ``main.py trials --seed S`` replays the same scenes. The tree runs
  with ``classify`` replaced by a stand-in with the same manifest that takes the frame and the
  blackboard's ``tactile.reference`` and ends the run (nothing after classify matters, and no
  model is needed to collect data for one). Trials in which the object is not held up to
  classify give no frame; they are counted and listed. About 1.3 s of CPU a trial.

Both kinds are rendered by ``--jobs`` worker processes (results in a fixed order whatever the
number of jobs, so the same command gives the same frames); grasp frames first, then trial
frames, each object by object in catalogue order.

This module is the classifier commands' single entry point; the code lives in one module per
concern: :mod:`._sim_request` (options, their parsing, the per-grasp draws),
:mod:`._sim_frames` (rendering the frames) and :mod:`._folder_data` (data folders).
"""

from __future__ import annotations

from ._folder_data import folder_triples, print_missing
from ._sim_frames import (
    AreaMeasure,
    GraspImages,
    SimFrame,
    grasp_images_function,
    perception_area,
    sim_frames,
    sim_triples,
)
from ._sim_request import (
    AREAS,
    DEFAULT_AREA_RANGE,
    DEFAULT_COUNT,
    DEFAULT_GRAIN_SHARE,
    DEFAULT_TRAIN_SEEDS,
    DEFAULT_TRAIN_TRIAL_SEED,
    DEFAULT_TRAIN_TRIALS,
    DEFAULT_TREE,
    GRAINS_WHEN_PRESENT,
    SOURCES,
    TRIAL_MAX_SECONDS,
    SimDataError,
    SimRequest,
    add_sim_arguments,
    area_factor_for,
    catalogue,
    grains_for,
    parse_area_range,
    parse_seeds,
    sim_request,
)

__all__ = [
    "AREAS", "DEFAULT_AREA_RANGE", "DEFAULT_COUNT", "DEFAULT_GRAIN_SHARE",
    "DEFAULT_TRAIN_SEEDS", "DEFAULT_TRAIN_TRIALS", "DEFAULT_TRAIN_TRIAL_SEED", "DEFAULT_TREE",
    "GRAINS_WHEN_PRESENT", "SOURCES", "TRIAL_MAX_SECONDS", "AreaMeasure", "GraspImages", "SimDataError",
    "SimFrame", "SimRequest", "add_sim_arguments", "area_factor_for", "catalogue", "folder_triples",
    "grains_for", "grasp_images_function", "parse_area_range", "parse_seeds", "perception_area",
    "print_missing", "sim_frames", "sim_request", "sim_triples",
]
