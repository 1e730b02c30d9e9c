"""pymavlink scripted tests of `cotiming daemon` flying one UAV on cotiming-sitl, driven only
over MAVLink as a GCS would: upload a mission and a fence, set COOP_* parameters on component
191, start the mission, and judge the arrival from the vehicle's own telemetry.

Run: python3 tests/test_daemon.py (after `cargo build --release`); tests/run does both.
"""

import contextlib
import json
import math
import os
import re
import sys
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import (  # noqa: E402
    COTIMING, Daemon, Sitl, connect, drain, free_base_port, load_dialect, set_param, items, start_mission, upload,
    wait_for, write,
)

mav = load_dialect()

from pymavlink import mavutil  # noqa: E402

ORIGIN = (40.2338, -111.6585)
COMPANION = (1, 191)
# The target, about 2 km north and 2 km east of the vehicle's start at the origin.
TARGET = (40.2518, -111.6350)

R_EARTH = 6378137.0


def geo(n, e):
    """Latitude, longitude of a local north/east point (equirectangular, centimetres here)."""
    lat = ORIGIN[0] + math.degrees(n / R_EARTH)
    lon = ORIGIN[1] + math.degrees(e / (R_EARTH * math.cos(math.radians(ORIGIN[0]))))
    return lat, lon


# The target, about 2.1 km north and 2.1 km east of the vehicle's start at the origin.
TARGET_NE = (2100.0, 2100.0)
TARGET = geo(*TARGET_NE)


def mission_to(target_ne):
    return """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t40.2338\t-111.6585\t1387.0\t1
1\t0\t3\t16\t0\t0\t0\t0\t%.7f\t%.7f\t100.0\t1
""" % geo(*target_ne)


MISSION = mission_to(TARGET_NE)
# A shorter one (about 1.4 km, through the same field), for the flights in real time.
SHORT_TARGET_NE = (1000.0, 1000.0)

# A field of radar threats (north, east, keep-out radius) between start and target.
THREATS = [
    (500, 300, 80), (400, 1200, 80), (900, 700, 80), (1300, 150, 80), (1200, 1500, 80),
    (700, 2000, 80), (1700, 1000, 80), (1550, 2400, 80), (2200, 500, 80), (2500, 1500, 80),
]


# The operating area: an inclusion polygon (a rectangle round the field).
AREA = [(-400, -400), (-400, 2800), (2900, 2800), (2900, -400)]


def fence_text(threats):
    lines = ["QGC WPL 110"]
    for n, e in AREA:
        lat, lon = geo(n, e)
        lines.append("%d\t0\t0\t5001\t%d\t0\t0\t0\t%.7f\t%.7f\t0\t1" % (len(lines) - 1, len(AREA), lat, lon))
    for n, e, r in threats:
        lat, lon = geo(n, e)
        lines.append("%d\t0\t0\t5004\t%g\t0\t0\t0\t%.7f\t%.7f\t0\t1" % (len(lines) - 1, r, lat, lon))
    return "\n".join(lines) + "\n"


FENCE = fence_text(THREATS)



def local(lat, lon):
    """North, east (m) from the origin; equirectangular is good to centimetres over 3 km."""
    n = math.radians(lat - ORIGIN[0]) * R_EARTH
    e = math.radians(lon - ORIGIN[1]) * R_EARTH * math.cos(math.radians(ORIGIN[0]))
    return n, e


