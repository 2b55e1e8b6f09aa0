#!/usr/bin/env python3
"""`qpstack live` in headless Chromium, as a user drives it: starts a live
run of the UR5e's circle, opens its page, drags the tool's target ring with
DevTools mouse events, moves a weight slider, opens a second page, closes
the first, then ends the run with Ctrl-C and checks, from the run's own
timeseries.csv, that the tool reached the dropped target within 2.5 s and
1 mm. Fails on any page error or console error.

usage: live_browser_test.py QPSTACK_BINARY [--screenshot FILE.png]
"""

import argparse
import base64
import csv
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from browser_test import Browser, scene_pixels

SETTLE = 2.5  # s of controller time after the drop
TOLERANCE = 1e-3  # m, and the residual


def evaluate(browser, session, expression):
    result = browser.send("Runtime.evaluate", {"expression": expression, "returnByValue": True},
                          session=session)
    if "exceptionDetails" in result:
        raise RuntimeError("%s: %s" % (expression, result["exceptionDetails"]))
    return result.get("result", {}).get("value")


def wait_for(browser, session, expression, what, timeout=30):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = evaluate(browser, session, expression)
        if value:
            return value
        time.sleep(0.05)
    state = evaluate(browser, session, "JSON.stringify([location.href, window.qpLive && qpLive.status])")
    raise AssertionError("timed out waiting for %s (page: %s)" % (what, state))


def open_page(browser, url):
    target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for domain in ("Runtime", "Log", "Page"):
        browser.send(domain + ".enable", session=session)
    browser.send("Emulation.setDeviceMetricsOverride",
                 {"width": 1280, "height": 900, "deviceScaleFactor": 1, "mobile": False}, session=session)
    browser.send("Page.navigate", {"url": url}, session=session)
    wait_for(browser, session, "window.qpLive && qpLive.status.frames > 20", "frames on the page")
    return target, session


def mouse(browser, session, kind, x, y, buttons):
    browser.send("Input.dispatchMouseEvent", {
        "type": kind, "x": x, "y": y, "button": "left", "buttons": buttons, "clickCount": 1,
    }, session=session)


def drag(browser, session, start, offset, steps=12):
    mouse(browser, session, "mousePressed", start[0], start[1], 1)
    for k in range(1, steps + 1):
        mouse(browser, session, "mouseMoved", start[0] + offset[0] * k / steps,
              start[1] + offset[1] * k / steps, 1)
        time.sleep(0.02)
    end = (start[0] + offset[0], start[1] + offset[1])
    mouse(browser, session, "mouseReleased", end[0], end[1], 0)


