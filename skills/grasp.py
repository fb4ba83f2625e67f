"""Grasping skills: ``mpc_grasp``, the paper's tactile MPC closing the WSG on the contact area."""

from __future__ import annotations

from collections import deque
from typing import Any

from py_trees import common

from bt_gripper.engine.registry import register
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Field, Manifest, Port

from ._motion import FRAME_SETTINGS, FrameWait
from ._tactile import ContactReader

Status = common.Status


@register
class MpcGrasp(Skill):
    """Closes the gripper with the tactile MPC until the contact area holds at ``c_desired``.

    Until the first contact the gripper closes at ``approach_speed_mm_s`` (in free space the MPC's
    cost would creep: it prices speed against an area error it cannot yet see change). From the
    first contact, every tick: the contact area of a new GelSight frame (25 Hz; predicted by the
    MPC in between), the measured width, one MPC step, and its goal sent to the WSG. The grasp
    is stable once the areas of the last ``settle_s`` average within ``tolerance`` (relative) of
    ``c_desired``; then ``grasp.width_mm`` (p_stable, the mean width over that time) is written.
    The setpoint it regulates to (``c_desired``, else ``mpc.c_desired_px``) is written at the start
    as ``grasp.c_desired``, each measured area as ``grasp.contact_area``.

    Frames are screened first (:meth:`TactileMpc.plausible`): an area the gel cannot show (the
    whole frame, or a jump faster than ``mpc.plausibility.max_rate_px_s``) is ignored and
    counted, never acted on. No new frame for ``skills.frame_wait_s`` (tree time) raises
    DeviceTimeoutError.

    Returns RUNNING while closing; SUCCESS once stable (with ``hold: false``); with
    ``hold: true`` stays RUNNING and keeps regulating until halted. FAILURE when the gripper
    reaches ``min_width_mm`` without contact, or loses the object while holding. Halting stops
    the gripper where it is (the grip stays).
    """

    MANIFEST = Manifest(
        "mpc_grasp",
        "tactile MPC closes until the contact area holds at c_desired; with hold: true keeps regulating "
        "(RUNNING) until halted",
        params={
            "c_desired": Field(
                "number",
                "contact-area setpoint (null: mpc.c_desired_px)",
                unit="px",
                default=None,
                exclusive_minimum=0,
                nullable=True,
            ),
            "tolerance": Field(
                "number",
                "relative band around c_desired that counts as reached",
                default=0.05,
                exclusive_minimum=0,
                maximum=0.5,
            ),
            "settle_s": Field(
                "number", "time the area must stay in the band", unit="s", default=0.3, minimum=0, maximum=10
            ),
            "hold": Field("boolean", "keep regulating (RUNNING) after the grasp is stable", default=False),
            "min_width_mm": Field(
                "number",
                "closing this far without contact fails",
                unit="mm",
                default=2.0,
                minimum=0,
                maximum=68,
                limit="gripper.width_mm",
            ),
            "contact_px": Field("number", "area that counts as contact", unit="px", default=300, minimum=1),
            "approach_speed_mm_s": Field(
                "number",
                "closing speed before the first contact",
                unit="mm/s",
                default=6.0,
                exclusive_minimum=0,
                maximum=100,
                limit="gripper.max_speed_mm_s",
            ),
        },
        inputs={"reference": Port("tactile.reference", "no-contact reference image (capture_reference)")},
        outputs={
            "width": Port("grasp.width_mm", "gripper width when the grasp became stable (p_stable)"),
            "contact_area": Port("grasp.contact_area", "latest measured contact area in px"),
            "setpoint": Port("grasp.c_desired", "the contact-area setpoint it regulates to, in px"),
        },
        shared_settings=FRAME_SETTINGS,
    )

    WARM_UP = ("bt_gripper.control.tactile_mpc",)  # OSQP and SciPy's sparse and linalg: ~120 ms

    def check_devices(self, robot: Any) -> None:
        mpc_rate = float(self.settings.mpc.rate_hz)
        assert self.ctx is not None
        if abs(mpc_rate - self.ctx.rate_hz) > 1e-6:
            raise ValueError(
                f"mpc_grasp: the tree ticks at {self.ctx.rate_hz:g} Hz but mpc.rate_hz is "
                f"{mpc_rate:g}; the MPC's model step must be the tick"
            )

    def on_start(self) -> Status | None:
        from bt_gripper.control.tactile_mpc import TactileMpc

        if not self.has("reference"):
            return self.fail(
                f"no tactile reference on the blackboard ('{self.input_key('reference')}'): "
                "run capture_reference first"
            )
        cfg = self.settings.mpc  # checked once per run; the tree's c_desired (checked at load) wins
        if self.params["c_desired"] is not None:
            cfg = cfg.model_copy(update={"c_desired_px": float(self.params["c_desired"])})
        self.c_desired = cfg.c_desired_px
        self.write("setpoint", self.c_desired)
        self.mpc = TactileMpc(cfg)
        self.contact = ContactReader(self.robot.tactile, self.read("reference"), self.settings.tactile)
        self.window: deque[tuple[float, int, float]] = deque()  # (t, area, width) of the last settle_s
        self.first_contact_s: float | None = None
        self.good = None  # the newest plausible sample
        self.stable = False
        self.touched = False
        self.wait = FrameWait(self.now, self.settings.skills.frame_wait_s, "mpc_grasp")
        self.robot.gripper.move(float(self.params["min_width_mm"]), float(self.params["approach_speed_mm_s"]))
        return None

    def on_running(self) -> Status:
        p = self.params
        sample = self.contact.poll()
        if sample is not None and not self.mpc.screen(float(sample.area_px)):
            sample = None  # not a contact: the MPC predicts over it as between frames
        self.wait.saw(sample is not None)
        gripper = self.robot.gripper.state()
        width_mm = gripper.width_mm
        if sample is not None:
            self.good = sample
            self.write("contact_area", sample.area_px)
        area = self.good.area_px if self.good is not None else 0
        if area < p["contact_px"]:
            if width_mm <= p["min_width_mm"] + 0.05:
                self.robot.gripper.stop()
                if self.touched:
                    return self.fail(f"lost the object: no contact with the gripper at {width_mm:.1f} mm")
                return self.fail(f"no contact before the gripper closed to {p['min_width_mm']:.1f} mm")
            if not self.touched:
                self.feedback_message = f"approaching: {width_mm:.1f} mm, no contact yet"
                return Status.RUNNING
        if not self.touched:
            self.touched = True
            self.first_contact_s = self.now()
            self.mpc.reset(width_mm=width_mm, contact_area_px=float(area), speed_mm_s=gripper.speed_mm_s)
            sample = None  # that frame is the reset state
        if sample is not None:
            age_s = max(0.0, self.now() - sample.timestamp_s)
            step = self.mpc.step(contact_area_px=float(sample.area_px), area_age_s=age_s, width_mm=width_mm)
        else:
            step = self.mpc.step(width_mm=width_mm)
        self.robot.gripper.move(step.goal.width_mm, step.goal.speed_mm_s)
        now = self.now()
        if sample is not None:
            self.window.append((now, sample.area_px, width_mm))
        while self.window and now - self.window[0][0] > p["settle_s"] + 1e-9:
            self.window.popleft()
        self.feedback_message = f"{area} px (target {self.c_desired:.0f} px), width {width_mm:.1f} mm"
        if self.mpc.implausible:
            self.feedback_message += f", {self.mpc.implausible} implausible frame(s) ignored"
        if not self.stable and self._settled(now):
            self.stable = True
            self.write("width", sum(w for _, _, w in self.window) / len(self.window))
        if self.stable and not p["hold"]:
            self.feedback_message = f"stable at {width_mm:.1f} mm, {area} px"
            return Status.SUCCESS
        if self.stable:
            self.feedback_message = "holding: " + self.feedback_message
        return Status.RUNNING

    def _settled(self, now: float) -> bool:
        """The areas measured over the last ``settle_s`` average within the band (a textured or
        grain-covered contact flickers by more than the band from frame to frame)."""
        if self.first_contact_s is None or now - self.first_contact_s < self.params["settle_s"] - 1e-9:
            return False
        if len(self.window) < 2:
            return False
        mean = sum(a for _, a, _ in self.window) / len(self.window)
        return abs(mean - self.c_desired) <= self.params["tolerance"] * self.c_desired

    def on_halted(self) -> None:
        self.robot.gripper.stop()
