"""The typed configuration: every section of a config as one checked object.

:class:`Settings` is the whole configuration: the device layer's sections
(:class:`drivers.factory.RobotSettings`: backend, seed, limits, poses, faults, sim, objects,
media, real), the run's own (rate_hz, records, trees, inputs), the controllers' and the
perception's (mpc, rub, tactile) and the skills' settings (``skills:``, made from what the
registered skills declare). Each section is declared in the layer that owns it; this module,
above them all, only puts them together, adds the checks across them, and the one check that
reads a file (the depth calibration), so that everything is refused before anything runs. The
engine, which knows no section, checks a configuration against :func:`settings_model`
(``bt_gripper.engine.config.SETTINGS`` names this module).

Imported when a configuration is checked, not when the command line starts (pydantic).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
from typing import Annotated, Any, Self

from pydantic import AfterValidator, Field, WithJsonSchema, create_model, model_validator

from bt_gripper import inputs
from bt_gripper.control.mpc_config import MpcConfig
from bt_gripper.control.rub import RubConfig
from bt_gripper.perception.config import TactileConfig
from bt_gripper.sections import Integer, Number, Section, Text, Words, refuse
from drivers.factory import RobotSettings

from .engine.registry import SkillRegistry, builtin_registry, check_value
from .engine.spec import Field as NodeField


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
    def _calibration_fits_the_backend(self) -> Self:
        # The shipped tables belong to one sensor each: the real Mini's (`default`) reads the
        # simulated sensor's frames wrong (depth about 0.6 of the truth, contact centres 20-40 px
        # off), and the other way round.
        contact, key = self.tactile.contact, "tactile.contact.calibration"
        if contact.method == "depth" and self.backend == "sim" and contact.calibration == "default":
            refuse([(key, "'default' is the real GelSight Mini's table; the simulated cell's sensor "
                          "shades slopes with its own lights: use calibration: sim")])
        if contact.method == "depth" and self.backend == "real" and contact.calibration == "sim":
            refuse([(key, "'sim' is the simulated sensor's table; the real cell needs its sensor's "
                          "own (calibrate-tactile, docs/tactile.md) or 'default', the shipped Mini "
                          "table")])
        return self


# -- the skills' settings, from their declarations ------------------------------------------------
class SkillSettings(Section):
    """Settings the skills declare (``Manifest.settings`` and ``shared_settings``)."""

    UNKNOWN = "unknown setting"


_JSON_TYPES = {"number": "number", "integer": "integer", "boolean": "boolean", "string": "string",
               "list": "array"}


def _setting(declared: NodeField) -> tuple[Any, Any]:
    """A skill's declared setting as a field: checked by the node model's one value check."""

    def check(value: Any) -> Any:
        why = check_value(declared, value)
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
    words = Words(" ".join(w for w in (kind, declared.describe_range()) if w))
    return (Annotated[Any, AfterValidator(check), WithJsonSchema(schema), words],
            Field(default, description=declared.description + unit))


def skills_section(registry: SkillRegistry) -> type[SkillSettings]:
    """The ``skills:`` section of the registered skills: one mapping per skill that declares
    settings, and the shared settings directly under ``skills:``."""
    fields: dict[str, Any] = {}
    for m in registry.manifests():
        for name, declared in m.shared_settings.items():
            fields[name] = _setting(declared)
    for m in registry.manifests():
        if m.settings:
            own = create_model(f"{m.name}_settings", __base__=SkillSettings,
                               **{name: _setting(p) for name, p in m.settings.items()})
            own.__doc__ = f"The settings of the skill {m.name}."
            fields[m.name] = (own, Field(default_factory=dict, description=f"settings of {m.name}"))
    return create_model("Skills", __base__=SkillSettings, **fields)


_MODELS: dict[tuple[int, ...], type[Settings]] = {}
_MORE: dict[str, type[Section]] = {}


def register_section(name: str, section: type[Section]) -> None:
    """Adds the top-level section ``name`` (code outside this repository: lab skills' own cell
    settings, a test's double) to the configuration, checked with the rest; absent, it is None."""
    if name in Settings.model_fields:
        raise ValueError(f"config section '{name}' exists already")
    _MORE[name] = section


def settings_model(registry: SkillRegistry | None = None) -> type[Settings]:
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
    from bt_gripper.commands._tactile_io import check_calibration

    try:
        check_calibration(contact.calibration, settings.tactile.mm_per_px)
    except ValueError as exc:
        return [("tactile.contact.calibration", str(exc))]
    return []