def problems_in(browser, where):
    found = []
    for e in browser.events:
        method, params = e.get("method"), e.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            found.append("%s: console.%s" % (where, params["type"]))
        elif method == "Runtime.exceptionThrown":
            found.append("%s: exception %s" % (where, params["exceptionDetails"].get("text")))
    return found


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("qpstack")
    parser.add_argument("--screenshot")
    args = parser.parse_args()
    qpstack = os.path.abspath(args.qpstack)
    os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    start = time.time()
    out = tempfile.mkdtemp(prefix="qpstack-live-")
    run = subprocess.Popen([qpstack, "live", "specs/ur5e_circle.ron", "--out", out + "/run"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = run.stdout.readline()
    url = next(w for w in line.split() if w.startswith("http://"))
    profile = tempfile.mkdtemp(prefix="qpstack-browser-")
    # The page talks to the server on loopback: no network namespace here.
    browser = Browser(profile, isolate=False)
    try:
        first, a = open_page(browser, url)
        rect = evaluate(browser, a, "(() => { const r = document.getElementById('scene')"
                                    ".getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; })()")
        before = evaluate(browser, a, "qpLive.latest().targets[0]")
        ring = evaluate(browser, a, "qpLive.ring(0)")
        drag(browser, a, ring, (90, -60))
        # Held where the page last sent it (the drag sends as it goes).
        held = wait_for(browser, a, "(() => { const f = qpLive.latest(), p = qpLive.status.dropped.position;"
                                    " return f.held[0] && [0, 1, 2].every((k) => Math.abs(f.targets[0][k] / 1e4 - p[k]) < 2e-4)"
                                    " && f; })()", "the dropped target held")
        dropped = evaluate(browser, a, "qpLive.status.dropped.position")
        moved = sum((held["targets"][0][k] - before[k]) ** 2 for k in range(3)) ** 0.5 / 1e4
        assert moved > 0.02, "the drag moved the target %.4f m" % moved
        dropped_at = held["t"]
        print("  dragged the ring %.3f m to %s at t = %.2f s" % (moved, [round(x, 4) for x in dropped], dropped_at))

        # A weight slider: arm/tool's, to 10^1.5.
        evaluate(browser, a, "(() => { const s = document.getElementById('weight-0'); s.value = '1.5';"
                             " s.dispatchEvent(new Event('input')); })()")
        weight = wait_for(browser, a, "(() => { const w = qpLive.latest().weights[0];"
                                      " return Math.abs(w - Math.pow(10, 1.5)) < 1e-9 && w; })()", "the weight set")
        print("  the weight slider set arm/tool's weight to %.3f" % weight)
        # A value the controller refuses comes back refused.
        evaluate(browser, a, "qpLive.send({type: 'gain', task: 'arm/tool', value: -1})")
        wait_for(browser, a, "qpLive.status.refused.length > 0", "a refusal")

        second, b = open_page(browser, url)
        wait_for(browser, b, "qpLive.latest().clients === 2", "two pages counted")
        browser.send("Target.closeTarget", {"targetId": first})
        tick = evaluate(browser, b, "qpLive.latest().tick")
        wait_for(browser, b, "qpLive.latest().t > %f && qpLive.latest().clients === 1" % (dropped_at + SETTLE),
                 "the run going on with one page", timeout=30)
        assert evaluate(browser, b, "qpLive.latest().tick") > tick
        print("  a second page connected; with the first closed, the run went on")
        shot = base64.b64decode(browser.send("Page.captureScreenshot", {"format": "png"}, session=b)["data"])
        count, _ = scene_pixels(shot, rect)
        assert count > 0.01 * rect[2] * rect[3], "blank live canvas (%d pixels)" % count
        if args.screenshot:
            with open(args.screenshot, "wb") as f:
                f.write(shot)
        errors = evaluate(browser, b, "qpLive.status.errors")
        problems = problems_in(browser, url) + ["page error %s" % e for e in errors]
    finally:
        browser.close()
        shutil.rmtree(profile, ignore_errors=True)
        run.send_signal(signal.SIGINT)
        code = run.wait(timeout=120)
    assert code == 0, "qpstack live ended with %d: %s" % (code, run.stderr.read())

    # The controller's own record: the target as dropped, the tool on it.
    with open(os.path.join(out, "run", "timeseries.csv")) as f:
        rows = list(csv.DictReader(f))
    after = [r for r in rows if float(r["t"]) > dropped_at + SETTLE]
    assert after, "no ticks recorded after the drop"
    offsets = [abs(float(r["arm/tool/target_" + a]) - dropped[k]) for r in after for k, a in enumerate("xyz")]
    residuals = [float(r["arm/tool/residual"]) for r in after]
    if not all(math.isfinite(x) for x in offsets + residuals):
        problems.append("a recorded target or residual after the drop is not a number")
    worst_target, worst = max(offsets), max(residuals)
    if worst_target > TOLERANCE:
        problems.append("the recorded target is %.2e m from the dropped one" % worst_target)
    if worst > TOLERANCE:
        problems.append("the tool's residual %.2e after %.1f s (at most %.0e)" % (worst, SETTLE, TOLERANCE))
    print("  from timeseries.csv: %d ticks after t = %.2f s, target within %.1e m of the drop, residual at most %.1e"
          % (len(after), dropped_at + SETTLE, worst_target, worst))
    shutil.rmtree(out, ignore_errors=True)
    for p in problems:
        print("FAIL " + p, file=sys.stderr)
    print("live browser test took %.1f s" % (time.time() - start))
    print("live-browser-test: %s" % ("failed" if problems else "passed"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
