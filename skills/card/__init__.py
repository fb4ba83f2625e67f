"""Card skills (paper, section IV-B and V-B): ``scoop``, ``detect_card_side``, ``flip``,
``explore_push``, ``rotate_card`` and ``insert_card``, one module each.

They use only the device interfaces, the card perception (:mod:`bt_gripper.perception.card`)
and the card's decision rules (:mod:`bt_gripper.control.card`), so they run on the real cell as
on the simulated one. Conventions: the GelSight finger is the left one, the nail the right one;
the gel's image x runs along the tool's x, its image y along the tool's z (toward the fingertips).
"""
