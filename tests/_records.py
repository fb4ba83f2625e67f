"""Run records the plot, replay and hostile-record tests read: one of each kind, made once."""

from __future__ import annotations

from pathlib import Path

from bt_gripper.cli import main

SEEDS = {"singulation": 3, "card": 1}
TRIAL_OBJECT = "golf_ball"


def make_records(root: Path) -> dict[str, Path]:
    """A singulation run, a card insertion run (full records: ticks.csv, tactile/) and the record
    of one singulation trial (``trials --record all``: events, summary, tree, config only)."""
    out = {"singulation": root / "singulation", "card": root / "card"}
    assert main(["--tree", "singulation", "--record", str(out["singulation"]), "--seed", "3"]) == 0
    assert main(["--tree", "card_insertion", "--record", str(out["card"]), "--seed", "1"]) == 0
    series = root / "trials"
    assert main(["trials", "--tree", "singulation", "--n", "1", "--object", TRIAL_OBJECT, "--record", "all",
                 "--jobs", "1", "--seed", "5", "--out", str(series)]) == 0
    out["series"] = series
    out["trial"] = series / "records" / "singulation" / f"{TRIAL_OBJECT}-000"
    return out
