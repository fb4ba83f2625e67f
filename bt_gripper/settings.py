"""The typed configuration: every section of a config as one checked object.

:class:`Settings` is the whole configuration: the device layer's sections
(:class:`RobotSettings`: backend, seed, limits, poses, faults, sim, objects, media, real), the
run's own (rate_hz, records, trees, inputs), the controllers' and the perception's (mpc, rub,
tactile) and the skills' settings (``skills:``, made from what the registered skills declare).
Each section is declared in the layer that owns it; this module, above them all, only puts
them together, adds the checks across them, and the one check that reads a file (the depth
calibration), so that everything is refused before anything runs. The engine, which knows no
section, checks a configuration against :func:`settings_model` (``bt_gripper.engine.config.
SETTINGS`` names this module).

Imported when a configuration is checked, not when the command line starts (pydantic).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
from typing import Annotated, Any, ClassVar, Self

from pydantic import AfterValidator, Field, WithJsonSchema, create_model, model_validator

from bt_gripper import inputs
from bt_gripper.control.mpc_config import MpcConfig
from bt_gripper.control.rub import RubConfig
from bt_gripper.perception.config import TactileConfig
from bt_gripper.sections import Integer, Later, Number, Section, Text, Words, refuse
from drivers.factory import Backend
from drivers.safety import PoseList, SafetyLimits
from drivers.sim.config import SimSection, sim_problems
from drivers.sim.faults import FaultSpec
from drivers.sim.objects.catalogue import MediaSpec, ObjectSpec

from .engine.registry import Registry, builtin_registry
from .engine.spec import Field as NodeField
from .engine.spec import check_field, check_limit


def _real_settings() -> type[Section]:
    from drivers.real import RealSettings  # the four drivers' sections: only when a config has them

    return RealSettings


class RobotSettings(Section):
    """The sections of the configuration the device layer reads (each declared by the part of
    it that reads it), with what the backend in use refuses across them."""

    UNKNOWN = "unknown config section"

    backend: Backend = Field(description="`sim` (the simulated cell), `real` (the devices under "
                             "`real:`) or `emulated` (the real drivers against emulators of those "
                             "devices on loopback, driven by the simulated cell)")
    seed: Integer = Field(ge=0, description="seeds everything random in the simulated cell: "
                          "sensor noise, object placement, random faults")
    limits: SafetyLimits = Field(description="every device command is checked against these "
                                 "before any driver sees it; a command outside them is refused, "
                                 "never clamped")
    poses: dict[str, PoseList] = Field(description="named poses [x_mm, y_mm, z_mm, rx_deg, ry_deg, "
                                       "rz_deg]: UR base frame, TCP at the fingertips' centre, "
                                       "orientation a rotation vector in degrees")
    faults: list[FaultSpec] = Field(description="faults to inject in the simulated cell; "
                                    "`--fault KIND@SECONDS` or `KIND~PROBABILITY_PER_S` adds to it")
    sim: SimSection = Field(description="the simulated cell (`backend: sim`)")
    objects: dict[str, ObjectSpec] = Field(description="the object catalogue of the singulation "
                                           "task (configs/objects.yaml), by name")
    media: MediaSpec = Field(description="the rice in the bin")
    real: Annotated[Any, Later(_real_settings), WithJsonSchema({"type": "object"})] = Field(
        None, description="the real devices (`backend: real`; configs/hardware.yaml)")

    @model_validator(mode="after")
    def _across_sections(self) -> Self:
        found = self.limits.pose_problems(self.poses)
        if self.backend in ("sim", "emulated"):  # the emulated cell runs the simulated world too
            found += sim_problems(self)
        if self.backend in ("real", "emulated") and self.real is None:
            found.append(("real", f"backend: {self.backend} needs the real: section (see "
                                  f"configs/{'hardware' if self.backend == 'real' else 'emulated'}.yaml)"))
        refuse(found)
        return self


class RecordsSettings(Section):
    """Where run records go."""

    dir: Text = Field(description="run records go to `runs/<UTC stamp>-<tree>/` here, unless "
                      "`--record DIR` or `--no-record`")


class TreesSettings(Section):
    """Where tree files named without a path are found."""

    path: list[Text] = Field(min_length=1, description="folders searched for a tree named "
                             "without a path, relative to the repository")


def _attribute_docs(cls: type) -> dict[str, str]:
    """The docstrings written under the fields of a dataclass (``x: int = 1`` then ``\"\"\"...\"\"\"``)."""
    body = ast.parse(inspect.getsource(cls)).body[0]
    out: dict[str, str] = {}
    statements = getattr(body, "body", [])
    for field, doc in itertools.pairwise(statements):
        if (isinstance(field, ast.AnnAssign) and isinstance(field.target, ast.Name)
                and isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant)):
            out[field.target.id] = " ".join(str(doc.value.value).split()).replace("``", "`").rstrip(".")
    return out


