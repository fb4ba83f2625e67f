"""Singulation skills: ``rub``, alternating strokes of the linear actuators (the paper's rub law)."""

from __future__ import annotations

from typing import Any

from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest, Port

from ._motion import FRAME_SETTINGS, FrameWait, hold_fingers
from ._tactile import ContactReader

Status = common.Status
ARRIVED_MM = 0.2  # a stroke ends when both (estimated) extensions are this close to its end
DROP_FRAMES = 2  # this many new frames in a row without contact: the object has gone


@register
class Rub(Skill):
    """Rubs the held object between the fingertips to strip residue off it.

    The stroke range is the paper's law L = kp * p_stable + b (p_stable from ``grasp.width_mm``).
    A stroke that does not fit the actuators (L outside ``[0, limits.fingers.stroke_mm]``, or
    an explicit ``centre_mm`` whose strokes would leave that range) is refused at node start
    with the limit named: FAILURE, nothing moves; nothing is clamped. Around a centre
    extension, each stroke drives the left actuator to centre + L/2 and the right one to
    centre - L/2, the next stroke the reverse, at ``speed_mm_s`` (targets are stepped every
    tick, so any backend keeps that speed); one cycle is two strokes. For objects under
    ``rub.small_object_width_mm`` both servos first turn inward by
    ``rub.small_object_servo_deg`` so the object cannot fall out.

    No new tactile frame for ``skills.frame_wait_s`` (tree time) raises DeviceTimeoutError.

    Returns RUNNING while rubbing, SUCCESS after ``cycles`` cycles (``rub.cycles_done`` counts
    them), FAILURE "object dropped during rub stroke N" when the contact vanishes. Halting holds
    the fingers where they are.
    """

    MANIFEST = Manifest(
        "rub",
        "alternating linear-actuator strokes of range L = kp*p_stable + b; servos turn inward for objects "
        "under 15 mm",
        params={
            "cycles": Field("integer", "rub cycles (two strokes each)", default=3, minimum=1, maximum=50),
            "kp": Field(
                "number",
                "stroke per mm of grip width (null: rub.kp)",
                default=None,
                minimum=0,
                maximum=5,
                nullable=True,
            ),
            "b_mm": Field(
                "number",
                "stroke offset (null: rub.b_mm)",
                unit="mm",
                default=None,
                minimum=-30,
                maximum=30,
                nullable=True,
            ),
            "speed_mm_s": Field(
                "number", "actuator speed", unit="mm/s", default=4.0, exclusive_minimum=0, maximum=50
            ),
            "centre_mm": Field(
                "number",
                "extension the strokes are centred on (null: the nearest to where the fingers are)",
                unit="mm",
                default=None,
                minimum=0,
                maximum=30,
                nullable=True,
                limit="fingers.stroke_mm",
            ),
            "contact_px": Field(
                "number", "area below which the object counts as gone", unit="px", default=300, minimum=1
            ),
        },
        inputs={
            "p_stable": Port("grasp.width_mm", "gripper width of the stable grasp"),
            "reference": Port("tactile.reference", "no-contact reference image"),
        },
        outputs={"cycles_done": Port("rub.cycles_done", "rub cycles completed")},
        shared_settings=FRAME_SETTINGS,
    )

    def on_start(self) -> Status | None:
        from bt_gripper.control.rub import rub_plan

        if not self.has("p_stable"):
            return self.fail(f"no stable grasp width ('{self.input_key('p_stable')}'): run mpc_grasp first")
        if not self.has("reference"):
            return self.fail(
                f"no tactile reference ('{self.input_key('reference')}'): run capture_reference first"
            )
        overrides: dict[str, Any] = {
            k: float(self.params[k]) for k in ("kp", "b_mm") if self.params[k] is not None
        }  # the tree's kp and b_mm (checked at load) win over the run's rub settings
        cfg = self.settings.rub.model_copy(update=overrides)
        stroke_lo, stroke_hi = self.settings.limits.fingers.stroke_mm
        span = stroke_hi - stroke_lo
        plan = rub_plan(float(self.read("p_stable")), cfg, stroke_limit_mm=max(span, 1e-9))
        p_stable = float(self.read("p_stable"))
        if plan.clamped:
            limit = "limits.fingers.stroke_mm" if span <= cfg.stroke_max_mm else "rub.stroke_max_mm"
            return self.fail(
                f"rub stroke L = kp*p_stable + b = {cfg.kp:g}*{p_stable:.1f} + {cfg.b_mm:g} = "
                f"{plan.raw_stroke_mm:.1f} mm is outside [0, {min(span, cfg.stroke_max_mm):g}] mm "
                f"({limit}); refused, not clamped"
            )
        self.half = plan.stroke_mm / 2.0
        state = self.robot.fingers.state()
        self.cmd = [state.left_mm, state.right_mm]
        lo_c, hi_c = stroke_lo + self.half, stroke_hi - self.half
        if self.params["centre_mm"] is not None:
            centre = float(self.params["centre_mm"])
            if not lo_c - 1e-9 <= centre <= hi_c + 1e-9:
                return self.fail(
                    f"rub centre_mm {centre:g} with a {plan.stroke_mm:.1f} mm stroke reaches "
                    f"[{centre - self.half:.1f}, {centre + self.half:.1f}] mm, outside "
                    f"limits.fingers.stroke_mm [{stroke_lo:g}, {stroke_hi:g}]; refused, not moved"
                )
        else:
            # No centre given: the one nearest to where the fingers are that fits the stroke.
            centre = min(max(sum(self.cmd) / 2.0, lo_c), hi_c)
        self.centre = centre
        self.inward_deg = plan.servo_inward_deg
        self.contact = ContactReader(self.robot.tactile, self.read("reference"), self.settings.tactile)
        self.stroke = 0  # 0: moving to the centre; k >= 1: stroke k
        self.misses = 0
        self.wait = FrameWait(self.now, self.settings.skills.frame_wait_s, "rub")
        self.write("cycles_done", 0)
        self.robot.fingers.set_targets(left_deg=self.inward_deg, right_deg=-self.inward_deg)
        self.feedback_message = f"stroke range {plan.stroke_mm:.1f} mm around {self.centre:.1f} mm"
        return None

    def _goal(self) -> tuple[float, float]:
        if self.stroke == 0:
            return self.centre, self.centre
        sign = 1.0 if self.stroke % 2 == 1 else -1.0
        return self.centre + sign * self.half, self.centre - sign * self.half

    def on_running(self) -> Status:
        sample = self.contact.poll()
        self.wait.saw(sample is not None)
        if sample is not None:
            self.misses = self.misses + 1 if sample.area_px < self.params["contact_px"] else 0
            if self.misses >= DROP_FRAMES:
                what = (
                    "while centring the fingers" if self.stroke == 0 else f"during rub stroke {self.stroke}"
                )
                return self.fail(f"object dropped {what} (contact {sample.area_px} px)")
        goal = self._goal()
        step = float(self.params["speed_mm_s"]) / self.ctx.rate_hz if self.ctx else 0.0
        self.cmd = [c + max(-step, min(step, g - c)) for c, g in zip(self.cmd, goal, strict=True)]
        self.robot.fingers.set_targets(left_mm=self.cmd[0], right_mm=self.cmd[1])
        state = self.robot.fingers.state()
        at_goal = abs(state.left_mm - goal[0]) <= ARRIVED_MM and abs(state.right_mm - goal[1]) <= ARRIVED_MM
        if at_goal:
            if self.stroke > 0 and self.stroke % 2 == 0:
                self.write("cycles_done", self.stroke // 2)
                if self.stroke // 2 >= self.params["cycles"]:
                    self.feedback_message = f"{self.stroke // 2} cycles done"
                    return Status.SUCCESS
            self.stroke += 1
        self.feedback_message = (
            f"stroke {max(self.stroke, 1)}/{2 * self.params['cycles']}"
            if self.stroke
            else "centring the fingers"
        )
        return Status.RUNNING

    def on_halted(self) -> None:
        hold_fingers(self.robot.fingers)
