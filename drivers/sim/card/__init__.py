"""The credit card of the paper's second task (section IV-B, V-B) in the simulated cell.

:mod:`~drivers.sim.card.physics` holds the scoop's free-body model (eqs. 7 to 10),
:mod:`~drivers.sim.card.model` the card itself, :mod:`~drivers.sim.card.config` its parameters
(``sim.card``, documented in ``configs/card.yaml``). The world adds the card as a fixture when
``sim.card.present`` is true.
"""

from typing import Any

from drivers.sim.card.config import CardSimConfig

__all__ = ["Card", "CardSimConfig", "ScoopForces", "scoop_coefficients", "scoop_forces"]


def __getattr__(name: str) -> Any:
    # The card's physics are imported when a card is built, not when its section is checked.
    if name == "Card":
        from drivers.sim.card.model import Card

        return Card
    if name in ("ScoopForces", "scoop_coefficients", "scoop_forces"):
        from drivers.sim.card import physics

        return getattr(physics, name)
    raise AttributeError(name)