def _caps_section() -> type[Section]:
    """The ``inputs:`` section, made from :class:`bt_gripper.inputs.Caps` (its one declaration)."""
    docs = _attribute_docs(inputs.Caps)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(inputs.Caps):
        kind = Integer if f.type in (int, "int") else Number
        fields[f.name] = (kind, Field(f.default, gt=0, description=docs.get(f.name, "")))
    model = create_model("InputsSettings", __base__=Section, **fields)
    model.WHAT, model.UNKNOWN = "a mapping of caps", "unknown cap"
    model.__doc__ = ("Bounds of every file and count the commands read, checked before parsing or "
                     "decoding; raise one with `--set inputs.KEY=N`.")
    return model


InputsSettings = _caps_section()


class Settings(RobotSettings):
    """The whole configuration, checked (see the module docstring)."""

    rate_hz: Number = Field(gt=0, le=1000, description="tick rate of trees that do not set their "
                            "own `rate_hz`")
    records: RecordsSettings = Field(description="where run records go")
    trees: TreesSettings = Field(description="where trees are found")
    inputs: InputsSettings = Field(default_factory=dict,  # type: ignore[valid-type]
                                   description=InputsSettings.__doc__)
    mpc: MpcConfig = Field(description="the tactile MPC (the paper's eq. 1-5, Table II)")
    tactile: TactileConfig = Field(default_factory=dict, description="tactile perception "
                                   "of GelSight Mini frames, 320x240 px")
    rub: RubConfig = Field(default_factory=dict, description="the rub law L = kp * p_stable + b")
    skills: Any = Field(None, description="the skills' settings: `skills.NAME.SETTING` for one "
                        "skill, `skills.SETTING` for a setting several skills share")

    @model_validator(mode="after")
    def _across_the_application(self) -> Self:
        refuse([*self._calibration_problems(), *self._skill_limit_problems()])
        return self

    def _calibration_problems(self) -> list[tuple[str, str]]:
        # The shipped tables belong to one sensor each: the real Mini's (`default`) reads the
        # simulated sensor's frames wrong (depth about 0.6 of the truth, contact centres 20-40 px
        # off), and the other way round.
        contact, key = self.tactile.contact, "tactile.contact.calibration"
        if contact.method == "depth" and self.backend == "sim" and contact.calibration == "default":
            return [(key, "'default' is the real GelSight Mini's table; the simulated cell's sensor "
                          "shades slopes with its own lights: use calibration: sim")]
        if contact.method == "depth" and self.backend == "real" and contact.calibration == "sim":
            return [(key, "'sim' is the simulated sensor's table; the real cell needs its sensor's "
                          "own (calibrate-tactile, docs/tactile.md) or 'default', the shipped Mini "
                          "table")]
        return []

    def _skill_limit_problems(self) -> list[tuple[str, str]]:
        """The skills' settings beyond the safety limits their declarations name (``Field.limit``:
        ``skills.arm_accel_mm_s2`` within ``limits.arm.max_accel_mm_s2``), as tree values are.
        Only values a config chose: a declared default beyond narrowed limits is the safety
        layer's to refuse when a skill commands it (as a tree parameter's default the tree never
        uses is not refused either)."""
        found = []
        for path, declared in getattr(type(self.skills), "DECLARED", {}).items():
            value: Any = self.skills
            for part in path:
                value = getattr(value, part)
            why = None if value == declared.default else check_limit(declared, value, self.limits)
            if why:
                found.append(("skills." + ".".join(path), why))
        return found


# -- the skills' settings, from their declarations ------------------------------------------------
class SkillSettings(Section):
    """Settings the skills declare (``Manifest.settings`` and ``shared_settings``)."""

    UNKNOWN = "unknown setting"
    #: the declaration of each setting, by its path below ``skills:``
    DECLARED: ClassVar[dict[tuple[str, ...], NodeField]] = {}


