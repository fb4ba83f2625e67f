"""Configuration: layering over the defaults, include, --set, every error at once and located,
one default per key, the settings a run checks once."""

from __future__ import annotations

import json
import types
from pathlib import Path
from typing import Any, Union, get_args, get_origin

import pytest
import yaml
from _configs import loopback_hardware
from pydantic import BaseModel

from bt_gripper.cli import main
from bt_gripper.config_docs import config_schema
from bt_gripper.engine.config import load_config, settings_of
from bt_gripper.errors import InputError
from bt_gripper.settings import settings_model

ROOT = Path(__file__).resolve().parent.parent


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def errors_of(*paths: Path, sets: tuple[str, ...] = ()) -> list[str]:
    with pytest.raises(InputError) as info:
        load_config(list(paths), list(sets))
    return str(info.value).splitlines()


# -- layering --------------------------------------------------------------------------------------
def test_include_then_file_then_later_files_then_set(tmp_path: Path) -> None:
    write(tmp_path / "base.yaml",
          "rate_hz: 30\nmpc: {horizon: 10, q_c: 1.5}\nposes: {home: [-300, -400, 1, 0, 0, 0]}\n")
    main_file = write(tmp_path / "main.yaml", "include: [base.yaml]\nbackend: sim\nmpc: {horizon: 12}\n")
    extra = write(tmp_path / "extra.yaml", "poses: {home: [-301, -401, 2, 0, 0, 0]}\n")
    cfg = load_config([main_file, extra], ["mpc.q_c=2.5", "records.dir=/tmp/r"], {"seed": 7})
    assert cfg.data["rate_hz"] == 30
    mpc = cfg.data["mpc"]
    assert (mpc["horizon"], mpc["q_c"], mpc["c_desired_px"]) == (12, 2.5, 5500)
    assert cfg.data["poses"]["home"] == [-301, -401, 2, 0, 0, 0]  # lists replace, they do not merge
    assert cfg.data["records"]["dir"] == "/tmp/r" and cfg.data["seed"] == 7
    assert cfg.locate("mpc.horizon").file.endswith("main.yaml") and cfg.locate("mpc.horizon").line == 3
    assert cfg.locate("rate_hz").file.endswith("base.yaml")
    assert cfg.locate("mpc.q_c").file.startswith("--set")
    assert cfg.locate("mpc.c_desired_px").file == "configs/mpc.yaml"
    assert cfg.settings.mpc.horizon == 12 and cfg.settings.poses["home"].x_mm == -301


