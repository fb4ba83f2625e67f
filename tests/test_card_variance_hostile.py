"""Hostile values for the card's variance and reader keys (sim.card.variance, slot_face,
slot_edge, spread.*): one located error line each, exit 2, before anything runs."""

from __future__ import annotations

from pathlib import Path

import pytest
from hostile import cli, refused

GOOD = "name: good\nroot: {wait: {seconds: 0.05}}\n"

# --set KEY=VALUE and the gist of its one error line
SET_CASES: dict[str, tuple[str, str]] = {
    "variance word": ("sim.card.variance=maybe", "sim.card.variance: expected true or false, got 'maybe'"),
    "slot edge": ("sim.card.slot_edge=side", "sim.card.slot_edge: expected one of left, right, top, bottom"),
    "slot face": ("sim.card.slot_face=y", "sim.card.slot_face: expected one of +y, -y, got 'y'"),
    "factor order": ("sim.card.spread.mu_nail_factor=[2,1]",
                     "sim.card.spread.mu_nail_factor: expected [low, high] with low <= high"),
    "factor range": ("sim.card.spread.mu_table_factor=[0.5,20]",
                     "sim.card.spread.mu_table_factor: expected factors in [0, 10]"),
    "offset negative": ("sim.card.spread.gel_offset_mm=[-1,1]",
                        "sim.card.spread.gel_offset_mm[0]: expected a number >= 0, got -1"),
    "scale error half": ("sim.card.spread.mm_per_px_error=0.5",
                         "sim.card.spread.mm_per_px_error: expected a number in [0, 0.5), got 0.5"),
    "tcp error nan": ("sim.card.spread.tcp_error_mm=.nan",
                      "sim.card.spread.tcp_error_mm: expected a number in [0, 10], got nan"),
    "repeatability inf": ("sim.card.spread.repeatability_mm=.inf",
                          "sim.card.spread.repeatability_mm: expected a number in [0, 1], got inf"),
    "yaw too wide": ("sim.card.spread.yaw_deg=30", "sim.card.spread.yaw_deg: expected a number in [0, 20]"),
    "thickness order": ("sim.card.spread.thickness_mm=[0.9,0.7]",
                        "sim.card.spread.thickness_mm: expected [low, high] with low <= high"),
    "relief a number": ("sim.card.spread.emboss_relief_mm=0.4",
                        "sim.card.spread.emboss_relief_mm: expected [low, high]"),
    "slip share one": ("sim.card.spread.push_slip=[0,1]",
                       "sim.card.spread.push_slip: expected shares in [0, 1)"),
    "release slip negative": ("sim.card.spread.release_slip_mm=-1",
                              "sim.card.spread.release_slip_mm: expected a number in [0, 5], got -1"),
    "start range short": ("sim.card.spread.start_range_mm=[10]",
                          "sim.card.spread.start_range_mm: expected a list of 2 numbers"),
    "nail error": ("sim.card.spread.nail_height_error_mm=2",
                   "sim.card.spread.nail_height_error_mm: expected a number in [0, 1], got 2"),
    "spread a number": ("sim.card.spread=5", "sim.card.spread: expected a mapping, got 5"),
    "old key": ("sim.card.spread.mu_nail=[0.2,0.4]",
                "sim.card.spread.mu_nail: unknown key (did you mean 'mu_nail_factor'?)"),
}


@pytest.fixture
def cell(tmp_path: Path) -> Path:
    (tmp_path / "good.yaml").write_text(GOOD, encoding="utf-8")
    return tmp_path


@pytest.mark.parametrize("case", list(SET_CASES), ids=list(SET_CASES))
def test_a_bad_card_variance_value_is_one_line_at_the_set(cell: Path, case: str) -> None:
    text, words = SET_CASES[case]
    refused(cli(cell, "--tree", "good.yaml", "--no-record", "--set", text), place=f"--set {text}",
            contains=words)


def test_a_bad_spread_in_a_config_file_is_located_at_its_line(cell: Path) -> None:
    (cell / "cfg.yaml").write_text("sim:\n  card:\n    spread:\n      yaw_deg: -1\n", encoding="utf-8")
    match = refused(cli(cell, "validate", "good.yaml", "--config", "cfg.yaml"), place="cfg.yaml",
                    contains="sim.card.spread.yaw_deg: expected a number in [0, 20], got -1")
    assert int(match["line"]) == 4