_JSON_TYPES = {"number": "number", "integer": "integer", "boolean": "boolean", "string": "string",
               "list": "array"}


def _setting(declared: NodeField) -> tuple[Any, Any]:
    """A skill's declared setting as a field: checked by the node model's one value check."""

    def check(value: Any) -> Any:
        why = check_field(declared, value)
        if why:
            raise ValueError(why)
        return value

    schema: dict[str, Any] = {"description": declared.description}
    if declared.type in _JSON_TYPES:
        schema["type"] = _JSON_TYPES[declared.type]
    for name, key in (("minimum", "minimum"), ("maximum", "maximum"),
                      ("exclusive_minimum", "exclusiveMinimum"), ("exclusive_maximum", "exclusiveMaximum")):
        if getattr(declared, name) is not None:
            schema[key] = getattr(declared, name)
    if declared.choices is not None:
        schema["enum"] = list(declared.choices)
    unit = f" ({declared.unit})" if declared.unit else ""
    default = ... if declared.required else declared.default
    kind = {"number": "a number", "integer": "an integer", "boolean": "true or false", "string": "a string",
            "list": "a list", "pose": "a pose", "key": "a blackboard key"}.get(declared.type, "any value")
    words = Words(" ".join(w for w in (kind, declared.allowed()) if w))
    return (Annotated[Any, AfterValidator(check), WithJsonSchema(schema), words],
            Field(default, description=declared.description + unit))


def skills_section(registry: Registry) -> type[SkillSettings]:
    """The ``skills:`` section of the registered skills: one mapping per skill that declares
    settings, and the shared settings directly under ``skills:``."""
    fields: dict[str, Any] = {}
    declared: dict[tuple[str, ...], NodeField] = {}
    for m in registry.manifests():
        for name, setting in m.shared_settings.items():
            fields[name] = _setting(setting)
            declared[(name,)] = setting
    for m in registry.manifests():
        if m.settings:
            own = create_model(f"{m.name}_settings", __base__=SkillSettings,
                               **{name: _setting(p) for name, p in m.settings.items()})
            own.__doc__ = f"The settings of the skill {m.name}."
            fields[m.name] = (own, Field(default_factory=dict, description=f"settings of {m.name}"))
            declared.update({(m.name, name): p for name, p in m.settings.items()})
    model = create_model("Skills", __base__=SkillSettings, **fields)
    model.DECLARED = declared
    return model


_MODELS: dict[tuple[int, ...], type[Settings]] = {}
_MORE: dict[str, type[Section]] = {}


def register_section(name: str, section: type[Section]) -> None:
    """Adds the top-level section ``name`` (code outside this repository: lab skills' own cell
    settings, a test's double) to the configuration, checked with the rest; absent, it is None."""
    if name in Settings.model_fields:
        raise ValueError(f"config section '{name}' exists already")
    _MORE[name] = section


def settings_model(registry: Registry | None = None) -> type[Settings]:
    """:class:`Settings` with the ``skills:`` section of ``registry`` (the installed skills) and
    the sections :func:`register_section` added."""
    registry = registry if registry is not None else builtin_registry()
    key = (*(id(m) for m in registry.manifests()), *(id(s) for s in _MORE.values()))
    model = _MODELS.get(key)
    if model is None:
        skills = skills_section(registry)
        described = Field(default_factory=dict, description=Settings.model_fields["skills"].description)
        more: dict[str, Any] = {name: (section | None, None) for name, section in _MORE.items()}
        model = _MODELS[key] = create_model("Settings", __base__=Settings, skills=(skills, described), **more)
    return model


# -- what only a file can say ---------------------------------------------------------------------
def file_problems(settings: Settings) -> list[tuple[str, str]]:
    """``method: depth``'s calibration file, read now (and kept: a skill that starts later gets
    the same table), so that a bad one fails before a device moves."""
    contact = settings.tactile.contact
    if contact.method != "depth" or not contact.calibration:
        return []
    from bt_gripper.tactile_files import check_calibration

    try:
        check_calibration(contact.calibration, settings.tactile.mm_per_px)
    except ValueError as exc:
        return [("tactile.contact.calibration", str(exc))]
    return []
