"""The emulated backend: the real drivers, the real ur_rtde included, against emulators on loopback.

Runs go through ``main.py`` with configs/emulated.yaml, each UR emulator on a loopback address of
its own. configs/hardware.yaml is only ever read as a file here, never run.
"""

from __future__ import annotations

import ipaddress
import json
import subprocess
import sys
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
import yaml

from drivers.emulators.loopback import free_loopback_host
from drivers.emulators.ur.codes import PORTS

REPO = Path(__file__).resolve().parents[1]
HARDWARE = REPO / "configs" / "hardware.yaml"
EMULATED = REPO / "configs" / "emulated.yaml"

# What may differ: the emulator switch, the devices' addresses and device paths.
ALLOWED = {"backend", "real.arm.host", "real.gripper.host", "real.gripper.port",
           "real.fingers.port", "real.tactile.source"}

pytest.importorskip("rtde_control")

# A short task over all four devices: a linear move, the fingers, the gripper, ten frames.
SHORT_TREE = """
name: short
rate_hz: 60
root:
  sequence:
    name: short
    children:
      - skill: move_to
        with: {pose: above_bin, speed_mm_s: 150}
      - skill: set_fingers
        with: {left_mm: 2, right_mm: 2, left_deg: 5, right_deg: -5}
      - skill: open_gripper
        with: {width_mm: 50, speed_mm_s: 100}
      - skill: capture_reference
        with: {frames: 10}
"""


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(data, dict):
        out: dict[str, Any] = {}
        for key, value in data.items():
            out.update(_flat(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: data}


def test_hardware_and_emulated_configs_differ_only_in_switch_addresses_and_paths() -> None:
    hardware = _flat(yaml.safe_load(HARDWARE.read_text(encoding="utf-8")))
    emulated = _flat(yaml.safe_load(EMULATED.read_text(encoding="utf-8")))
    assert hardware.keys() == emulated.keys()
    differ = {key for key in hardware if hardware[key] != emulated[key]}
    assert differ <= ALLOWED, f"configs/emulated.yaml differs beyond the switch: {differ - ALLOWED}"
    assert (hardware["backend"], emulated["backend"]) == ("real", "emulated")
    # Every address of the emulated cell is on loopback.
    for key in ("real.arm.host", "real.gripper.host"):
        assert ipaddress.IPv4Address(emulated[key]).is_loopback, key
    source = urlsplit(emulated["real.tactile.source"])
    assert source.scheme == "http" and ipaddress.IPv4Address(source.hostname).is_loopback


def _run(tmp_path: Path, *args: str, timeout_s: float = 90.0) -> tuple[int, str, Path]:
    tree = tmp_path / "short.yaml"
    tree.write_text(SHORT_TREE, encoding="utf-8")
    record = tmp_path / "record"
    host = free_loopback_host(PORTS)
    proc = subprocess.run(
        [sys.executable, "main.py", "--tree", str(tree), "--config", str(EMULATED), "--record",
         str(record), "--max-seconds", "20", "--set", f"real.arm.host={host}", *args],
        cwd=REPO, capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
    return proc.returncode, proc.stdout + proc.stderr, record


def _events(record: Path) -> list[dict[str, Any]]:
    lines = (record / "events.jsonl").read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def test_a_short_task_drives_all_four_real_drivers(tmp_path: Path) -> None:
    code, out, record = _run(tmp_path)
    assert code == 0, out
    assert "on the emulated backend" in out and "SUCCESS" in out
    commands = {(e["device"], e["op"]) for e in _events(record) if e.get("kind") == "command"}
    assert {("arm", "move_linear"), ("gripper", "move"), ("fingers", "set_targets")} <= commands
    summary = json.loads((record / "summary.json").read_text(encoding="utf-8"))
    assert summary["outcome"] == "success"


def test_protective_stop_through_ur_rtde_exits_3_naming_the_arm(tmp_path: Path) -> None:
    # The world latches the stop at 0.5 s (the arm is moving to above_bin); the emulated
    # controller enters it, and the real driver learns it from RTDE through ur_rtde.
    code, out, record = _run(tmp_path, "--fault", "arm_protective_stop@0.5")
    assert code == 3, out
    assert "DEVICE FAULT" in out and "arm" in out
    summary = json.loads((record / "summary.json").read_text(encoding="utf-8"))
    assert summary["failure"]["device"] == "arm"
    events = _events(record)
    latched = next(i for i, e in enumerate(events) if e.get("kind") == "fault" and e.get("latched"))
    assert events[latched]["device"] == "arm"
    late = [e for e in events[latched:] if e.get("kind") == "command" and not e.get("safe_stop")]
    assert late == []
    assert any(e.get("kind") == "safe_stop" for e in events)


@pytest.mark.parametrize("key,value", [
    ("real.arm.host", "192.168.1.10"),
    ("real.gripper.host", "10.1.2.3"),
    ("real.tactile.source", "http://192.168.1.30:8554/gelsight.mjpg"),
], ids=["arm", "gripper", "camera"])
def test_the_emulated_cell_refuses_an_address_off_loopback(key: str, value: str) -> None:
    proc = subprocess.run(
        [sys.executable, "main.py", "check-hardware", "--config", str(EMULATED), "--set",
         f"{key}={value}"], cwd=REPO, capture_output=True, text=True, timeout=60,
        stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"{key}:" in proc.stderr and "loopback" in proc.stderr
    assert "Traceback" not in proc.stderr
