"""A fast start: commands import the heavy libraries only where they are used.

Each case runs ``main.py`` in a fresh interpreter and lists which heavy modules it imported.
The times themselves are measured by ``bench/startup.py``, never here.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("matplotlib", "sklearn", "dask", "distributed", "starlette", "uvicorn", "onnx", "scipy",
         "scipy.fft", "scipy.sparse", "osqp", "cv2", "numpy", "tqdm", "PIL")
PROBE = """
import contextlib, io, json, sys
argv, heavy = json.loads(sys.argv[1]), json.loads(sys.argv[2])
sys.argv = ["main.py", *argv]
sys.path.insert(0, ".")
import main
try:
    with contextlib.redirect_stdout(io.StringIO()):
        code = main._main()
except SystemExit as exc:
    code = exc.code or 0
print(json.dumps({"code": code, "modules": [m for m in heavy if m in sys.modules]}))
"""


def imported(tmp_path: Path, *argv: str) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(HEAVY)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["code"] in (0, 1), proc.stderr
    return set(result["modules"])


@pytest.mark.parametrize(("argv", "allowed"), [
    (["--help"], set()),
    (["validate", "singulation", "card_insertion"], {"numpy"}),
    (["skills"], {"numpy"}),
    (["--tree", "singulation.yaml", "--no-record", "--max-seconds", "0.001"], {"numpy", "cv2"}),
], ids=["help", "validate", "skills", "first tick"])
def test_commands_import_only_what_they_use(tmp_path: Path, argv: list[str], allowed: set[str]) -> None:
    assert imported(tmp_path, *argv) <= allowed


WARM_TREE = """\
name: warm
root:
  selector:
    children:
      - wait: {seconds: 0.3}
      - sequence:
          children:
            - skill: capture_reference
            - skill: mpc_grasp
"""


def test_a_real_time_run_imports_the_mpc_in_the_background_and_a_dry_run_does_not(tmp_path: Path) -> None:
    tree = tmp_path / "warm.yaml"
    tree.write_text(WARM_TREE, encoding="utf-8")
    base = ["--tree", str(tree), "--no-record"]
    assert "osqp" not in imported(tmp_path, *base)  # mpc_grasp never starts
    assert "osqp" in imported(tmp_path, *base, "--realtime")  # warmed up while the loop slept
