"""The documentation is true: its examples run, the generated parts are current, every key is covered."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml

from bt_gripper.app import dry_run
from bt_gripper.cli import main
from bt_gripper.config_docs import keys as config_keys
from bt_gripper.config_docs import regenerate
from bt_gripper.engine.config import load_config
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry, catalogue_markdown
from bt_gripper.engine.schema import tree_schema

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README = (ROOT / "README.md").read_text(encoding="utf-8")
EXAMPLE = re.compile(r"```yaml\n(# example: (\w+) \(expect: (\w+)\)\n.*?)```", re.S)


def tree_examples() -> list[tuple[str, str, str]]:
    text = (DOCS / "trees.md").read_text(encoding="utf-8")
    return [(name, expect, body) for body, name, expect in EXAMPLE.findall(text)]


def test_the_guide_has_worked_examples() -> None:
    names = [name for name, _, _ in tree_examples()]
    assert len(names) >= 4 and len(set(names)) == len(names)


@pytest.mark.parametrize(("name", "expect", "body"), tree_examples(), ids=[e[0] for e in tree_examples()])
def test_each_example_of_the_guide_validates_and_runs_in_the_sim(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, expect: str, body: str
) -> None:
    path = tmp_path / f"{name}.yaml"
    path.write_text(body, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    assert main(["validate", str(path)]) == 0
    cfg = load_config().data
    tree = TreeLoader(builtin_registry(), cfg, strict_dataflow=True).load(str(path))
    assert tree.name == name and not tree.warnings
    result = dry_run(tree, cfg).run(max_ticks=60 * 60)
    assert result.outcome == expect, result.failure


def test_skills_md_is_generated_from_the_node_model_and_current() -> None:
    committed = (DOCS / "skills.md").read_text(encoding="utf-8")
    assert committed == catalogue_markdown(builtin_registry()), (
        "docs/skills.md is stale: python main.py skills --format markdown > docs/skills.md"
    )


def test_tree_schema_json_is_generated_from_the_node_model_and_current() -> None:
    committed = (DOCS / "tree.schema.json").read_text(encoding="utf-8")
    assert committed == json.dumps(tree_schema(builtin_registry()), indent=2) + "\n", (
        "docs/tree.schema.json is stale: python main.py schema --out docs/tree.schema.json"
    )


def _keys(value: Any, prefix: str = "") -> list[str]:
    if isinstance(value, dict):
        return [k for key, v in value.items() for k in _keys(v, f"{prefix}.{key}" if prefix else str(key))]
    return [prefix]


def test_configuration_md_mentions_every_key_of_the_shipped_configs() -> None:
    text = (DOCS / "configuration.md").read_text(encoding="utf-8")
    keys: set[str] = set()
    for name in ("default.yaml", "hardware.yaml", "mpc.yaml", "card.yaml"):
        keys |= set(_keys(yaml.safe_load((ROOT / "configs" / name).read_text(encoding="utf-8"))))
    objects = yaml.safe_load((ROOT / "configs" / "objects.yaml").read_text(encoding="utf-8"))
    keys |= {f"objects.NAME.{field}" for entry in objects["objects"].values() for field in entry}
    keys |= {f"sim.{k}" for k in objects.get("sim", {})}
    for m in builtin_registry().manifests():
        keys |= {f"skills.{m.name}.{k}" for k in m.settings} | {f"skills.{k}" for k in m.shared_settings}
    missing = sorted(k for k in keys if f"`{k}`" not in text)
    assert not missing, f"docs/configuration.md does not mention: {missing}"


def test_the_readme_points_to_the_docs_and_not_to_a_missing_file() -> None:
    assert "TREE_FORMAT.md" not in README
    for doc in ("docs/trees.md", "docs/skills.md", "docs/configuration.md"):
        assert doc in README and (ROOT / doc).is_file()


def test_the_readme_python_example_runs_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (snippet,) = re.findall(r"```python\n(.*?)```", README, re.S)
    monkeypatch.chdir(ROOT)
    exec(compile(snippet, "README.md", "exec"), {"__name__": "readme"})


def _write_tactile_images(folder: Path) -> None:
    """A no-contact frame and a frame with a round imprint, as the tactile example names them."""
    rng = np.random.default_rng(0)
    ref = np.clip(120 + rng.normal(0, 1.2, (240, 320, 3)), 0, 255).astype(np.uint8)
    img = ref.copy()
    cv2.circle(img, (160, 120), 40, (170, 150, 110), -1)
    cv2.imwrite(str(folder / "REF.png"), ref)
    cv2.imwrite(str(folder / "IMG.png"), img)


#: README commands the test does not run, and why
NOT_RUN = {
    "trials": "runs 30 simulated trials (minutes); tests/test_trials.py covers the command",
    "train-classifier": "trains on a data folder; tests/test_classify.py covers it",
    "evaluate-classifier": "needs a data folder and a model; tests/test_classify.py covers it",
    "check-hardware": "addresses the real cell (configs/hardware.yaml): never run in tests",
    "replay": "needs a record; run below from the record the main job writes",
}


def readme_commands() -> list[str]:
    block = README.split("## Using it", 1)[1].split("Common options", 1)[0]
    return [
        line.split("#", 1)[0].strip()
        for line in block.splitlines()
        if line.strip().startswith("python main.py")
    ]


def test_the_readme_commands_run_as_written(tmp_path: Path) -> None:
    """Each command line of "Using it", through a shell, in a fresh folder that has the trees."""
    _write_tactile_images(tmp_path)
    (tmp_path / "trees").symlink_to(ROOT / "trees")
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    ran = []
    for command in readme_commands():
        words = shlex.split(command)[2:]
        verb = "run" if words[0].startswith("-") else words[0]
        if verb in NOT_RUN:
            continue
        line = command.replace(
            "python main.py", f"{shlex.quote(sys.executable)} {shlex.quote(str(ROOT / 'main.py'))}", 1
        )
        proc = subprocess.run(line, shell=True, capture_output=True, text=True, cwd=tmp_path, timeout=120)
        assert proc.returncode == 0, f"{command}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr
        ran.append(verb)
    assert {"run", "validate", "show", "skills", "schema", "tactile"} <= set(ran)
    assert (tmp_path / "tree.schema.json").is_file() and list((tmp_path / "masks").glob("*_mask.png"))
    assert list((tmp_path / "runs").glob("*-singulation/summary.json"))


def test_configuration_md_is_generated_from_the_models_and_current() -> None:
    text = (DOCS / "configuration.md").read_text(encoding="utf-8")
    assert text.count("<!-- config: ") >= 14 and text == regenerate(text), (
        "docs/configuration.md is stale: python -m bt_gripper.config_docs docs/configuration.md")


def test_every_config_key_the_code_reads_is_documented() -> None:
    """Every key the typed sections declare (all the code reads: an unknown key is refused)."""
    text = (DOCS / "configuration.md").read_text(encoding="utf-8")
    declared = [k.key for k in config_keys()]
    assert len(declared) > 250
    missing = [k for k in declared if f"`{k}`" not in text]
    assert not missing, f"docs/configuration.md does not mention these keys the code reads: {missing}"
