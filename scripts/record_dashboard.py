"""Record a strip of dashboard screenshots for the README: a demo flight, then the replay of its log.

Flies `ftground demo --exit-after-landing` (the simulated vehicle in real time: a mission, rotor 3 fails on the way
to the last waypoint, the FDI bank identifies it, one rotor tilts, a precision landing on the pad) with its
dashboard, and photographs the page in Debian's headless Chromium (Playwright; no browser is downloaded) at
moments read from the vehicle's status: the mission view on the way, the chase view just after the failure
(the failed rotor red, the tilted one orange), the top-down view during the landing. Then it serves
`ftground dashboard --replay LOG` of the runner's own log and photographs the replay jumped to the failure and
played to the touchdown. Each picture is scaled to --width x --height px, reduced to a 256-colour palette and
written atomically as a PNG into --out; the script ends with one JSON line (files, bytes, seconds).

    .venv/bin/python scripts/record_dashboard.py [--out docs] [--width 800] [--height 450]

It needs the test extra (playwright) and /usr/bin/chromium (scripts/install_test_deps.sh); the flight takes
about a minute and a half of real time.
"""

from __future__ import annotations

import argparse
import io
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402  (matplotlib's own dependency)

from cliproc import free_port, interrupt, wait_for  # noqa: E402  (the tests' helpers: one copy)
from onboard.client import VehicleClient, VehicleError  # noqa: E402
from onboard.files import write_atomic  # noqa: E402

CHROMIUM = Path("/usr/bin/chromium")
BIN = Path(sys.executable).parent
#: the browser's window (CSS px); pictures are scaled down from it
VIEWPORT = {"width": 1280, "height": 720}
#: Chromium without a GPU, with nothing reaching outside
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def wait_http(url: str, proc: subprocess.Popen, timeout_s: float) -> None:
    import httpx

    def up():
        if proc.poll() is not None:
            raise SystemExit(f"error: {' '.join(proc.args[:2])} exited early ({proc.returncode})")
        try:
            httpx.get(url, timeout=1.0)
            return True
        except httpx.TransportError:
            return False
    wait_for(up, timeout_s, url)


class Strip:
    """The pictures taken so far, written into ``out`` as NAME.png (scaled, palette PNG)."""

    def __init__(self, out: Path, width: int, height: int):
        self.out, self.size = out, (width, height)
        self.files: list[Path] = []
        out.mkdir(parents=True, exist_ok=True)

    def shot(self, page, name: str, settle_ms: int = 2500) -> None:
        page.wait_for_timeout(settle_ms)  # the camera glides to the view, the page renders it
        png = page.screenshot()
        img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        img = cv2.resize(img, self.size, interpolation=cv2.INTER_AREA)
        pal = Image.fromarray(img[:, :, ::-1]).quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        buf = io.BytesIO()
        pal.save(buf, format="PNG", optimize=True)
        path = self.out / f"{name}.png"
        write_atomic(path, buf.getvalue())
        self.files.append(path)
        print(f"{path.relative_to(REPO) if path.is_relative_to(REPO) else path}: {len(buf.getvalue()) // 1024} KiB",
              flush=True)


#: the page's options: render at 0.7 of the window's pixels (viser's `fixedDpr`), about what the pictures keep;
#: software WebGL then keeps up with the flight on a loaded machine
PAGE_OPTIONS = "?fixedDpr=0.7"


def view(page, mode: str) -> None:
    page.get_by_role("button", name=mode, exact=True).click()
    page.mouse.move(VIEWPORT["width"] // 2, VIEWPORT["height"] - 5)  # off the button: no hint in the picture


def spawn(args: list[str], out: Path) -> subprocess.Popen:
    """Start a command with its output in ``out`` (said in the error when it fails)."""
    with open(out, "w") as f:
        return subprocess.Popen(args, stdout=f, stderr=subprocess.STDOUT)


def record_demo(page, strip: Strip, sdir: Path, fault_rotor: int, seed: int) -> Path:
    """Fly the demo, photographing its dashboard; the runner's log."""
    api_port, page_port = free_port(), free_port()
    sdir.mkdir(parents=True, exist_ok=True)
    demo = spawn([str(BIN / "ftground"), "demo", "--exit-after-landing", "--fault-rotor", str(fault_rotor),
                  "--seed", str(seed), "--api-port", str(api_port), "--port", str(page_port), "--state-dir", str(sdir)],
                 sdir.parent / "demo.out")
    try:
        wait_http(f"http://127.0.0.1:{page_port}/", demo, 120.0)
        client = VehicleClient(f"http://127.0.0.1:{api_port}", (sdir / "api_token").read_text().strip())
        page.goto(f"http://127.0.0.1:{page_port}/{PAGE_OPTIONS}", wait_until="domcontentloaded")
        page.get_by_role("button", name="Inject failure").wait_for(timeout=120_000)

        def status():
            try:
                return client.status()
            except VehicleError:
                return None

        def leg(n: int):
            s = status()
            return s is not None and s["mission"]["state"] in ("waypoint", "landing", "landed") \
                and s["mission"]["leg"] >= n and s
        wait_for(lambda: leg(2), 180.0, "the first waypoint's leg")
        strip.shot(page, "dashboard-1-mission", settle_ms=2000)
        wait_for(lambda: leg(3), 180.0, "the last waypoint's leg (the rotor fails on it)")
        view(page, "Chase")
        wait_for(lambda: (s := status()) is not None and (s.get("fdi") or {}).get("handled_rotor"), 180.0,
                   "the failure handled")
        strip.shot(page, "dashboard-2-failure-chase", settle_ms=1500)
        wait_for(lambda: (s := status()) is not None and (s["mission"]["state"] == "landed" or (
            s["mission"]["state"] == "landing" and -s["vehicle"]["pos_ned_m"][2] < 5.0)), 240.0,
            "the landing below 5 m")
        view(page, "Top-down")
        strip.shot(page, "dashboard-3-landing-top", settle_ms=2000)
        wait_for(lambda: demo.poll() is not None, 240.0, "the demo's end after the landing")
        client.close()
    finally:
        interrupt(demo, 60.0)
    logs = sorted((sdir / "logs").glob("flight-*.mcap"))
    if not logs:
        raise SystemExit(f"error: the demo left no flight log in {sdir / 'logs'}")
    return logs[-1]


def record_replay(page, strip: Strip, log: Path) -> None:
    port = free_port()
    dash = spawn([str(BIN / "ftground"), "dashboard", "--replay", str(log), "--port", str(port)],
                 log.parent / "replay.out")
    try:
        wait_http(f"http://127.0.0.1:{port}/", dash, 120.0)
        page.goto(f"http://127.0.0.1:{port}/{PAGE_OPTIONS}", wait_until="domcontentloaded")
        page.get_by_role("button", name="Play").wait_for(timeout=120_000)
        # the failure: its event jumps the timeline there; a few seconds on, seen from behind
        page.get_by_role("button", name=re.compile(r" s\s+fault: ")).first.click()
        view(page, "Chase")
        page.get_by_role("combobox", name="Speed", exact=True).click()
        page.get_by_role("listbox").get_by_role("option", name="1x", exact=True).click()
        page.get_by_role("button", name="Play").click()
        page.wait_for_timeout(3000)
        page.get_by_role("button", name="Pause").click()
        strip.shot(page, "dashboard-4-replay-failure", settle_ms=2000)
        # played on to the touchdown, the whole flight framed
        view(page, "Mission")
        page.get_by_role("combobox", name="Speed", exact=True).click()
        page.get_by_role("listbox").get_by_role("option", name="20x", exact=True).click()
        page.get_by_role("button", name="Play").click()
        page.wait_for_function("""() => { const m = document.body.innerText.match(
                                 /t = ([0-9.]+) s of ([0-9.]+)\\.\\.([0-9.]+) s/); return !!m && m[1] === m[3]; }""",
                               timeout=180_000)
        strip.shot(page, "dashboard-5-replay-touchdown", settle_ms=3000)
    finally:
        interrupt(dash, 60.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs", help="folder for the PNG files")
    ap.add_argument("--width", type=int, default=800, help="picture width, px")
    ap.add_argument("--height", type=int, default=450, help="picture height, px")
    ap.add_argument("--fault-rotor", type=int, default=3, help="rotor (1..6) that fails in the demo")
    ap.add_argument("--seed", type=int, default=0, help="seed of the simulated world")
    args = ap.parse_args()
    if not (160 <= args.width <= 1920 and 90 <= args.height <= 1080):
        ap.error("--width must be 160..1920 px and --height 90..1080 px")
    if not CHROMIUM.exists():
        raise SystemExit(f"error: needs Debian's chromium at {CHROMIUM} (scripts/install_test_deps.sh)")
    from playwright.sync_api import sync_playwright

    t0 = time.monotonic()
    strip = Strip(args.out, args.width, args.height)
    with tempfile.TemporaryDirectory(prefix="record-dashboard-") as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        page = browser.new_page(viewport=VIEWPORT)
        page.set_default_timeout(60_000)
        try:
            log = record_demo(page, strip, Path(tmp) / "demo", args.fault_rotor, args.seed)
            record_replay(page, strip, log)
        except AssertionError as exc:  # a wait that timed out: one line, not a traceback
            raise SystemExit(f"error: {exc}") from None
        finally:
            browser.close()
    sizes = {f.name: f.stat().st_size for f in strip.files}
    print(json.dumps({"files": [str(f) for f in strip.files], "bytes": sum(sizes.values()), "sizes": sizes,
                      "seconds": round(time.monotonic() - t0, 1)}))


if __name__ == "__main__":
    main()