def _leaves(value: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(value, dict):
        return {k: v for key, item in value.items()
                for k, v in _leaves(item, f"{prefix}.{key}" if prefix else key).items()}
    return {prefix: value}


@pytest.mark.parametrize(("text", "key", "value"), [
    ("mpc:\n  horizon: 20\n", "mpc.horizon", 20),
    ("sim:\n  gripper:\n    lag_s: 0.05\n", "sim.gripper.lag_s", 0.05),
    ("limits:\n  arm:\n    max_speed_mm_s: 100\n", "limits.arm.max_speed_mm_s", 100),
])
def test_a_partial_config_changes_only_the_key_it_names(
    tmp_path: Path, text: str, key: str, value: Any
) -> None:
    default = _leaves(load_config().data)
    layered = _leaves(load_config([write(tmp_path / "mine.yaml", text)]).data)
    changed = {k for k in default.keys() | layered.keys() if default.get(k) != layered.get(k)}
    assert changed == {key} and layered[key] == value


def test_hardware_yaml_layered_over_the_defaults_is_the_real_cell(tmp_path: Path) -> None:
    cfg = load_config([loopback_hardware(tmp_path)])  # its addresses at 127.0.0.1: nothing connects
    settings = cfg.settings
    hardware = yaml.safe_load((ROOT / "configs" / "hardware.yaml").read_text(encoding="utf-8"))
    assert settings.backend == "real" and cfg.locate("backend").file.endswith("hardware_loopback.yaml")
    assert settings.real is not None and settings.real.arm.host == "127.0.0.1"
    assert settings.real.fingers.right.rotation.sign == -1 and settings.real.gripper.port == 1000
    assert cfg.data["limits"] == hardware["limits"] and cfg.locate("limits.arm.max_speed_mm_s").file.endswith(
        "hardware_loopback.yaml")
    assert settings.mpc.c_desired_px == 5500  # from the defaults it is layered over


# -- errors: all at once, located, in our words ---------------------------------------------------------
def test_errors_are_located_in_the_file_that_set_the_value(tmp_path: Path) -> None:
    lines = errors_of(write(tmp_path / "c.yaml", "backend: simm\nrate_hz: -5\nseed: x\n"))
    assert [line.split("c.yaml:", 1)[1] for line in lines] == [
        "1:10: error: backend: expected one of sim, real, emulated, got 'simm' (did you mean 'sim'?)",
        "2:10: error: rate_hz: expected a number in (0, 1000], got -5",
        "3:7: error: seed: expected an integer >= 0, got 'x'",
    ]


def test_two_typos_give_two_located_errors(tmp_path: Path) -> None:
    text = "sim:\n  gripper:\n    lag: 0.05\nlimits:\n  fingers:\n    strok_mm: [0, 30]\n"
    lines = errors_of(write(tmp_path / "c.yaml", text))
    assert [line.split("c.yaml:", 1)[1] for line in lines] == [
        "3:10: error: sim.gripper.lag: unknown key (did you mean 'lag_s'?)",
        "6:15: error: limits.fingers.strok_mm: unknown key (did you mean 'stroke_mm'?)",
    ]


def test_a_value_in_a_list_is_located_at_its_item(tmp_path: Path) -> None:
    text = "faults:\n  - {kind: camera_stall, at_s: 1}\n  - {kind: camera_stall, at_s: -2}\n"
    (line,) = errors_of(write(tmp_path / "c.yaml", text))
    assert line.split("c.yaml:", 1)[1] == "3:32: error: faults[1].at_s: expected a number >= 0, got -2"


def test_every_section_is_checked_with_its_words(tmp_path: Path) -> None:
    sets = ("mpc.horizon=banana", "tactile.contact.local_max_px=4", "sim.tactile.fps=.nan",
            "inputs.row=5", "skills.home.widht_mm=3", "limts.x=1", "objects.almond.shape=cube")
    assert [line.split(": error: ", 1)[1] for line in errors_of(sets=sets)] == [
        "mpc.horizon: expected an integer in [2, 200], got 'banana'",
        "tactile.contact.local_max_px: expected an odd integer, got 4",
        "sim.tactile.fps: expected a number in (0, 1000], got nan (not a finite number)",
        "inputs.row: unknown cap (did you mean 'rows'?)",
        "skills.home.widht_mm: unknown setting (did you mean 'width_mm'?)",
        "limts: unknown config section (did you mean 'limits'?)",
        "objects.almond.shape: expected one of sphere, ellipsoid, got 'cube'",
    ]


def test_bad_set_and_missing_files(tmp_path: Path) -> None:
    main_file = write(tmp_path / "c.yaml", "include: [nowhere.yaml]\nrate_hz: 60\n")
    with pytest.raises(InputError) as info:
        load_config([main_file, tmp_path / "absent.yaml"], ["rate_hz", "rate_hz.x=1"])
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
    cfg = load_config(None, ["trees.path=[trees, lab_trees]", "mpc.solver.polishing=true"])
    assert cfg.settings.trees.path == ["trees", "lab_trees"] and cfg.settings.mpc.solver.polishing is True
    assert errors_of(sets=("rate_hz=fast",)) == [
        "--set rate_hz=fast:1:9: error: rate_hz: expected a number in (0, 1000], got 'fast'"]


def test_yaml_tag_in_a_config_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="YAML tags are not allowed"):
        load_config([write(tmp_path / "c.yaml", "rate_hz: !!python/object:os.system 60\n")])


# -- before anything runs -------------------------------------------------------------------------------
@pytest.fixture
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.chdir(tmp_path)
    write(tmp_path / "t.yaml", "name: t\nroot: {wait: {seconds: 0.05}}\n")
    return "t.yaml"


@pytest.mark.parametrize(("argv", "says"), [
    (["--set", "sim.gripper.lag=0.05"], "sim.gripper.lag: unknown key (did you mean 'lag_s'?)"),
    (["--set", "limits.arm.max_sped_mm_s=100"], "limits.arm.max_sped_mm_s: unknown key (did you mean"),
])
def test_validate_and_run_refuse_sim_and_limits_typos_before_running(
    tree: str, capsys: pytest.CaptureFixture[str], argv: list[str], says: str
) -> None:
    assert main(["validate", tree, *argv]) == 2
    assert says in capsys.readouterr().err
    assert main(["--tree", tree, "--no-record", *argv]) == 2
    captured = capsys.readouterr()
    assert says in captured.err and "running" not in captured.out


