#!/usr/bin/env python3
"""Loads replay pages in headless Chromium, from disk with the network cut
off, and fails on any console error, uncaught exception, network request or
blank canvas at t = 0 and t = end. Speaks the Chrome DevTools protocol over
--remote-debugging-pipe (file descriptors 3 and 4, messages ended by NUL),
so it needs only Debian's chromium and Python's standard library.

usage: browser_test.py [--screenshots DIR] PAGE.html [PAGE.html ...]
Screenshots (PNG) of each page at t = end go to DIR as replay_<stem>.png,
where <stem> is the page's folder name.
"""

import argparse
import base64
import fcntl
import json
import os
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or "/usr/bin/chromium"
WIDTH, HEIGHT = 1280, 900
BACKGROUND = (0xFB, 0xFB, 0xFA)  # the scene canvas's background (replay.js)


class Browser:
    """One headless Chromium driven over its debugging pipe."""

    def __init__(self, profile, isolate=True):
        to_chrome_r, self.to_chrome = os.pipe()
        self.from_chrome, from_chrome_w = os.pipe()
        # Move the child's ends above 4, then dup them onto 3 and 4 in the child.
        high_r = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10)
        high_w = fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
        os.close(to_chrome_r)
        os.close(from_chrome_w)

        def child():
            os.dup2(high_r, 3)
            os.dup2(high_w, 4)

        args = [
            CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--disable-extensions", "--user-data-dir=" + profile,
            # Belt and braces beside the network namespace: no name resolves,
            # every proxied request goes nowhere.
            "--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=http://127.0.0.1:9",
            "--remote-debugging-pipe", "--window-size=%d,%d" % (WIDTH, HEIGHT), "about:blank",
        ]
        if not isolate:
            # A page served on loopback (the live viewer) is reached directly;
            # every other name still resolves nowhere.
            args[args.index("--host-resolver-rules=MAP * ~NOTFOUND")] = \
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"
        if isolate and os.geteuid() == 0 and shutil.which("unshare") and \
                subprocess.run(["unshare", "--net", "true"], capture_output=True).returncode == 0:
            args = ["unshare", "--net"] + args  # no network at all, loopback down
            self.isolated = True
        else:
            self.isolated = False
        self.proc = subprocess.Popen(args, preexec_fn=child, close_fds=False,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(high_r)
        os.close(high_w)
        self.buffer = b""
        self.next_id = 0
        self.events = []

    def send(self, method, params=None, session=None, timeout=30):
        self.next_id += 1
        message = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self.to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.time() + timeout
        while True:
            reply = self.read(deadline)
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError("%s: %s" % (method, reply["error"]))
                return reply.get("result", {})
            self.events.append(reply)

    def read(self, deadline):
        while b"\0" not in self.buffer:
            left = deadline - time.time()
            if left <= 0 or not select.select([self.from_chrome], [], [], left)[0]:
                raise TimeoutError("no answer from chromium")
            chunk = os.read(self.from_chrome, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed its pipe")
            self.buffer += chunk
        message, self.buffer = self.buffer.split(b"\0", 1)
        return json.loads(message)

    def close(self):
        try:
            self.send("Browser.close", timeout=5)
        except Exception:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def png_pixels(data):
    """(width, height, rows of RGB tuples) of an 8-bit RGB or RGBA PNG."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, header = 8, b"", None
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    width, height, depth, colour = header[:4]
    assert depth == 8 and colour in (2, 6), "unexpected PNG format"
    bpp = 3 if colour == 2 else 4
    raw = zlib.decompress(idat)
    stride = width * bpp
    rows, prev = [], bytearray(stride)
    for y in range(height):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return width, height, rows, bpp


def scene_pixels(png, rect):
    """How many pixels of the canvas `rect` (x, y, w, h) differ from the
    background, and a coarse fingerprint of the region (to tell two apart)."""
    width, height, rows, bpp = png_pixels(png)
    x0, y0 = max(0, int(rect[0])), max(0, int(rect[1]))
    x1, y1 = min(width, int(rect[0] + rect[2])), min(height, int(rect[1] + rect[3]))
    count, print_ = 0, []
    for y in range(y0, y1, 2):
        line = rows[y]
        for x in range(x0, x1, 2):
            r, g, b = line[x * bpp], line[x * bpp + 1], line[x * bpp + 2]
            if abs(r - BACKGROUND[0]) + abs(g - BACKGROUND[1]) + abs(b - BACKGROUND[2]) > 24:
                count += 1
                print_.append((x, y))
    return count * 4, hash(tuple(print_))


def check_page(browser, page, screenshots):
    """Every problem found on `page`, as text (none: it passed)."""
    problems = []
    url = "file://" + os.path.abspath(page)
    target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for domain in ("Runtime", "Log", "Network", "Page"):
        browser.send(domain + ".enable", session=session)
    browser.send("Emulation.setDeviceMetricsOverride",
                 {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False},
                 session=session)
    shots = {}
    for when in ("0", "end"):
        browser.events.clear()
        browser.send("Page.navigate", {"url": url + "#t=" + when}, session=session)
        deadline = time.time() + 30
        state = None
        while time.time() < deadline:
            result = browser.send("Runtime.evaluate", {
                "expression": "JSON.stringify({status: window.qpReplay ? window.qpReplay.status : null,"
                              " rect: (() => { const r = document.getElementById('scene').getBoundingClientRect();"
                              " return [r.x, r.y, r.width, r.height]; })(),"
                              " resources: performance.getEntriesByType('resource').map(e => e.name)})",
                "returnByValue": True}, session=session)
            value = result.get("result", {}).get("value")
            state = json.loads(value) if value else None
            if state and state["status"] and state["status"]["ready"] and \
                    (when == "0" or state["status"]["frame"] == state["status"]["frames"] - 1):
                break
            time.sleep(0.1)
        else:
            problems.append("%s#t=%s: the page never became ready (%s)" % (page, when, state))
            continue
        shot = base64.b64decode(browser.send("Page.captureScreenshot", {"format": "png"}, session=session)["data"])
        shots[when] = shot
        count, print_ = scene_pixels(shot, state["rect"])
        status = state["status"]
        where = "%s#t=%s" % (page, when)
        if status["errors"]:
            problems.append("%s: page errors %s" % (where, status["errors"]))
        if state["resources"]:
            problems.append("%s: resources loaded %s" % (where, state["resources"]))
        if count < 0.01 * state["rect"][2] * state["rect"][3] or status["nonblank"] < 1000:
            problems.append("%s: blank canvas (%d pixels drawn in the screenshot, %d by the page)"
                            % (where, count, status["nonblank"]))
        shots[when + "_print"] = print_
        if status.get("phases"):
            if not status.get("phase"):
                problems.append("%s: a program's page shows no phase" % where)
            shots[when + "_phase"] = status.get("phase")
        for e in browser.events:
            method, params = e.get("method"), e.get("params", {})
            if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                problems.append("%s: console.%s %s" % (where, params["type"],
                                [a.get("value", a.get("description")) for a in params.get("args", [])]))
            elif method == "Runtime.exceptionThrown":
                problems.append("%s: exception %s" % (where, params["exceptionDetails"].get("text")))
            elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
                problems.append("%s: %s" % (where, params["entry"].get("text")))
            elif method == "Network.requestWillBeSent":
                requested = params["request"]["url"]
                if requested.split("#")[0] != url:
                    problems.append("%s: network request %s" % (where, requested))
        print("  %s: %d pixels drawn, %d frames, %d page errors%s"
              % (where, count, status["frames"], len(status["errors"]),
                 ", phase %s" % status["phase"] if status.get("phase") else ""))
    if shots.get("0_phase") and shots.get("0_phase") == shots.get("end_phase"):
        problems.append("%s: the phase at t = end is the phase at t = 0 (%s)" % (page, shots["0_phase"]))
    if "0_print" in shots and "end_print" in shots and shots["0_print"] == shots["end_print"]:
        problems.append("%s: the scene at t = end is the scene at t = 0" % page)
    if screenshots and "end" in shots:
        os.makedirs(screenshots, exist_ok=True)
        name = os.path.basename(os.path.dirname(os.path.abspath(page)))
        with open(os.path.join(screenshots, "replay_%s.png" % name), "wb") as f:
            f.write(shots["end"])
    browser.send("Target.closeTarget", {"targetId": target})
    return problems


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--screenshots")
    parser.add_argument("pages", nargs="+")
    args = parser.parse_args()
    start = time.time()
    profile = tempfile.mkdtemp(prefix="qpstack-browser-")
    browser = Browser(profile)
    problems = []
    try:
        print("chromium %s, network %s" % (browser.send("Browser.getVersion")["product"],
              "namespace without interfaces" if browser.isolated else "blocked by flags"))
        for page in args.pages:
            problems += check_page(browser, page, args.screenshots)
    finally:
        browser.close()
        shutil.rmtree(profile, ignore_errors=True)
    for p in problems:
        print("FAIL " + p, file=sys.stderr)
    passed = len(args.pages) - len({p.split("#")[0].split(":")[0] for p in problems})
    print("browser test took %.1f s" % (time.time() - start))
    print("browser-test: %d passed, %d failed" % (passed, len(args.pages) - passed))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
