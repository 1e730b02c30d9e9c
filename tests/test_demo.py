"""End-to-end test of the main job: `cotiming demo --mission all` flies the three paper
missions on the real binaries (cotiming-sitl and three `cotiming daemon`s on loopback UDP,
the demo as their ground station) and writes its report. Checked from the report's JSON: every
UAV arrived within 1.0 s of its agreed time and inside its window; every figure exists and is
well-formed SVG; the tlogs and GeoJSON are readable; no process is left running, also after a
Ctrl-C. The page is opened in headless Chromium (Debian's `chromium`, which .ci/run installs)
and a screenshot shows the figures rendered; the test says so plainly when it skips that.

Run: python3 tests/test_demo.py (after `cargo build --release`); tests/run does both.
"""

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import unittest
import xml.etree.ElementTree as ET
import zlib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import COTIMING, load_dialect  # noqa: E402

mav = load_dialect()
from pymavlink import mavutil  # noqa: E402

TOLERANCE_S = 1.0
FIGURES = ("map.svg", "range.svg", "cf.svg")


def ours(path, but=()):
    """Processes whose command line names `path` (what the demo started for that run), other
    than the pids in `but`."""
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid() or int(pid) in but:
            continue
        try:
            with open("/proc/%s/cmdline" % pid, "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode(errors="replace")
            with open("/proc/%s/stat" % pid) as fh:
                if fh.read().split(")")[-1].split()[0] == "Z":
                    continue
        except OSError:
            continue
        if path in cmd and "cotiming" in cmd:
            found.append((int(pid), cmd))
    return found


def png_size_and_colours(path):
    """(width, height, distinct colours in a sample of rows) of an 8-bit RGB(A) PNG."""
    with open(path, "rb") as fh:
        data = fh.read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w = 8, b"", 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    bpp = {2: 3, 6: 4}.get(ctype)
    if depth != 8 or bpp is None:
        return w, h, None
    raw = zlib.decompress(idat)
    stride = w * bpp + 1
    colours = set()
    prev = bytearray(w * bpp)
    for y in range(h):
        line = bytearray(raw[y * stride + 1:(y + 1) * stride])
        f = raw[y * stride]
        for i in range(len(line)):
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
        prev = line
        if y % 25 == 0:
            colours.update(bytes(line[x:x + 3]) for x in range(0, len(line), bpp))
    return w, h, len(colours)


class Demo(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.out = tempfile.mkdtemp(prefix="cotiming-demo-")
        t0 = time.time()
        cls.run_ = subprocess.run([COTIMING, "demo", "--mission", "all", "--out", cls.out],
                                  capture_output=True, text=True, timeout=300)
        cls.wall = time.time() - t0
        print("cotiming demo --mission all: exit %d in %.1f s of wall time" % (cls.run_.returncode, cls.wall))
        print(cls.run_.stdout)
        sys.stdout.flush()

    @classmethod
    def tearDownClass(cls):
        if os.environ.get("COTIMING_DEMO_KEEP"):
            print("report kept in", cls.out)
        else:
            shutil.rmtree(cls.out, True)

    def test_every_uav_arrived_on_time_inside_its_window(self):
        self.assertEqual(self.run_.returncode, 0, self.run_.stderr[-3000:])
        with open(os.path.join(self.out, "report.json")) as fh:
            rep = json.load(fh)
        names = [m["name"] for m in rep["missions"]]
        self.assertEqual(names, ["simultaneous", "tight", "loose"])
        for m in rep["missions"]:
            self.assertTrue(m["ok"], m)
            self.assertIsNone(m["failure"])
            self.assertGreater(m["team_frames"], 0)
            self.assertEqual([u["id"] for u in m["uavs"]], [1, 2, 3])
            for u in m["uavs"]:
                label = "%s UAV %d" % (m["name"], u["id"])
                self.assertTrue(u["arrived"], label)
                w0, w1 = u["window_s"]
                self.assertTrue(w0 - 1e-3 <= u["agreed_s"] <= w1 + 1e-3, label)
                self.assertLessEqual(abs(u["achieved_s"] - u["agreed_s"]), TOLERANCE_S, label)
                self.assertTrue(w0 - TOLERANCE_S <= u["achieved_s"] <= w1 + TOLERANCE_S, label)
                self.assertLess(u["closest_m"], 30.0, label)
                self.assertGreater(u["length_m"], 1000.0, label)
                self.assertGreater(u["exposure"], 0.0, label)
                self.assertGreater(u["team_bytes"], 0, label)
        # The table printed is the report's.
        for m in rep["missions"]:
            self.assertIn("%s: every UAV arrived on time" % m["name"], self.run_.stdout)
        self.assertIn("report.html", self.run_.stdout)

    def test_figures_page_logs_and_geojson(self):
        self.assertEqual(self.run_.returncode, 0, self.run_.stderr[-3000:])
        with open(os.path.join(self.out, "report.html")) as fh:
            page = fh.read()
        self.assertEqual(page.count("<svg"), 9)
        for name in ("simultaneous", "tight", "loose"):
            d = os.path.join(self.out, name)
            for fig in FIGURES:
                root = ET.parse(os.path.join(d, fig)).getroot()
                self.assertEqual(root.tag, "{http://www.w3.org/2000/svg}svg", fig)
                self.assertGreater(len(list(root.iter())), 50, "%s/%s is nearly empty" % (name, fig))
            with open(os.path.join(d, "mission.geojson")) as fh:
                g = json.load(fh)
            kinds = [f["properties"]["kind"] for f in g["features"]]
            self.assertEqual(kinds.count("threat"), 33)
            self.assertEqual(kinds.count("track"), 3)
            self.assertEqual(kinds.count("route"), 3)
            # Every link's tlog: the demo's three GCS links, the team link as the monitor heard
            # it, and each daemon's own; readable by pymavlink.
            logs = ["gcs-uav%d.tlog" % i for i in (1, 2, 3)] + ["team.tlog"] + \
                   ["uav%d/uav%d.tlog" % (i, i) for i in (1, 2, 3)]
            for log in logs:
                m = mavutil.mavlink_connection(os.path.join(d, log), dialect="cotiming")
                types = set()
                while True:
                    msg = m.recv_match()
                    if msg is None:
                        break
                    types.add(msg.get_type())
                m.close()
                want = "COOP_FUNCTION" if log == "team.tlog" else "COOP_STATUS"
                self.assertIn(want, types, "%s/%s" % (name, log))

    def test_no_process_left(self):
        self.assertEqual(ours(self.out), [])

    def test_the_page_renders_in_chromium(self):
        self.assertEqual(self.run_.returncode, 0, self.run_.stderr[-3000:])
        chromium = shutil.which("chromium") or shutil.which("chromium-browser")
        if chromium is None:
            print("SKIPPED: no chromium here (Debian: apt-get install chromium); the page was not rendered")
            self.skipTest("chromium is not installed")
        shot = os.path.join(self.out, "report.png")
        subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                        "--window-size=1000,2600", "--screenshot=" + shot,
                        "file://" + os.path.join(self.out, "report.html")],
                       capture_output=True, timeout=120)
        self.assertTrue(os.path.exists(shot), "chromium wrote no screenshot")
        w, h, colours = png_size_and_colours(shot)
        print("chromium screenshot: %dx%d, %s colours in sampled rows" % (w, h, colours))
        self.assertEqual((w, h), (1000, 2600))
        # A page of text alone has a handful of greys; the figures bring the UAVs' colours.
        self.assertTrue(colours is None or colours > 30, "the figures did not render")
        keep = os.environ.get("COTIMING_SCREENSHOT")
        if keep:
            shutil.copy(shot, keep)