def test_a_run_refuses_an_unknown_object_before_running(tree: str, capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    assert main(["--tree", tree, "--no-record", "--object", "bogus"]) == 2
    captured = capsys.readouterr()
    assert "--object: error: sim.object: unknown object 'bogus'" in captured.err
    assert "running" not in captured.out


def _options(*argv: str) -> Any:
    """The parsed options of ``main.py ARGV`` (a run without a command name)."""
    from bt_gripper.cli import RUN, build_parser

    named = argv[0] != "--tree"
    parser, _ = build_parser(argv[0] if named else RUN)
    return parser.parse_args(list(argv[1:] if named else argv))


def test_object_names_the_cells_object_only_for_a_run(tmp_path: Path) -> None:
    """A run's --object is sim.object; trials' and sweep's select their objects (each trial
    gets its own), so `--object all` or a list never reaches sim.object."""
    from bt_gripper.compose import config_from_args

    run = config_from_args(_options("--tree", "t.yaml", "--object", "golf_ball"), cell_object=True)
    assert run.settings.sim.object == "golf_ball" and run.locate("sim.object").file == "--object"
    default = load_config().settings.sim.object
    for argv in (("trials", "--tree", "t.yaml", "--object", "all"),
                 ("sweep", "--tree", "t.yaml", "--object", "almond,golf_ball")):
        assert config_from_args(_options(*argv)).settings.sim.object == default


def test_fault_options_add_to_the_configs_faults(tmp_path: Path) -> None:
    from bt_gripper.compose import config_from_args

    mine = write(tmp_path / "f.yaml", "faults: [{kind: camera_stall, at_s: 2}]\n")
    args = _options("--tree", "t.yaml", "--config", str(mine), "--fault", "black_frames@3+0.5")
    cfg = config_from_args(args, cell_object=True)
    assert [(f.kind, f.at_s, f.duration_s) for f in cfg.settings.faults] == [
        ("camera_stall", 2.0, None), ("black_frames", 3.0, 0.5)]
    assert cfg.data["faults"][1] == {"kind": "black_frames", "at_s": 3.0, "duration_s": 0.5}
    assert cfg.locate("faults[1].at_s").file == "--fault"
    assert load_config([mine]).settings.faults[0].kind == "camera_stall"  # files alone: theirs
    with pytest.raises(InputError, match="unknown fault kind 'bogus'") as info:
        config_from_args(_options("--tree", "t.yaml", "--fault", "bogus@1"), cell_object=True)
    assert info.value.diagnostics[0].file == "--fault"


def test_skill_settings_are_checked_against_the_limits_they_name() -> None:
    with pytest.raises(InputError) as info:
        load_config(None, ["skills.arm_accel_mm_s2=1500"])
    assert [d.message for d in info.value.diagnostics] == [
        "skills.arm_accel_mm_s2: expected at most 1200 mm/s^2 (limits.arm.max_accel_mm_s2), got 1500"]
    assert load_config(None, ["skills.arm_accel_mm_s2=1200"]).settings.skills.arm_accel_mm_s2 == 1200
    # A declared default beyond narrowed limits is the safety layer's to refuse, if a skill uses it.
    narrowed = load_config(None, ["limits.arm.max_accel_mm_s2=100"])
    assert narrowed.settings.skills.arm_accel_mm_s2 == 500


def test_the_tree_loader_reads_the_typed_settings_it_is_given() -> None:
    from bt_gripper.compose import tree_loader
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.registry import builtin_registry

    text = "name: t\nroot: {skill: open_gripper, with: {width_mm: 50}}\n"
    cfg = load_config(None, ["rate_hz=30", "limits.gripper.width_mm=[0, 40]"])
    with pytest.raises(InputError, match=r"limits\.gripper\.width_mm"):
        tree_loader(cfg.data, settings=cfg.settings).load_text(text)
    assert tree_loader(cfg.data).default_rate_hz == 30  # the settings load_config made of the data
    # A plain mapping keeps its own keys; what it leaves out, the default configuration says.
    plain = TreeLoader(builtin_registry(), {})
    assert plain.default_rate_hz == 60 and plain.load_text(text).rate_hz == 60  # no limits: none checked
    assert TreeLoader(builtin_registry(), {"rate_hz": 20}).default_rate_hz == 20


# -- one default per key ----------------------------------------------------------------------------------
def _model(tp: Any) -> type[BaseModel] | None:
    if get_origin(tp) in (Union, types.UnionType):
        tp = next((a for a in get_args(tp) if a is not type(None)), None)
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _written_twice(
    model: type[BaseModel], data: dict[str, Any], written: set[str], prefix: str = ""
) -> list[str]:
    """Keys the default configuration's files write whose model has a default too."""
    out = []
    for name, value in data.items():
        field = model.model_fields.get(name)
        key = f"{prefix}.{name}" if prefix else name
        if field is None or key not in written:
            continue
        inner = _model(field.annotation)
        if inner is not None and isinstance(value, dict):
            out += _written_twice(inner, value, written, key)
        elif not field.is_required():
            out.append(key)  # a mapping of entries (poses, objects) is data, not a default
    return out


def test_no_key_has_two_defaults() -> None:
    """Each key has its default in one place: the model (code) or the default configuration
    (configs/), never both (docs/configuration.md, "One default per key")."""
    cfg = load_config()  # its data holds every key; its marks, those a file wrote
    assert _written_twice(settings_model(), cfg.data, set(cfg.marks)) == []
    trees = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "trees").glob("*.yaml"))
    assert "5500" not in trees  # the set-point is $config.mpc.c_desired_px in the shipped trees


