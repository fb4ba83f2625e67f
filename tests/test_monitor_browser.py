"""The monitor page in a real browser (Debian's chromium driven by Playwright) during a run.

A simulated singulation runs with ``--monitor 0``; the page must show node statuses changing
(with a legend of what each symbol means), the tactile image updating and the area plot growing
with round tick labels that fit; a cut feedback text shows in full on hover; pause must stop the
tree clock and one tick advance it by exactly one tick, with the URL's token, and do nothing
without it. Waits are for what the page shows (the run held at a tick, a new tick), never a
guess of how long the machine takes. Outside CI the test skips when chromium or Playwright is
missing (the reason says how to install them); with ``CI=true`` it fails instead.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = Path("/usr/bin/chromium")
INSTALL = "apt-get update && apt-get install -y chromium; pip install -e '.[test]'"
LAUNCH_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
DT_S = 1.0 / 60.0
WAIT_S = 60.0  # a bound for failures only: every wait ends as soon as the page shows the thing


def _need(condition: bool, what: str) -> None:
    if condition:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"{what} is missing in CI (.ci/run installs it: {INSTALL})")
    pytest.skip(f"{what} is missing; install with: {INSTALL}")


@pytest.fixture
def browser_page(tmp_path: Path):
    _need(CHROMIUM.is_file(), f"the browser {CHROMIUM}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need(False, "Playwright for Python")
    from bt_gripper.monitor import server_available

    _need(server_available(), "the monitor extra (starlette, uvicorn, websockets)")
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile"),
            executable_path=str(CHROMIUM),
            headless=True,
            args=LAUNCH_ARGS,
            viewport={"width": 1500, "height": 900},
        )
        try:
            page = context.new_page()
            page.on("dialog", lambda dialog: dialog.accept())
            yield page
        finally:
            context.close()


def _start_run(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen[str], str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "main.py"), "--tree", "singulation", "--monitor", "0", *extra],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    deadline = time.monotonic() + 60
    assert proc.stdout is not None
    seen = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        match = re.match(r"monitor: (http://\S+)", line)
        if match:
            return proc, match.group(1)
    proc.kill()
    raise AssertionError("the run printed no monitor URL:\n" + "".join(seen))


def _tick(page) -> tuple[int, float]:
    return int(page.locator("#tick").get_attribute("data-tick")), float(
        page.locator("#tree-time").get_attribute("data-t")
    )


def _wait(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _round_ticks(labels: str) -> bool:
    """Tick labels are evenly spaced round numbers: a step of 1, 2 or 5 times a power of ten,
    every value a whole multiple of it, and no decimals beyond what the step needs."""
    values = [float(v) for v in labels.split(",")]
    if len(values) < 2:
        return False
    step = values[1] - values[0]
    mantissa = step / 10 ** math.floor(math.log10(step))
    if not any(math.isclose(mantissa, m, rel_tol=1e-6) for m in (1, 2, 5)):
        return False
    evenly = all(math.isclose(b - a, step, rel_tol=1e-6) for a, b in itertools.pairwise(values))
    whole = all(abs(v / step - round(v / step)) < 1e-6 for v in values)
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    tidy = all(len(v.partition(".")[2]) <= decimals and not v.endswith(".0") for v in labels.split(","))
    return evenly and whole and tidy


def _check_plots(page) -> None:
    for canvas in ("#plot-area", "#plot-width", "#plot-fingers"):
        for axis in ("data-yticks", "data-xticks"):
            labels = page.locator(canvas).get_attribute(axis) or ""
            assert _round_ticks(labels), f"{canvas} {axis}: {labels!r}"
    assert _round_ticks(page.locator("#plot-fingers").get_attribute("data-y2ticks") or "")
    # every tick label lies wholly inside its canvas (none is clipped at an edge)
    boxes = page.evaluate("Object.values(window.monitorPlots).map(p => [p.canvas.width, p.labelBoxes])")
    for width, labels in boxes:
        assert labels and all(x0 >= 0 and x1 <= width for x0, x1 in labels), (width, labels)
    # and on runs and values of other sizes than this one's: long runs, tiny and negative values
    drawn = page.evaluate(SYNTHETIC_PLOTS)
    for width, labels, yticks, xticks, y2ticks in drawn:
        assert all(x0 >= 0 and x1 <= width for x0, x1 in labels), (width, labels)
        assert _round_ticks(yticks) and _round_ticks(xticks) and _round_ticks(y2ticks), (yticks, xticks)


SYNTHETIC_PLOTS = """async () => {
  const { Plot } = await import("/static/plot.js");
  const out = [];
  for (const [t1, v1, w1] of [[1000, 123456, 0.5], [0.3, 0.004, -250], [100, -5, 12000]]) {
    for (const y2 of [null, { label: "deg" }]) {
      const c = document.createElement("canvas");
      c.width = 560; c.height = 150;
      const lines = [{ label: "a", color: "#000", y: 1 }, { label: "b", color: "#888", y: 2, axis: 2 }];
      const p = new Plot(c, { yLabel: "x", y2, lines: y2 ? lines : lines.slice(0, 1) });
      p.setRows([[0, 0, 0], [t1 / 3, v1 / 2, w1], [t1, v1, w1 / 3]]);
      p.draw();
      out.push([c.width, p.labelBoxes, c.dataset.yticks, c.dataset.xticks, c.dataset.y2ticks || "0,1"]);
    }
  }
  return out;
}"""


def _check_legend_and_cut_feedback(page) -> None:
    legend = page.locator("#legend li[data-status]")
    assert [legend.nth(i).get_attribute("data-status") for i in range(legend.count())] == [
        "RUNNING",
        "SUCCESS",
        "FAILURE",
        "INVALID",
    ]
    words = page.locator("#legend").inner_text()
    assert all(w in words for w in ("running", "succeeded", "failed", "idle"))
    # a symbol, not the colour alone: each status draws a different mark before its word
    marks = page.evaluate(
        "[...document.querySelectorAll('#legend li[data-status] .st')]"
        ".map(e => getComputedStyle(e, '::before').content)"
    )
    assert len(set(marks)) == 4 and all(m not in ("none", '""') for m in marks), marks
    # a narrow tree panel cuts the rows: a cut feedback text is in full in its title
    page.evaluate("document.getElementById('tree-panel').style.maxWidth = '240px'")
    cut = page.evaluate(
        "[...document.querySelectorAll('#tree li')].filter(li => li.scrollWidth > li.clientWidth"
        " && li.querySelector('.fb').textContent).map(li => [li.querySelector('.fb').textContent,"
        " li.querySelector('.fb').title, li.title])"
    )
    page.evaluate("document.getElementById('tree-panel').style.maxWidth = ''")
    assert cut, "no feedback text was cut"
    for text, title, row_title in cut:
        assert title == text and text in row_title


def test_monitor_page_follows_a_singulation_run(browser_page, tmp_path: Path) -> None:
    page = browser_page
    proc, url = _start_run(tmp_path, "--record", str(tmp_path / "run"))  # 29 s, or until halted
    assert re.search(r"\?token=[\w-]{16,}$", url), url  # the printed URL carries the run's token
    try:
        page.goto(url)
        page.wait_for_selector('#tree li[data-path="singulate/grasp/timeout/mpc_grasp"]', timeout=30_000)

        def status(path: str) -> str:
            return page.locator(f'#tree li[data-path="{path}"]').get_attribute("data-status")

        # statuses change: the approach runs, then succeeds, and the grasp starts
        _wait(lambda: status("singulate/approach") in ("RUNNING", "SUCCESS"), WAIT_S, "the approach to start")
        _wait(lambda: status("singulate/approach") == "SUCCESS", WAIT_S, "the approach to succeed")
        _wait(lambda: status("singulate/grasp/timeout/mpc_grasp") == "RUNNING", WAIT_S, "the MPC grasp")
        assert page.locator("#tree li.on-path").count() >= 3  # the running path is marked
        _check_legend_and_cut_feedback(page)

        # without the token (the URL typed by hand) the page shows the stream but cannot pause
        bare = page.context.new_page()
        bare.goto(url.split("?")[0])
        _wait(lambda: "token" in (bare.locator("#note").text_content() or ""), WAIT_S, "the no-token note")
        bare.wait_for_selector("#tree li", timeout=30_000)
        bare.click("#btn-pause")
        _wait(lambda: "pause: " in (bare.locator("#note").text_content() or ""), WAIT_S, "the refusal")
        assert "token" in bare.locator("#note").text_content()
        bare.close()
        assert page.locator("#run-state").get_attribute("data-paused") == "false"

        # the tactile image updates and the area plot grows
        seq0 = int(page.locator("#tactile").get_attribute("data-seq"))
        _wait(
            lambda: int(page.locator("#tactile").get_attribute("data-seq")) > seq0 + 2,
            WAIT_S,
            "new tactile frames",
        )
        assert (page.locator("#tactile").get_attribute("src") or "").startswith("data:image/jpeg;base64,")
        _wait(
            lambda: int(page.locator("#plot-area").get_attribute("data-points") or 0) > 0,
            WAIT_S,
            "area points",
        )
        n0 = int(page.locator("#plot-area").get_attribute("data-points"))
        _wait(
            lambda: int(page.locator("#plot-area").get_attribute("data-points")) > n0 + 20,
            WAIT_S,
            "the plot to grow",
        )
        _check_plots(page)

        # pause stops the tree clock: once the run is held, nothing moves
        held = lambda: page.locator("#run-state").get_attribute("data-held") == "true"  # noqa: E731
        page.click("#btn-pause")
        _wait(held, WAIT_S, "the run to be held")
        assert page.locator("#run-state").text_content() == "paused"
        tick0, t0 = _tick(page)
        time.sleep(0.8)
        assert _tick(page) == (tick0, t0), "the tree clock moved while paused"
        page.screenshot(path=str(tmp_path / "monitor.png"), full_page=True)

        # one tick advances it by exactly one tick, then it stays paused
        page.click("#btn-step")
        _wait(lambda: _tick(page)[0] != tick0 and held(), WAIT_S, "one tick")
        tick1, t1 = _tick(page)
        assert tick1 == tick0 + 1
        assert t1 == pytest.approx(t0 + DT_S, abs=1e-6)
        time.sleep(0.6)
        assert _tick(page) == (tick1, t1)
        assert page.locator("#note").text_content() == ""  # the controls were not refused

        # continue runs on; halt ends the run as the --step prompt's q does
        page.click("#btn-continue")
        _wait(lambda: _tick(page)[0] > tick1 + 5, WAIT_S, "ticks after continue")
        page.click("#btn-halt")
        _wait(
            lambda: (page.locator("#run-state").text_content() or "").startswith("ended"), WAIT_S, "the end"
        )
        assert page.locator("#log li.end").count() == 1
        page.screenshot(path=str(tmp_path / "monitor_end.png"), full_page=True)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 130, out
        assert "INTERRUPTED" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (tmp_path / "monitor.png").stat().st_size > 10_000
    # the record holds what the replay needs: per-tick readings and decimated tactile frames
    assert (tmp_path / "run" / "ticks.csv").is_file()
    assert (tmp_path / "run" / "tactile" / "index.csv").is_file()


def test_replay_page_scrubs_a_recorded_run(browser_page, tmp_path: Path) -> None:
    page = browser_page
    run_dir = tmp_path / "rec"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "main.py"),
            "--tree",
            "singulation",
            "--record",
            str(run_dir),
            "--max-seconds",
            "12",
        ],
        cwd=tmp_path,
        check=False,
        capture_output=True,
        timeout=120,
    )
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "main.py"), "replay", str(run_dir), "--monitor", "0"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert proc.stdout is not None
        url = None
        for _ in range(50):
            line = proc.stdout.readline()
            match = re.match(r"monitor: (http://\S+)", line)
            if match:
                url = match.group(1)
                break
        assert url, "replay printed no monitor URL"
        page.goto(url)
        page.wait_for_selector("#replay:not([hidden])", timeout=30_000)
        _wait(lambda: _tick(page)[1] > 11.9, WAIT_S, "the replay at its end")
        end_points = int(page.locator("#plot-area").get_attribute("data-points") or 0)
        assert end_points > 50
        grasp = '#tree li[data-path="singulate/grasp/timeout/mpc_grasp"]'
        # the run was halted at --max-seconds: py_trees' stop leaves every node INVALID
        assert page.locator(grasp).get_attribute("data-status") == "INVALID"
        page.locator("#slider").fill("11.5")  # the grasp succeeded at 11.2 s
        _wait(lambda: abs(_tick(page)[1] - 11.5) < 0.02, WAIT_S, "the seek to 11.5 s")
        assert page.locator(grasp).get_attribute("data-status") == "SUCCESS"
        # scrub back into the grasp: the tree, the plot and the tactile frame follow
        page.locator("#slider").fill("8")
        _wait(lambda: abs(_tick(page)[1] - 8.0) < 0.02, WAIT_S, "the seek to 8 s")
        assert page.locator(grasp).get_attribute("data-status") == "RUNNING"
        points = lambda: int(page.locator("#plot-area").get_attribute("data-points"))  # noqa: E731
        _wait(lambda: 0 < points() < end_points, WAIT_S, "the area plot to be cut back to 8 s")
        assert float(page.locator("#tactile").get_attribute("data-seq")) >= 0
        page.screenshot(path=str(tmp_path / "replay.png"), full_page=True)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
