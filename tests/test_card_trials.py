"""The trials command on the card insertion: one object, phases and pushes per axis, the
comparison with the tree that skips the exploration, and each failure's reason."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from bt_gripper.cli import main
from bt_gripper.trials import report
from bt_gripper.trials.trial import TrialResult


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_card_trials_report_success_phases_steps_and_the_comparison(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rep"
    args = ["trials", "--tree", "card_insertion.yaml", "--compare", "card_insertion_no_explore.yaml"]
    assert main([*args, "--n", "2", "--jobs", "1", "--seed", "0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "2/4 trials inserted the card" in printed
    names = {p.name for p in out.iterdir()}
    assert {"report.md", "table.md", "card.md", "failures.md", "trials.jsonl", "summary.json"} <= names
    assert not any(n.startswith("confusion-") for n in names)  # nothing is classified in this task
    rows = {(r["tree"], r["name"]): r for r in _csv(out / "table.csv")}
    mine = rows[("card_insertion", "card")]
    assert (mine["successes"], mine["trials"]) == ("2", "2")
    assert rows[("card_insertion_no_explore", "card")]["successes"] == "0"
    table = (out / "table.md").read_text()
    assert "p (Fisher)" in table and "paper (V-B)" in table and "10/10 (100.0%)" in table
    lines = (out / "trials.jsonl").read_text().splitlines()
    trials = [TrialResult.from_json(json.loads(line)) for line in lines]
    explored = [t for t in trials if t.tree == "card_insertion"]
    assert all(set(t.explore_steps or {}) == {"x", "y"} and t.explore_steps["x"] >= 1 for t in explored)
    assert all(not t.explore_steps for t in trials if t.tree == "card_insertion_no_explore")
    for t in trials:
        assert t.phases_s is not None and {"pick_up", "detect_card_side", "grasp_pose"} <= set(t.phases_s)
        assert t.card_side in ("digits", "back")
    details = (out / "card.md").read_text()
    assert "| exploration axis | pushes" in details and "| x |" in details and "| pick_up |" in details
    failures = (out / "failures.md").read_text()
    assert failures.count("card_insertion_no_explore/card/") == 2
    assert "jammed on the slot's edge" in failures or "fell over" in failures
    text = (out / "report.md").read_text()
    assert "Success: the card went into the reader" in text and "## Phases and exploration steps" in text


def test_the_paper_column_of_the_card_is_its_ten_consecutive_successes() -> None:
    rows = [TrialResult("t", "card", i, i, "success", True) for i in range(3)]
    table = report.table_markdown(rows, ["t"], ["card"])
    assert "| card |  | other | 3/3 (100.0%) | 10/10 (100.0%) |" in table
    assert report.PAPER_OTHER_NOTE in table


def test_card_objects_are_refused_for_a_card_tree(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["trials", "--tree", "card_insertion.yaml", "--object", "golf_ball", "--no-record"]) == 2
    assert "the card insertion has one object, 'card'" in capsys.readouterr().err