def test_the_trees_set_point_follows_the_config() -> None:
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.registry import builtin_registry

    config = load_config(None, ["mpc.c_desired_px=6100"]).data
    tree = TreeLoader(builtin_registry(), config).load("singulation.yaml")
    grasps = [n for n in tree.iter_nodes() if getattr(n, "MANIFEST", None) and n.MANIFEST.name == "mpc_grasp"]
    assert len(grasps) == 3 and {n._raw_params["c_desired"] for n in grasps} == {6100}


# -- the settings a run checks once --------------------------------------------------------------------
def test_a_run_checks_its_config_once_and_reads_the_depth_table_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """The singulation tree starts mpc_grasp three times (grasp, hold while lifting, hold while
    rubbing): none of them checks a config section again or reads the calibration again."""
    import bt_gripper.engine.config as config_module
    from bt_gripper import inputs, tactile_files
    from bt_gripper.control.mpc_config import MpcConfig
    from bt_gripper.perception.config import TactileConfig
    from bt_gripper.sections import Section
    from skills.grasp import MpcGrasp

    counts = {"checks": 0, "parses": 0, "npz": 0, "starts": 0}
    for owner, name, what in ((config_module, "validate_config", "checks"), (inputs, "npz_arrays", "npz"),
                              (MpcGrasp, "on_start", "starts"), (MpcConfig, "model_validate", "parses"),
                              (TactileConfig, "model_validate", "parses"), (Section, "parse", "parses")):
        original = getattr(owner, name)

        def counted(*args: Any, _original: Any = original, _what: str = what, **kwargs: Any) -> Any:
            counts[_what] += 1
            return _original(*args, **kwargs)

        monkeypatch.setattr(owner, name, counted)
    monkeypatch.setattr(tactile_files, "_READ", {})  # as in a new process
    argv = ["--tree", "singulation.yaml", "--no-record", "--set", "tactile.contact.method=depth",
            "--set", "tactile.contact.calibration=sim"]
    assert main(argv) == 0
    assert counts == {"checks": 1, "parses": 0, "npz": 1, "starts": 3}


def test_plain_mappings_are_layered_over_the_defaults_once() -> None:
    cfg = load_config()
    assert settings_of(cfg.data) is cfg.settings  # what load_config checked, not checked again
    partial = settings_of({"mpc": {"horizon": 20}})
    assert partial.mpc.horizon == 20 and partial.mpc.c_desired_px == 5500
    with pytest.raises(InputError) as info:
        settings_of({"mpc": {"horizn": 20}})
    assert str(info.value) == "<config>: error: mpc.horizn: unknown key (did you mean 'horizon'?)"


# -- the schema ------------------------------------------------------------------------------------------
def test_the_committed_config_schema_is_what_the_schema_command_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    written = tmp_path / "config.schema.json"
    assert main(["schema", "--what", "config", "--out", str(written)]) == 0
    committed = (ROOT / "docs" / "config.schema.json").read_text(encoding="utf-8")
    assert written.read_text(encoding="utf-8") == committed, (
        "docs/config.schema.json is stale: python main.py schema --what config --out docs/config.schema.json")
    assert json.loads(committed) == config_schema()


def test_the_config_schema_refuses_typos_and_knows_the_defaults() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    schema = config_schema()
    validator = jsonschema.Draft202012Validator(schema)
    for name in ("default.yaml", "hardware.yaml", "mpc.yaml", "objects.yaml", "card.yaml"):
        assert not list(validator.iter_errors(yaml.safe_load((ROOT / "configs" / name).read_text()))), name
    assert list(validator.iter_errors({"sim": {"gripper": {"lag": 0.05}}}))
    assert list(validator.iter_errors({"mpc": {"horizon": 1}}))
    mpc = schema["properties"]["mpc"]["properties"]
    assert mpc["c_desired_px"]["default"] == 5500 and mpc["horizon"]["default"] == 30
    assert "required" not in json.dumps(schema)
