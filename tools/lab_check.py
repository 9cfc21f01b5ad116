"""Drives the notebooks' Meshcat explorers in JupyterLab, in headless Chromium, as a student would.

For each explorer notebook (02, 05, 07) it opens the notebook in a JupyterLab server of its own
(classroom mode, on a copy of ``notebooks/`` so nothing is saved into the repository), runs all
cells from the Run menu, waits for the explorer to print its Meshcat address, opens that address
in a second tab, opens Meshcat's controls, types a few slider values, and presses **Stop
explorer**. It checks that every slider change made the notebook print one more line of the
explorer's output, and that no cell raised. Screenshots of Meshcat before and after each change
and of the notebook go to ``out/lab_check/<notebook>/``; a JSON summary is printed.

This is a developer's check (a few minutes per notebook), not part of ``make test``:

    .venv/bin/python tools/lab_check.py [02 05 07]

Needs Chromium (``apt-get install chromium``) and Playwright's Python package (in the dev extra).
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXPLORER_URL = re.compile(r"Drag the sliders in Meshcat \((http://[^)]+)\)")


@dc.dataclass(frozen=True)
class Explorer:
    """One notebook's explorer: the slider values to type and the pattern of one update's printed line."""

    notebook: str
    moves: tuple[tuple[str, float], ...]
    update_line: str


EXPLORERS = {
    "02": Explorer("02_end_effector_control.ipynb", (("x (m)", 0.7), ("z (m)", 0.2), ("yaw (deg)", 90)),
                   r"target p_WG = "),
    "05": Explorer("05_handover_grasp_cost.ipynb", (("W3", 2.0), ("W1", 0.0), ("W2", 0.0)), r"^W = \(.*candidate"),
    "07": Explorer("07_qcqp_planner.ipynb", (("depth", 1), ("d (m)", 0.3), ("wall shift (m)", 0.05)),
                   r"key frames, min|no plan"),
}


def free_port() -> int:
    """Returns a TCP port nothing listens on."""
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def start_lab(notebook_dir: Path, port: int) -> subprocess.Popen:
    """Starts JupyterLab without a token on ``port``, in classroom mode; returns the process."""
    env = {**os.environ, "BIMANUAL_MODE": "classroom"}
    env.pop("BIMANUAL_SHORT", None)
    command = [sys.executable, "-m", "jupyterlab", "--no-browser", f"--port={port}", "--ServerApp.token=",
               "--ServerApp.password=", f"--notebook-dir={notebook_dir}"]
    if os.geteuid() == 0:
        command.append("--allow-root")
    return subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def notebook_text(page) -> str:
    """Returns the open notebook's rendered text (inputs and outputs)."""
    return page.locator(".jp-Notebook").last.inner_text()


def updates(text: str, pattern: str) -> int:
    """Returns how many explorer update lines ``text`` holds."""
    return sum(1 for line in text.splitlines() if re.search(pattern, line))


def check(context, lab_url: str, explorer: Explorer, out: Path, wait_s: float) -> dict:
    """Runs one explorer notebook in JupyterLab and drives its sliders; returns what happened."""
    out.mkdir(parents=True, exist_ok=True)
    page = context.new_page()
    page.goto(f"{lab_url}/lab/tree/{explorer.notebook}?reset")
    page.wait_for_selector(".jp-Notebook", timeout=120_000)
    time.sleep(5)  # the kernel starts
    page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
    page.locator(".lm-Menu-itemLabel", has_text="Run All Cells").first.click()
    start, url = time.monotonic(), None
    while time.monotonic() - start < wait_s and url is None:
        text = notebook_text(page)
        if "Traceback" in text:
            break
        url = (m := EXPLORER_URL.search(text)) and m.group(1)
        time.sleep(2)
    result = {"notebook": explorer.notebook, "explorer_started_after_s": round(time.monotonic() - start),
              "meshcat": url, "moves": []}
    if url:
        meshcat = context.new_page()
        meshcat.goto(url)
        time.sleep(10)  # the scene arrives
        meshcat.get_by_text("Open Controls").click()
        meshcat.screenshot(path=str(out / "meshcat_before.png"))
        for i, (name, value) in enumerate(explorer.moves):
            before = updates(notebook_text(page), explorer.update_line)
            field = meshcat.locator("li.cr", has_text=name).first.locator("input").first
            field.fill(str(value))
            field.press("Enter")
            time.sleep(4)
            after = updates(notebook_text(page), explorer.update_line)
            meshcat.screenshot(path=str(out / f"meshcat_after_{i}_{re.sub(r'\W+', '_', name)}.png"))
            result["moves"].append({"slider": name, "value": value, "new_lines": after - before})
        meshcat.locator("li.cr.function", has_text="Stop explorer").first.click()
        time.sleep(8)
    text = notebook_text(page)
    page.screenshot(path=str(out / "notebook.png"))
    result["traceback"] = "Traceback" in text
    result["ok"] = bool(url) and not result["traceback"] and all(m["new_lines"] >= 1 for m in result["moves"])
    page.close()
    return result


def main(argv: list[str] | None = None) -> int:
    """Checks the chosen explorers; prints JSON; returns 0 when every one worked."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", choices=sorted(EXPLORERS), help="default: all")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "lab_check")
    parser.add_argument("--wait", type=float, default=1800.0, help="seconds to wait for an explorer to start")
    args = parser.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("lab_check: no chromium on PATH (apt-get install chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    port = free_port()
    with tempfile.TemporaryDirectory() as notebook_dir:
        for path in (ROOT / "notebooks").glob("*.ipynb"):
            shutil.copy(path, notebook_dir)
        lab = start_lab(Path(notebook_dir), port)
        try:
            time.sleep(10)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium, args=[
                    "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
                context = browser.new_context(viewport={"width": 1400, "height": 900})
                results = [check(context, f"http://localhost:{port}", EXPLORERS[n], args.out / n, args.wait)
                           for n in args.notebooks or sorted(EXPLORERS)]
                browser.close()
        finally:
            lab.terminate()
            lab.wait(timeout=30)
    print(json.dumps(results, indent=1))
    return 0 if all(r["ok"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
