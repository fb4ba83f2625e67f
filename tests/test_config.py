"""Configuration: layering, include, --set, located errors."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from bt_gripper.engine import config
from bt_gripper.engine.config import load_config, register_section_check
from bt_gripper.errors import InputError


@pytest.fixture(autouse=True)
def engine_sections_only() -> Iterator[None]:
    """The engine's own checks and sections, whatever other tests registered before."""
    saved = list(config._SECTION_CHECKS), set(config._SECTIONS)
    config._SECTION_CHECKS.clear()
    config._SECTIONS.clear()
    config._SECTIONS.update(config.ENGINE_SECTIONS)
    yield
    config._SECTION_CHECKS[:] = saved[0]
    config._SECTIONS.clear()
    config._SECTIONS.update(saved[1])


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_include_then_file_then_later_files_then_set(tmp_path: Path) -> None:
    write(
        tmp_path / "base.yaml", "rate_hz: 30\nctl: {horizon: 10, q: 1.0}\nposes: {home: [0, 0, 1, 0, 0, 0]}\n"
    )
    main = write(tmp_path / "main.yaml", "include: [base.yaml]\nbackend: sim\nctl: {horizon: 12}\n")
    extra = write(tmp_path / "extra.yaml", "poses: {home: [1, 1, 1, 0, 0, 0]}\n")
    cfg = load_config([main, extra], ["ctl.q=2.5", "records.dir=/tmp/r"], {"seed": 7})
    assert cfg.data["rate_hz"] == 30
    assert cfg.data["ctl"] == {"horizon": 12, "q": 2.5}
    assert cfg.data["poses"]["home"] == [1, 1, 1, 0, 0, 0]  # lists replace, they do not merge
    assert cfg.data["records"]["dir"] == "/tmp/r" and cfg.data["seed"] == 7
    assert cfg.locate("ctl.horizon").file.endswith("main.yaml") and cfg.locate("ctl.horizon").line == 3
    assert cfg.locate("rate_hz").file.endswith("base.yaml")
    assert cfg.locate("ctl.q").file.startswith("--set")


def test_errors_are_located_in_the_file_that_set_the_value(tmp_path: Path) -> None:
    main = write(tmp_path / "c.yaml", "backend: simm\nrate_hz: -5\nseed: x\n")
    with pytest.raises(InputError) as info:
        load_config([main])
    text = str(info.value).splitlines()
    assert text[0].endswith(
        "c.yaml:1:10: error: backend: expected one of sim, real, got 'simm' (did you mean 'sim'?)"
    )
    assert text[1].endswith("c.yaml:2:10: error: rate_hz: expected a number in (0, 1000], got -5")
    assert text[2].endswith("c.yaml:3:7: error: seed: expected an integer >= 0, got 'x'")


def test_bad_set_and_missing_files(tmp_path: Path) -> None:
    main = write(tmp_path / "c.yaml", "include: [nowhere.yaml]\nrate_hz: 60\n")
    with pytest.raises(InputError) as info:
        load_config([main, tmp_path / "absent.yaml"], ["rate_hz", "rate_hz.x=1"])
    messages = [d.message for d in info.value.diagnostics]
    assert any("include: file not found: nowhere.yaml" in m for m in messages)
    assert any("config file not found" in m for m in messages)
    assert any("--set: expected KEY=VALUE" in m for m in messages)
    assert any("'rate_hz' is not a mapping" in m for m in messages)


def test_include_cycle(tmp_path: Path) -> None:
    a = write(tmp_path / "a.yaml", "include: [b.yaml]\n")
    write(tmp_path / "b.yaml", "include: [a.yaml]\n")
    with pytest.raises(InputError, match=r"include cycle: a\.yaml -> b\.yaml -> a\.yaml"):
        load_config([a])


def test_set_value_is_yaml_and_bad_values_are_located(tmp_path: Path) -> None:
    main = write(tmp_path / "c.yaml", "rate_hz: 60\n")
    cfg = load_config([main], ["limits.speeds=[1, 2]", "flag=true"])
    assert cfg.data["limits"]["speeds"] == [1, 2] and cfg.data["flag"] is True
    with pytest.raises(InputError) as info:
        load_config([main], ["rate_hz=fast"])
    assert (
        str(info.value)
        == "--set rate_hz=fast:1:9: error: rate_hz: expected a number in (0, 1000], got 'fast'"
    )


def test_section_checks_of_other_layers_report_through_the_same_format(tmp_path: Path) -> None:
    main = write(tmp_path / "c.yaml", "widget:\n  size_mm: -1\n")

    def check(data: dict) -> list[tuple[str, str]]:
        size = (data.get("widget") or {}).get("size_mm")
        return (
            [("widget.size_mm", f"expected a number > 0, got {size}")]
            if size is not None and size <= 0
            else []
        )

    register_section_check(check, ("widget",))
    with pytest.raises(InputError) as info:
        load_config([main])
    assert str(info.value).endswith("c.yaml:2:12: error: widget.size_mm: expected a number > 0, got -1")


def test_an_unknown_top_level_key_is_an_error_with_a_did_you_mean(tmp_path: Path) -> None:
    register_section_check(lambda data: [], ("limits", "poses"))
    main = write(tmp_path / "c.yaml", "rate_hz: 60\nlimit: {arm: {}}\nposes: {}\n")
    with pytest.raises(InputError) as info:
        load_config([main])
    message = "c.yaml:2:8: error: limit: unknown config section (did you mean 'limits'?)"
    assert str(info.value).endswith(message)


def test_yaml_tag_in_a_config_is_refused(tmp_path: Path) -> None:
    main = write(tmp_path / "c.yaml", "rate_hz: !!python/object:os.system 60\n")
    with pytest.raises(InputError, match="YAML tags are not allowed"):
        load_config([main])
