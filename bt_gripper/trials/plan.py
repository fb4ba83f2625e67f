"""What a series of trials runs: the objects, the seeds, one :class:`TrialSpec` per trial.

Trial ``i`` of object ``o`` runs with the seed :func:`trial_seed` derives from the series seed
(``--seed``), ``o`` and ``i``: a trial's seed depends on nothing else (not on the number of
jobs, not on the other objects, not on the tree), so that two trees compared side by side
meet the same scenes, and adding objects or trials leaves the other trials' seeds unchanged.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

#: The objects of the paper's Table I, in its column order, with its class heading and its
#: successes out of 15 trials (the published numbers, shown next to ours for reference).
TABLE_I: dict[str, tuple[str, int]] = {
    "tree_seed_1": ("small", 13),
    "tree_seed_2": ("small", 13),
    "almond": ("nuts", 10),
    "peanut": ("nuts", 11),
    "soft_ball": ("soft", 15),
    "pla_ball_1": ("rigid", 15),
    "pla_ball_2": ("rigid", 14),
    "pla_ball_3": ("rigid", 15),
    "strawberry": ("large", 9),
    "golf_ball": ("large", 14),
}
TABLE_I_TRIALS = 15
#: The paper's text gives 114/150 (76%) overall, but the cells of its Table I add up to 129/150;
#: the sphere-like figure (99/105) agrees with the cells. The report shows the cells' sums.
TABLE_I_NOTE = (
    "paper (Table I): the published cells; the paper's text gives 114/150 (76%) overall, "
    "while its cells sum to 129/150 (86%). Its sphere-like figure (99/105) matches the cells."
)

#: The paper's summary subsets: "sphere-like objects, including balls and seeds" (99/105) and
#: the rest, whose width changes as they roll (the nuts and the strawberry).
SPHERE_LIKE = frozenset(
    {"tree_seed_1", "tree_seed_2", "soft_ball", "pla_ball_1", "pla_ball_2", "pla_ball_3", "golf_ball"}
)
NON_SPHERICAL = frozenset({"almond", "peanut", "strawberry"})
GROUPS = {"sphere-like": SPHERE_LIKE, "non-spherical": NON_SPHERICAL}


def shape_group(name: str) -> str:
    """``sphere-like``, ``non-spherical`` or ``other`` (an object not in Table I)."""
    for group, members in GROUPS.items():
        if name in members:
            return group
    return "other"


def trial_seed(series_seed: int, object_name: str, index: int) -> int:
    """The seed of trial ``index`` of ``object_name`` in the series seeded ``series_seed``.

    A hash rather than arithmetic on the inputs, so that neighbouring trials and objects get
    unrelated seeds; 31 bits, so that any consumer's integer seed accepts it.
    """
    digest = hashlib.blake2b(f"{series_seed}/{object_name}/{index}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") & 0x7FFF_FFFF


class PlanError(ValueError):
    """A trial series that cannot be run as asked (the message says which option and why)."""


#: a tree with one of these skills is the card insertion: it runs on the one object ``card``
#: (the seed draws its start pose and side), and the rice bin stays empty
CARD_SKILLS = frozenset({"scoop", "insert_card"})
CARD_OBJECT = "card"


def is_card_tree(loaded: Any) -> bool:
    """True for a tree of the card task (it uses a card skill)."""
    names = (getattr(getattr(n, "MANIFEST", None), "name", None) for n in loaded.iter_nodes())
    return any(name in CARD_SKILLS for name in names)


def card_objects(selection: str | None) -> list[str]:
    """The card task's objects: ``card`` (no ``--object``, ``all`` or ``card``); else PlanError."""
    if selection not in (None, "all", CARD_OBJECT):
        raise PlanError(f"--object {selection}: the card insertion has one object, '{CARD_OBJECT}'")
    return [CARD_OBJECT]


def select_objects(selection: str | None, catalogue: Mapping[str, Any] | None) -> list[str]:
    """The object names of ``--object`` (``all``, one name or ``a,b,c``), in Table I order.

    ``all`` (or no ``--object``) is every object of the config's ``objects:`` catalogue.
    Raises :class:`PlanError` naming the unknown object and the known ones.
    """
    known = list(catalogue or {})
    order = {name: i for i, name in enumerate(TABLE_I)}
    text = (selection or "all").strip()
    if text == "all":
        if not known:
            raise PlanError(
                "--object all: the config has no object catalogue ('objects:', configs/objects.yaml); "
                "name the objects with --object NAME[,NAME...]"
            )
        names = known
    else:
        names = [part.strip() for part in text.split(",") if part.strip()]
        if not names:
            raise PlanError(f"--object {selection!r}: expected 'all', a name or a comma-separated list")
        unknown = [n for n in names if known and n not in known]
        if unknown:
            raise PlanError(
                f"--object: unknown object {unknown[0]!r}; the catalogue ('objects:') has: {', '.join(known)}"
            )
        if len(set(names)) != len(names):
            raise PlanError(f"--object {selection}: an object is named twice")
    return sorted(names, key=lambda n: (order.get(n, len(order)), names.index(n)))


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs, picklable for a worker process.

    The config is re-read from ``config_paths`` and ``sets`` (as the CLI read it) with
    ``overrides`` on top: the trial's seed and object plus what CLI options added (faults).
    """

    tree: str  # the tree as the user named it (a name in trees/ or a path)
    tree_name: str  # the loaded tree's name, for tables
    object_name: str
    index: int
    seed: int
    config_paths: tuple[str, ...] = ()
    sets: tuple[str, ...] = ()
    overrides: Mapping[str, Any] = field(default_factory=dict)
    max_seconds: float | None = None
    record_root: str | None = None  # run records go to RECORD_ROOT/<tree>/<object>-<index>/
    record_mode: str = "none"  # none | failed (trials not held through the rub) | all
    wall_clock: bool = False  # tick on the wall clock (real backend, --realtime)
    sim_object: bool = True  # select the object in the simulated cell (sim.object)

    @property
    def trial_id(self) -> str:
        return f"{self.tree_name}/{self.object_name}/{self.index:03d}"

    def record_path(self) -> str | None:
        """Where this trial's run record goes (None: it keeps none)."""
        if self.record_root is None or self.record_mode == "none":
            return None
        return f"{self.record_root}/{self.tree_name}/{self.object_name}-{self.index:03d}"

    def config_overrides(self) -> dict[str, Any]:
        out = dict(self.overrides)
        out["seed"] = self.seed
        if self.sim_object:
            out["sim.object"] = self.object_name
        return out


def plan_trials(
    trees: Sequence[tuple[str, str]],
    objects: Sequence[str],
    n: int,
    series_seed: int,
    **common: Any,
) -> list[TrialSpec]:
    """Trials for each (tree as named, tree name) x object x index, tree-major, then object order.

    ``common`` goes into every :class:`TrialSpec` (config paths, sets, overrides, max_seconds...).
    """
    if n < 1:
        raise PlanError(f"--n: expected an integer >= 1, got {n}")
    return [
        TrialSpec(
            tree=tree,
            tree_name=name,
            object_name=obj,
            index=i,
            seed=trial_seed(series_seed, obj, i),
            **common,
        )
        for tree, name in trees
        for obj in objects
        for i in range(n)
    ]