class Flight:
    """Watches a flight from the GCS: the daemon's COOP_STATUS and STATUSTEXT, and the closest
    approach to the target from GLOBAL_POSITION_INT (interpolated between samples)."""

    def __init__(self, gcs, target=TARGET):
        self.gcs = gcs
        self.target = local(*target)
        self.status = None
        self.texts = []
        self.prev = None
        self.closest = (float("inf"), None)
        self.track = []
        self.boot = 0.0
        self.last_heartbeat = 0.0

    def step(self, timeout=1.0):
        # A GCS keeps sending its heartbeat, or the autopilot forgets it as a peer.
        if time.time() - self.last_heartbeat >= 1.0:
            self.last_heartbeat = time.time()
            self.gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = self.gcs.recv_match(type=["GLOBAL_POSITION_INT", "COOP_STATUS", "STATUSTEXT"], blocking=True, timeout=timeout)
        if m is None:
            return None
        t = m.get_type()
        if t == "COOP_STATUS":
            self.status = m
        elif t == "STATUSTEXT":
            # MAVLink 2 long texts come in 50-byte chunks with a common id.
            if m.id != 0 and m.chunk_seq > 0 and self.texts:
                self.texts[-1] += m.text
            else:
                self.texts.append(m.text)
        elif m.get_srcSystem() == 1:
            self.boot = m.time_boot_ms / 1000.0
            n, e = local(m.lat * 1e-7, m.lon * 1e-7)
            vn, ve = m.vx / 100.0, m.vy / 100.0
            self.track.append((self.boot, n, e))
            dn, de = n - self.target[0], e - self.target[1]
            if self.prev is not None:
                # Closest approach on the straight segment from the previous sample.
                pt, pn, pe, pvn, pve = self.prev
                en, ee = pn - self.target[0], pe - self.target[1]
                vv = pvn * pvn + pve * pve
                dt = 0.0 if vv == 0 else max(0.0, min(self.boot - pt, -(en * pvn + ee * pve) / vv))
                d = math.hypot(en + pvn * dt, ee + pve * dt)
                if d < self.closest[0]:
                    self.closest = (d, pt + dt)
            self.prev = (self.boot, n, e, vn, ve)
        return m

    def until(self, cond, timeout):
        deadline = time.time() + timeout
        while time.time() < deadline:
            self.step(timeout=min(1.0, max(0.01, deadline - time.time())))
            if cond(self):
                return True
        return False

    def state(self):
        return None if self.status is None else self.status.state

    def planned_arrival(self):
        return self.status.arrival_boot_ms / 1000.0


# MISSION_START goes at this simulated time (ms), or later: at speedup 20 the uploads
# before it take more than 10 simulated seconds, so that flight starts later.
START_MS = 10_000

PARAMS = {"COOP_V_MIN": 20.0, "COOP_V_MAX": 28.0, "COOP_TURN_RATE": 8.0}