class Stops(unittest.TestCase):
    def test_ctrl_c_stops_every_process(self):
        out = tempfile.mkdtemp(prefix="cotiming-demo-int-")
        try:
            p = subprocess.Popen([COTIMING, "demo", "--mission", "loose", "--speedup", "2", "--out", out],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            deadline = time.time() + 30
            while time.time() < deadline and len(ours(out, [p.pid])) < 4:
                time.sleep(0.2)
            self.assertEqual(len(ours(out, [p.pid])), 4, "the simulator and three daemons run")
            time.sleep(2.0)
            p.send_signal(signal.SIGINT)
            _, err = p.communicate(timeout=30)
            self.assertEqual(p.returncode, 130, err[-2000:])
            self.assertIn("interrupted", err)
            self.assertEqual(ours(out), [])
        finally:
            shutil.rmtree(out, True)

    def test_bad_options_exit_2(self):
        for args, want in ((["--speedup", "0"], "speedup"), (["--wind", "storm"], "storm"),
                           (["--mission", "nope"], "nope"), (["--out", "/proc/no/such/dir"], "/proc/no/such/dir")):
            r = subprocess.run([COTIMING, "demo"] + args, capture_output=True, text=True, timeout=60)
            self.assertEqual(r.returncode, 2, "%s: %s" % (args, r.stderr))
            self.assertIn(want, r.stderr, args)
            self.assertNotIn("panicked", r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