def cpu_seconds(pid):
    """User + system CPU time of a process (s), from /proc."""
    with open("/proc/%d/stat" % pid) as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def fly_mission(testcase, speedup, extra=(), fence=FENCE, during=None, result=None, link=None, target_ne=TARGET_NE,
                start_ms=lambda: START_MS, daemon_config="", key=None):
    """Uploads, starts and follows the mission to its end; returns (flight, daemon output).
    `result` (a dict), if given, gets the daemon's CPU use in flight and its tlog path.
    `start_ms()` gives the simulated time (ms) from which MISSION_START may go; the
    flight's `start_ms` is when it went (the vehicle's time in the SYSTEM_TIME before it).
    `link(sitl)`, if given, opens the daemon's autopilot link: a context manager with the
    daemon's `endpoint` (default: udpout straight to the SITL). `daemon_config` is added to
    the daemon's configuration; with `key` the ground station signs with it."""
    wall_per_sim = 1.0 / speedup
    with Sitl(speedup=str(speedup), extra=extra) as sitl, (link(sitl) if link else contextlib.nullcontext()) as bridge:
        d = Daemon(sitl, params=PARAMS, autopilot=bridge.endpoint if bridge else None, extra_config=daemon_config).start()
        try:
            gcs = connect(sitl.port(1), key=key)
            # The daemon is on the link once its heartbeat comes through the autopilot.
            heard = wait_for(gcs, "HEARTBEAT", lambda m: (m.get_srcSystem(), m.get_srcComponent()) == COMPANION, timeout=10)
            testcase.assertIsNotNone(heard, "the daemon's heartbeat through the autopilot:\n" + d.output())
            testcase.assertEqual(upload(gcs, items(mission_to(target_ne)), mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_ACCEPTED)
            testcase.assertEqual(upload(gcs, items(fence, True), mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_ACCEPTED)
            pv = set_param(gcs, "COOP_KAPPA", 0.9)
            testcase.assertIsNotNone(pv)
            testcase.assertAlmostEqual(pv.param_value, 0.9, places=6)
            # Start at the same simulated time whatever the speedup, so runs compare.
            not_before = start_ms()
            deadline = time.time() + 30 + not_before / 1000.0 / speedup
            st = None
            while st is None and time.time() < deadline:
                # A GCS keeps sending its heartbeat, or the autopilot forgets it as a peer (30 s).
                gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                st = wait_for(gcs, "SYSTEM_TIME", lambda m: m.time_boot_ms >= not_before, timeout=1.0)
            testcase.assertIsNotNone(st, "no SYSTEM_TIME at or after %d ms" % not_before)
            ack = start_mission(gcs)
            testcase.assertIsNotNone(ack)
            testcase.assertEqual(ack.result, mav.MAV_RESULT_ACCEPTED)
            f = Flight(gcs, target=geo(*target_ne))
            f.start_ms = st.time_boot_ms
            testcase.assertTrue(f.until(lambda f: f.state() == mav.COOP_STATE_FLYING, 10), d.output())
            cpu0, wall0 = cpu_seconds(d.proc.pid), time.time()
            if during is not None:
                during(f, sitl, d)
            done = f.until(lambda f: f.state() in (mav.COOP_STATE_ARRIVED, mav.COOP_STATE_MISSED), 400 * wall_per_sim + 60)
            if result is not None and during is None:
                result["cpu"] = (cpu_seconds(d.proc.pid) - cpu0) / (time.time() - wall0)
                result["tlog"] = os.path.join(d.workdir, "uav1.tlog")
            testcase.assertTrue(done, "no arrival by %.1f s (last status %s): %s\n%s" % (f.boot, f.status, f.texts[-5:], d.output()[-3000:]))
            # A little more telemetry so the closest approach is bracketed.
            f.until(lambda f: False, 2 * wall_per_sim + 0.5)
            return f, d.output()
        finally:
            d.stop()


def check_arrival(testcase, f, label):
    dist, t = f.closest
    err = t - f.planned_arrival()
    print("%s: planned arrival %.2f s, closest approach %.1f m at %.2f s: error %+.2f s; daemon says %s"
          % (label, f.planned_arrival(), dist, t, err, [x for x in f.texts if x.startswith("arrived")]))
    sys.stdout.flush()
    testcase.assertEqual(f.state(), mav.COOP_STATE_ARRIVED)
    testcase.assertLess(dist, 30.0, "outside the acceptance radius")
    testcase.assertLess(abs(err), 1.0, "arrival %.2f s off the plan" % err)
    return err


WIND = ["--wind", "0,5", "--turbulence", "light", "--seed", "3"]


class Arrival(unittest.TestCase):
    def test_calm_speedup_20(self):
        r = {}
        f, _ = fly_mission(self, 20, result=r)
        check_arrival(self, f, "calm, speedup 20")
        print("daemon CPU in flight at speedup 20: %.1f%% of a core (whole process)" % (100 * r["cpu"]))
        # The tlog is standard: pymavlink reads it back, both directions of the link in it.
        log = mavutil.mavlink_connection(r["tlog"], dialect="cotiming")
        kinds = {}
        start, first_setpoint = None, None
        while True:
            m = log.recv_match()
            if m is None:
                break
            kinds[m.get_type()] = kinds.get(m.get_type(), 0) + 1
            if m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_MISSION_START and first_setpoint is None:
                start = m._timestamp
            if (m.get_type() == "COMMAND_INT" and m.command == mav.MAV_CMD_GUIDED_CHANGE_HEADING
                    and first_setpoint is None and start is not None):
                first_setpoint = m._timestamp
        latency = (first_setpoint - start) * 1e3
        print("MISSION_START to first setpoint (daemon tlog): %.1f ms" % latency)
        self.assertLess(latency, 50.0)  # the README's target (measured 3.8 ms; the bench times it too)
        self.assertGreater(kinds.get("COMMAND_INT", 0), 100)
        self.assertGreater(kinds.get("GLOBAL_POSITION_INT", 0), 100)
        self.assertGreater(kinds.get("COOP_STATUS", 0), 10)

    def test_wind_and_turbulence_speedup_20(self):
        f, _ = fly_mission(self, 20, extra=WIND)
        check_arrival(self, f, "wind 5 m/s + light turbulence, speedup 20")

    def test_speedup_1_flies_like_speedup_20(self):
        """Calm and windy, in real time (run side by side, they are independent), each against
        the same case at speedup 20; on the shorter mission, to keep the test command short.
        Each real-time flight starts at the simulated time its speedup-20 twin started (the
        uploads take longer than START_MS there), so both plan from the same state and must
        agree on the arrival, not only on how well they keep it."""
        results, fast = {}, {}
        started = {k: threading.Event() for k in ("calm", "wind")}

        def start_ms(key):
            def wait():
                self.assertTrue(started[key].wait(120), "the speedup-20 %s flight never started" % key)
                return fast[key + " start"]
            return wait

        def run(key, speedup, extra):
            try:
                f, _ = fly_mission(self, speedup, extra=extra, target_ne=SHORT_TARGET_NE, start_ms=start_ms(key))
                results[key] = (check_arrival(self, f, "%s, speedup %d" % (key, speedup)), f.planned_arrival(), f.start_ms)
            except BaseException as e:  # noqa: B902 - re-raised in the test's thread
                results[key] = e

        threads = [threading.Thread(target=run, args=(k, 1, x)) for k, x in (("calm", ()), ("wind", WIND))]
        for t in threads:
            t.start()
        for k, x in (("calm", ()), ("wind", WIND)):
            try:
                f, _ = fly_mission(self, 20, extra=x, target_ne=SHORT_TARGET_NE)
                fast[k + " start"] = f.start_ms
            finally:
                started[k].set()  # a failed twin lets the real-time flight go on and end
            fast[k] = (check_arrival(self, f, "%s, speedup 20" % k), f.planned_arrival(), f.start_ms)
        for t in threads:
            t.join()
        for k in ("calm", "wind"):
            if isinstance(results[k], BaseException):
                raise results[k]
            (e1, a1, s1), (e20, a20, s20) = results[k], fast[k]
            print("%s: started at %.2f / %.2f s, planned arrival %.2f / %.2f s, arrival error %+.2f / %+.2f s "
                  "(speedup 1 / 20)" % (k, s1 / 1000.0, s20 / 1000.0, a1, a20, e1, e20))
            self.assertLess(abs(e1 - e20), 0.5)
            # The same state at the start gives the same plan, whatever the speedup.
            self.assertLess(abs(a1 - a20), 1.0, "%s: the plans differ" % k)


def geojson_track(d):
    """The planned trajectory from the daemon's GeoJSON file, as local (north, east) points."""
    with open(os.path.join(d.workdir, "uav1.geojson")) as fh:
        doc = json.load(fh)
    for feat in doc["features"]:
        if feat["properties"]["kind"] == "trajectory":
            return [local(lat, lon) for lon, lat in feat["geometry"]["coordinates"]], feat["properties"]
    return None, None


class Replanning(unittest.TestCase):
    def test_popup_threat_gets_a_new_plan_that_avoids_it(self):
        popup = {}

        def during(f, sitl, d):
            # A quarter of the way, a threat appears on the planned path ahead.
            track, props = geojson_track(d)
            self.assertIsNotNone(track)
            f.until(lambda f: f.boot >= f.planned_arrival() - 0.7 * (props["arrival_unix_s"] - props["t0_unix_s"]), 60)
            n, e = track[int(0.6 * len(track))]
            popup["centre"] = (n, e)
            popup["plan"] = f.status.plan_id
            popup["arrival"] = f.planned_arrival()
            ack = upload(f.gcs, items(fence_text(THREATS + [(n, e, 120)]), True), mav.MAV_MISSION_TYPE_FENCE)
            self.assertEqual(ack.type, mav.MAV_MISSION_ACCEPTED)
            self.assertTrue(f.until(lambda f: f.status.plan_id > popup["plan"], 30), f.texts[-4:])
            new_track, _ = geojson_track(d)
            clearance = min(math.hypot(a - n, b - e) for a, b in new_track)
            popup["planned_clearance"] = clearance
            self.assertGreater(clearance, 120.0, "the new plan passes %.0f m from the pop-up centre" % clearance)

        f, out = fly_mission(self, 20, during=during)
        n, e = popup["centre"]
        flown = min(math.hypot(a - n, b - e) for _, a, b in f.track if _ > 0)
        print("pop-up threat r=120 m: new plan passes %.0f m from it, the aircraft %.0f m"
              % (popup["planned_clearance"], flown))
        self.assertGreater(flown, 120.0, "%s\n%s" % (f.texts, out[-3000:]))
        self.assertTrue(any(t.startswith("replanned") for t in f.texts), f.texts)
        print("daemon said: %s" % [t for t in f.texts if t.startswith(("replanned", "cannot"))])
        # A re-plan is a new agreement (of a team of one): the arrival is the best from where
        # the aircraft is, not the old one at any price.
        print("pop-up re-plan arrives %+.2f s from the first plan's time" % (f.planned_arrival() - popup["arrival"]))
        check_arrival(self, f, "pop-up threat, speedup 20")


class BadInput(unittest.TestCase):
    def test_bad_parameters_items_and_fences_keep_the_last_good_plan(self):
        with Sitl(speedup="10") as sitl:
            d = Daemon(sitl, params=dict(PARAMS, COOP_KAPPA=0.9)).start()
            try:
                gcs = connect(sitl.port(1))
                # Parameters: NaN, out of range, fractional count, unknown: refused, the old
                # value echoed, a STATUSTEXT saying why.
                for name, value, old in [("COOP_V_MIN", float("nan"), 20.0), ("COOP_KAPPA", 1.5, 0.9),
                                         ("COOP_K", 2.5, 10.0), ("COOP_V_MIN", 29.0, 20.0)]:
                    pv = set_param(gcs, name, value)
                    self.assertIsNotNone(pv, name)
                    self.assertAlmostEqual(pv.param_value, old, places=6, msg=name)
                    st = wait_for(gcs, "STATUSTEXT", lambda m: "refused" in m.text, timeout=5)
                    self.assertIsNotNone(st, name)
                # The whole table, on request, from the companion.
                drain(gcs)
                gcs.mav.param_request_list_send(COMPANION[0], COMPANION[1])
                names = set()
                deadline = time.time() + 5
                while time.time() < deadline and len(names) < 14:
                    pv = wait_for(gcs, "PARAM_VALUE", lambda m: m.param_id.startswith("COOP_"), timeout=1)
                    if pv is not None:
                        self.assertEqual(pv.param_count, 14)
                        names.add(pv.param_id)
                self.assertEqual(len(names), 14, names)
                self.assertIn("COOP_MARGIN", names)
                # Starting before there is a mission: refused with a reason.
                ack = start_mission(gcs, timeout=5)
                self.assertIn(ack.result, (mav.MAV_RESULT_DENIED, mav.MAV_RESULT_TEMPORARILY_REJECTED))
                # Unknown commands to the companion: UNSUPPORTED, not silence.
                drain(gcs)
                gcs.mav.command_long_send(1, 191, mav.MAV_CMD_DO_SET_SERVO, 0, 1, 1500, 0, 0, 0, 0, 0)
                ack = wait_for(gcs, "COMMAND_ACK", lambda a: a.command == mav.MAV_CMD_DO_SET_SERVO, timeout=5)
                self.assertEqual(ack.result, mav.MAV_RESULT_UNSUPPORTED)
                # A good mission, flown.
                self.assertEqual(upload(gcs, items(MISSION), mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_ACCEPTED)
                self.assertEqual(upload(gcs, items(FENCE, True), mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_ACCEPTED)
                self.assertEqual(start_mission(gcs).result, mav.MAV_RESULT_ACCEPTED)
                f = Flight(gcs)
                self.assertTrue(f.until(lambda f: f.state() == mav.COOP_STATE_FLYING, 10))
                plan = f.status.plan_id
                # A fence that encloses the target: a clear error, the plan kept.
                bad = fence_text(THREATS + [(TARGET_NE[0] + 50, TARGET_NE[1], 200)])
                self.assertEqual(upload(gcs, items(bad, True), mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_ACCEPTED)
                self.assertTrue(f.until(lambda f: any("encloses the target" in t for t in f.texts), 10), f.texts)
                # A mission with no waypoint (only a speed change): refused by the daemon.
                nowp = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.2338\t-111.6585\t1387.0\t1\n1\t0\t3\t178\t0\t22\t-1\t0\t0\t0\t0\t1\n"
                self.assertEqual(upload(gcs, items(nowp), mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_ACCEPTED)
                self.assertTrue(f.until(lambda f: any("no NAV_WAYPOINT" in t for t in f.texts), 10), f.texts)
                # A waypoint with no position (latitude and longitude 0): refused by the daemon.
                nopos = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.2338\t-111.6585\t1387.0\t1\n1\t0\t3\t16\t0\t0\t0\t0\t0\t0\t100\t1\n"
                self.assertEqual(upload(gcs, items(nopos), mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_ACCEPTED)
                self.assertTrue(f.until(lambda f: any("has no position" in t for t in f.texts), 10), f.texts)
                # An item the autopilot does not know: refused at upload, nothing changes.
                unknown = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.2338\t-111.6585\t1387.0\t1\n1\t0\t3\t31999\t0\t0\t0\t0\t40.24\t-111.65\t100\t1\n"
                ack = upload(gcs, items(unknown), mav.MAV_MISSION_TYPE_MISSION)
                self.assertNotEqual(ack.type, mav.MAV_MISSION_ACCEPTED)
                f.until(lambda f: False, 2)
                self.assertEqual(f.state(), mav.COOP_STATE_FLYING)
                self.assertEqual(f.status.plan_id, plan, "the last good plan is still flown")
                self.assertTrue(any("keeping the current plan" in t for t in f.texts), f.texts)
            finally:
                d.stop()
            self.assertNotIn("panicked", d.output())


class Restart(unittest.TestCase):
    def test_killed_daemon_resumes_the_mission_on_restart(self):
        def during(f, sitl, d):
            f.until(lambda f: f.boot >= f.planned_arrival() - 100, 60)
            goal = f.planned_arrival()
            d.kill()
            f.until(lambda f: False, 0.5)  # 10 s of flight with nobody in charge
            d.start()
            self.assertTrue(f.until(lambda f: any(t.startswith("resuming") for t in f.texts), 20), f.texts)
            self.assertTrue(f.until(lambda f: f.state() == mav.COOP_STATE_FLYING and abs(f.planned_arrival() - goal) < 0.01, 30),
                            "resumed plan arrives at %.2f, the mission said %.2f" % (f.planned_arrival(), goal))
            # The value set from the GCS before the crash survived it (params_file).
            drain(f.gcs)
            f.gcs.mav.param_request_read_send(COMPANION[0], COMPANION[1], b"COOP_KAPPA", -1)
            pv = wait_for(f.gcs, "PARAM_VALUE", lambda m: m.param_id == "COOP_KAPPA", timeout=5)
            self.assertIsNotNone(pv)
            self.assertAlmostEqual(pv.param_value, 0.9, places=6)

        f, out = fly_mission(self, 20, during=during)
        check_arrival(self, f, "daemon killed and restarted mid-flight, speedup 20")


class CorruptState(unittest.TestCase):
    def test_a_corrupt_state_file_is_said_and_kept_not_ignored(self):
        """No silent fallback: a state file that does not parse is reported by STATUSTEXT (at
        link up and 3 times 10 s apart, for a ground station that connects later: this one
        connects after the daemon) and in the log, kept as uav1.corrupt, and the daemon starts
        without a mission."""
        import tempfile
        workdir = tempfile.mkdtemp(prefix="cotiming-daemon-")
        with open(os.path.join(workdir, "uav1.state"), "w") as f:
            f.write('{"mission": 3, "plan": [1, 2')  # cut off mid-write
        with Sitl(speedup="5") as sitl:
            d = Daemon(sitl, workdir=workdir, params=PARAMS).start()
            try:
                gcs = connect(sitl.port(1))
                t = wait_for(gcs, "STATUSTEXT", lambda m: "corrupt" in m.text, timeout=15)
                self.assertIsNotNone(t, d.output())
                self.assertEqual(t.severity, mav.MAV_SEVERITY_ERROR)
                st = wait_for(gcs, "COOP_STATUS", timeout=10)
                self.assertEqual(st.state, mav.COOP_STATE_IDLE)
            finally:
                d.stop()
        self.assertIn("is corrupt", d.output())
        with open(os.path.join(workdir, "uav1.corrupt")) as f:
            self.assertIn('"plan": [1, 2', f.read())


class Link(unittest.TestCase):
    def test_waits_quietly_for_the_autopilot_and_notices_it_go_and_come_back(self):
        sitl = Sitl(speedup="10", base_port=free_base_port(1))  # a port given: not started yet
        d = Daemon(sitl, params=dict(PARAMS, COOP_KAPPA=0.9)).start()
        try:
            # Nobody at the autopilot's port: no busy loop while waiting.
            cpu0 = cpu_seconds(d.proc.pid)
            time.sleep(3.0)
            idle = (cpu_seconds(d.proc.pid) - cpu0) / 3.0
            print("daemon CPU with no autopilot: %.2f%% of a core" % (100 * idle))
            self.assertLess(idle, 0.02)
            with sitl:
                gcs = connect(sitl.port(1))
                self.assertEqual(upload(gcs, items(MISSION), mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_ACCEPTED)
                self.assertEqual(upload(gcs, items(FENCE, True), mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_ACCEPTED)
                # This time the start comes as COMMAND_INT, as QGroundControl sends commands.
                ack = None
                deadline = time.time() + 20
                while time.time() < deadline:
                    drain(gcs)
                    gcs.mav.command_int_send(COMPANION[0], COMPANION[1], 0, mav.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0, 0)
                    ack = wait_for(gcs, "COMMAND_ACK", lambda a: a.command == mav.MAV_CMD_MISSION_START, timeout=2)
                    if ack is not None and ack.result != mav.MAV_RESULT_TEMPORARILY_REJECTED:
                        break
                    time.sleep(0.3)
                self.assertEqual(ack.result, mav.MAV_RESULT_ACCEPTED)
                self.assertTrue(Flight(gcs).until(lambda f: f.state() == mav.COOP_STATE_FLYING, 10))
            # The autopilot is gone (simulator stopped): the link is reported lost.
            deadline = time.time() + 10
            while time.time() < deadline and "autopilot link lost" not in d.output():
                time.sleep(0.2)
            self.assertIn("autopilot link lost", d.output())
            # A new autopilot on the same port: linked again, its stores downloaded again.
            with Sitl(speedup="10", base_port=sitl.base) as again:
                gcs = connect(again.port(1))
                self.assertEqual(upload(gcs, items(MISSION), mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_ACCEPTED)
                deadline = time.time() + 10
                # Up once, then back (said with how long it was gone).
                ups = lambda: (d.output().count("autopilot link up"), d.output().count("autopilot link back after"))
                while time.time() < deadline and ups() != (1, 1):
                    time.sleep(0.2)
                self.assertEqual(ups(), (1, 1), d.output()[-2000:])
                # A new boot under a mission in flight is a restart, said, and the mission
                # re-planned from where the new vehicle is (the real binaries: the in-process
                # case is tests/faults_sim.rs).
                restarted = lambda: re.search(r"autopilot restarted \(boot time back from [\d.]+ s to [\d.]+ s\)", d.output())
                while time.time() < deadline and not (restarted() and re.search(r"\n.*(re)?planned 2", d.output())):
                    time.sleep(0.2)
                self.assertTrue(restarted(), d.output()[-2000:])
                self.assertRegex(d.output(), r"planned 2: arrive in", d.output()[-3000:])
        finally:
            d.stop()
        self.assertNotIn("panicked", d.output())


class TeamSigning(unittest.TestCase):
    """MAVLink 2 signing of the team link against pymavlink's own signing, as a teammate (or
    an attacker) would speak it: the daemon's frames pass pymavlink's check; of what a teammate
    sends, the signed frames are taken and the unsigned, wrongly signed and replayed ones are
    rejected, counted, and the counts reach the ground station by STATUSTEXT. The key never
    appears in the log. A key others can read, or a missing one, stops the daemon at start
    (exit 2), never a fall back to unsigned."""

    def _config(self, workdir, sitl, key_mode=0o600, key=None):
        port = free_base_port(2)
        if key is not None:
            path = os.path.join(workdir, "team.key")
            with open(path, "w") as f:
                f.write(key.hex() + "\n")
            os.chmod(path, key_mode)
        team = '[team]\nmembers = [1, 2]\nbind = "127.0.0.1:%d"\npeers = ["127.0.0.1:%d"]\nsigning_key = "team.key"' % (
            port, port + 10)
        return port + 10, Daemon(sitl, workdir=workdir, params=PARAMS, extra_config=team)

    def test_signed_team_link_interoperates_with_pymavlink_and_counts_rejections(self):
        import tempfile
        key = os.urandom(32)
        workdir = tempfile.mkdtemp(prefix="cotiming-signing-")
        with Sitl(speedup="5") as sitl:
            mate_port, d = self._config(workdir, sitl, key=key)
            mate = mavutil.mavlink_connection(
                "udpin:127.0.0.1:%d" % mate_port, source_system=2, source_component=191, dialect="cotiming")
            mate.setup_signing(key, sign_outgoing=True, link_id=7)
            d.start()
            try:
                gcs = connect(sitl.port(1))
                # The daemon's team heartbeat, checked by pymavlink with the key.
                hb = wait_for(mate, "HEARTBEAT", lambda m: m.get_srcSystem() == 1, timeout=10)
                self.assertIsNotNone(hb, d.output())
                self.assertTrue(hb.get_signed())
                self.assertGreater(mate.mav.signing.goodsig_count, 0)
                self.assertEqual(mate.mav.signing.badsig_count, 0)
                # What an attacker sends: unsigned, and signed with another key.
                plain = mav.MAVLink(None, srcSystem=2, srcComponent=191)
                other = mav.MAVLink(None, srcSystem=2, srcComponent=191)
                other.signing.secret_key = os.urandom(32)
                other.signing.sign_outgoing = True
                other.signing.link_id = 7
                other.signing.timestamp = mate.mav.signing.timestamp
                beat = lambda m: m.heartbeat_encode(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                for _ in range(10):
                    mate.write(beat(plain).pack(plain))
                for _ in range(5):
                    mate.write(beat(other).pack(other))
                # Good frames, each sent twice: the copy is a replay.
                for _ in range(5):
                    buf = beat(mate.mav).pack(mate.mav)
                    mate.write(buf)
                    time.sleep(0.01)
                    mate.write(buf)
                # The reports (at most one per 10 s) as the ground station hears them.
                # (Long texts come in 50-character chunks of one id.)
                chunks = {}
                said = []
                deadline = time.time() + 25
                while time.time() < deadline and not any("20 rejected" in x for x in said):
                    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    t = wait_for(gcs, "STATUSTEXT", timeout=1)
                    if t is not None:
                        chunks.setdefault(t.id, {})[t.chunk_seq] = t.text
                        said = ["".join(c[k] for k in sorted(c)) for c in chunks.values()]
                        said = [x for x in said if x.startswith("team link:")]
                print("signed team link, the ground station heard: %r" % said)
                self.assertTrue(any("20 rejected" in x and "accepted since start" in x for x in said), d.output())
            finally:
                d.stop()
        out = d.output()
        import re
        totals = {}
        for why in ("unsigned", "bad signature", "replayed"):
            totals[why] = sum(int(n) for x in said for n in re.findall(r"(\d+) %s" % why, x))
        self.assertEqual(totals, {"unsigned": 10, "bad signature": 5, "replayed": 5}, said)
        self.assertIn("20 rejected, 5 accepted since start", out)
        self.assertNotIn(key.hex(), out)
        self.assertIn("team link signed", out)

    def test_a_key_others_can_read_or_no_key_stops_the_daemon_at_start(self):
        import subprocess
        import tempfile
        sitl = Sitl(base_port=free_base_port(1))  # only its port
        for mode, key, says in [(0o644, os.urandom(32), "chmod 600"), (0o600, None, "cannot read the signing key")]:
            workdir = tempfile.mkdtemp(prefix="cotiming-signing-")
            _, d = self._config(workdir, sitl, key_mode=mode, key=key)
            r = subprocess.run(
                [COTIMING, "daemon", "--config", d.config, "--state-dir", workdir],
                capture_output=True, text=True, timeout=10)
            print("key %s: exit %d: %s" % (oct(mode) if key else "missing", r.returncode, r.stderr.strip()))
            self.assertEqual(r.returncode, 2, r.stderr)
            self.assertIn(says, r.stderr)
            self.assertIn("uav1.toml:", r.stderr)
            if key:
                self.assertNotIn(key.hex(), r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
