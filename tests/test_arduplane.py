"""Interop with the autopilot users actually fly: ArduPilot's own ArduPlane SITL, with its own
physics, and `cotiming daemon` as its companion computer on a `udpin:` endpoint (ArduPlane's
`--serial1 udpclient:` sends from an ephemeral port and expects to be answered).

The binary is found at $ARDUPLANE or ../shared/ardupilot/arduplane; without one the test skips
and says how to get one (build ArduPilot's SITL: `./waf configure --board sitl && ./waf plane`
in a clone of https://github.com/ArduPilot/ardupilot, then `ARDUPLANE=build/sitl/bin/arduplane`).
Its default parameters are Tools/autotest/default_params/plane.parm of the same tree, looked for
next to the binary (or at $ARDUPLANE_DEFAULTS).

As a ground station would: take off (TAKEOFF mode, arm), GUIDED, start the daemon, then upload
the mission and fence (so the daemon must notice them without ids), set COOP_* parameters on
component 191 through ArduPlane's routing, and MISSION_START. Checked: the mission uploaded after
the daemon started is flown; MISSION_START is answered; the arrival is within 1.0 s of the plan
in calm air and in 6 m/s of wind (that flight with MAVLink 2 signing on: the key set on ArduPlane by
SETUP_SIGNING before arming, the daemon and the ground station signing with it); a fence circle uploaded mid-flight is planned around within
3 s and never entered; a forged far-future GLOBAL_POSITION_INT from another socket changes
nothing; the NAMED_VALUE_FLOAT status reaches the ground station through ArduPlane; at the
arrival the aircraft goes to LOITER. The rates of telemetry and setpoints are printed.

Run: python3 tests/test_arduplane.py (after `cargo build --release`); tests/run does both.
"""

import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import (  # noqa: E402
    COTIMING, ROOT, Daemon, drain, load_dialect, items, set_param, start_mission, upload, terminate, wait_for, write,
)

mav = load_dialect()

from pymavlink import mavutil  # noqa: E402

SPEEDUP = 10
KEY = bytes(range(0x40, 0x60))
# ArduPlane's SITL home (CMAC, Canberra).
HOME = (-35.363261, 149.165230, 584.0)
R_EARTH = 6378137.0


def arduplane():
    p = os.environ.get("ARDUPLANE") or os.path.join(ROOT, "..", "shared", "ardupilot", "arduplane")
    return os.path.abspath(p) if os.path.exists(p) else None


def defaults_for(binary):
    p = os.environ.get("ARDUPLANE_DEFAULTS") or os.path.join(os.path.dirname(binary), "plane.parm")
    return p if os.path.exists(p) else None


def geo(n, e):
    lat = HOME[0] + math.degrees(n / R_EARTH)
    lon = HOME[1] + math.degrees(e / (R_EARTH * math.cos(math.radians(HOME[0]))))
    return lat, lon


def local(lat, lon):
    n = math.radians(lat - HOME[0]) * R_EARTH
    e = math.radians(lon - HOME[1]) * R_EARTH * math.cos(math.radians(HOME[0]))
    return n, e


TARGET_NE = (2400.0, 1400.0)
THREATS = [(900, 300, 80), (800, 1100, 80), (1500, 700, 80), (1300, 1500, 80), (2000, 500, 80), (1900, 1900, 80)]


def mission_text():
    lat, lon = geo(*TARGET_NE)
    return ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t%.7f\t%.7f\t%.1f\t1\n"
            "1\t0\t3\t16\t0\t30\t0\t0\t%.7f\t%.7f\t100.0\t1\n") % (HOME[0], HOME[1], HOME[2], lat, lon)


def fence_text(threats):
    lines = ["QGC WPL 110"]
    for n, e, r in threats:
        lat, lon = geo(n, e)
        lines.append("%d\t0\t0\t5004\t%g\t0\t0\t0\t%.7f\t%.7f\t0\t1" % (len(lines) - 1, r, lat, lon))
    return "\n".join(lines) + "\n"


def free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class ArduPlane:
    """ArduPlane SITL with a ground station port and a companion port, both udpclient."""

    def __init__(self, binary, wind=None):
        self.binary = binary
        self.dir = tempfile.mkdtemp(prefix="cotiming-arduplane-")
        self.gcs_port = free_udp_port()
        self.companion_port = free_udp_port()
        self.wind = wind
        self.proc = None

    def __enter__(self):
        args = [self.binary, "--model", "plane", "--speedup", str(SPEEDUP), "-I0",
                "--serial0", "udpclient:127.0.0.1:%d" % self.gcs_port,
                "--serial1", "udpclient:127.0.0.1:%d" % self.companion_port]
        d = defaults_for(self.binary)
        if d:
            args += ["--defaults", d]
        self.log = open(os.path.join(self.dir, "arduplane.log"), "wb")
        self.proc = subprocess.Popen(args, cwd=self.dir, stdout=self.log, stderr=subprocess.STDOUT)
        self.gcs = mavutil.mavlink_connection("udpin:127.0.0.1:%d" % self.gcs_port, source_system=255,
                                              source_component=190, dialect="cotiming")
        for opt in (33, socket.SO_RCVBUF):
            try:
                self.gcs.port.setsockopt(socket.SOL_SOCKET, opt, 8 << 20)
                break
            except OSError:
                pass
        if self.gcs.wait_heartbeat(timeout=60) is None:
            raise RuntimeError("ArduPlane did not start")
        self.gcs.target_system, self.gcs.target_component = 1, 1
        # The arrival is judged from the positions the ground station sees: 10 Hz of them, as
        # the daemon has (ArduPlane streams a few Hz to a GCS by default).
        self.gcs.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                       mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000, 0, 0, 0, 0, 0)
        return self

    def __exit__(self, *exc):
        terminate(self.proc)
        self.log.close()
        return False

    def command(self, command, *params, target=(1, 1)):
        p = list(params) + [0] * (7 - len(params))
        drain(self.gcs)
        self.gcs.mav.command_long_send(target[0], target[1], command, 0, *p)
        return wait_for(self.gcs, "COMMAND_ACK", lambda a: a.command == command, timeout=5)

    def set(self, name, value):
        drain(self.gcs)
        self.gcs.mav.param_set_send(1, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32)
        return wait_for(self.gcs, "PARAM_VALUE", lambda m: m.param_id == name, timeout=5)

    def take_off(self, tc, key=None):
        """GPS time and EKF, the signing key set if given (ArduPlane takes one only while
        disarmed), TAKEOFF to 100 m, then GUIDED."""
        ok = wait_for(self.gcs, "SYSTEM_TIME", lambda m: m.time_unix_usec > 0, timeout=60)
        tc.assertIsNotNone(ok, "no GPS time from ArduPlane")
        wait_for(self.gcs, "STATUSTEXT", lambda m: "is using GPS" in m.text, timeout=30)
        if key is not None:
            stamp = int((time.time() - 1420070400) * 1e5)
            self.gcs.mav.setup_signing_send(1, 1, key, stamp)
            self.gcs.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=0)
            signed = self.gcs.mav.signing
            deadline = time.time() + 10
            while signed.goodsig_count < 10 and time.time() < deadline:
                self.gcs.recv_match(blocking=True, timeout=0.2)
            tc.assertGreaterEqual(signed.goodsig_count, 10, "ArduPlane does not sign after SETUP_SIGNING")
        if self.wind:
            for k, v in (("SIM_WIND_SPD", self.wind[0]), ("SIM_WIND_DIR", self.wind[1])):
                tc.assertIsNotNone(self.set(k, v), k)
        tc.assertIsNotNone(self.set("TKOFF_ALT", 100))
        tc.assertEqual(self.command(mav.MAV_CMD_DO_SET_MODE, 1, 13).result, mav.MAV_RESULT_ACCEPTED)
        armed = False
        for _ in range(30):
            a = self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if a is not None and a.result == mav.MAV_RESULT_ACCEPTED:
                armed = True
                break
            time.sleep(1)
        tc.assertTrue(armed, "ArduPlane would not arm")
        up = wait_for(self.gcs, "GLOBAL_POSITION_INT", lambda m: m.relative_alt > 80_000, timeout=120)
        tc.assertIsNotNone(up, "no climb to 80 m")
        tc.assertEqual(self.command(mav.MAV_CMD_DO_SET_MODE, 1, 15).result, mav.MAV_RESULT_ACCEPTED)


class Watch:
    """The flight as the ground station sees it through ArduPlane."""

    def __init__(self, gcs):
        self.gcs = gcs
        self.named = {}
        self.named_count = 0
        self.texts = []
        self.track = []
        self.prev = None
        self.closest = (float("inf"), None)
        self.mode = None
        self.boot = 0.0
        self.positions = []
        self.last_hb = 0.0

    def step(self, timeout=0.5):
        if time.time() - self.last_hb >= 1.0:
            self.last_hb = time.time()
            self.gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = self.gcs.recv_match(type=["GLOBAL_POSITION_INT", "NAMED_VALUE_FLOAT", "STATUSTEXT", "HEARTBEAT"],
                                blocking=True, timeout=timeout)
        if m is None:
            return
        t = m.get_type()
        if t == "NAMED_VALUE_FLOAT" and m.get_srcComponent() == 191:
            self.named[m.name] = m.value
            self.named_count += 1
        elif t == "STATUSTEXT":
            if m.id != 0 and m.chunk_seq > 0 and self.texts:
                self.texts[-1] += m.text
            else:
                self.texts.append(m.text)
        elif t == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
            self.mode = m.custom_mode
        elif t == "GLOBAL_POSITION_INT" and m.get_srcComponent() == 1:
            self.boot = m.time_boot_ms / 1000.0
            self.positions.append((time.time(), self.boot))
            n, e = local(m.lat * 1e-7, m.lon * 1e-7)
            vn, ve = m.vx / 100.0, m.vy / 100.0
            self.track.append((self.boot, n, e))
            if self.prev is not None:
                pt, pn, pe, pvn, pve = self.prev
                en, ee = pn - TARGET_NE[0], pe - TARGET_NE[1]
                vv = pvn * pvn + pve * pve
                dt = 0.0 if vv == 0 else max(0.0, min(self.boot - pt, -(en * pvn + ee * pve) / vv))
                d = math.hypot(en + pvn * dt, ee + pve * dt)
                if d < self.closest[0]:
                    self.closest = (d, pt + dt)
            self.prev = (self.boot, n, e, vn, ve)

    def until(self, cond, timeout):
        deadline = time.time() + timeout
        while time.time() < deadline:
            self.step()
            if cond(self):
                return True
        return False

    def state(self):
        return self.named.get("CT_STATE")


def geojson_track(d):
    with open(os.path.join(d.workdir, "uav1.geojson")) as fh:
        doc = json.load(fh)
    for feat in doc["features"]:
        if feat["properties"]["kind"] == "trajectory":
            return [local(lat, lon) for lon, lat in feat["geometry"]["coordinates"]]
    return None


def tlog_rates(path, since_boot, until_boot):
    """Messages per vehicle second in the daemon's tlog between two boot times: positions
    received from the autopilot, heading setpoints sent. (The tlog keeps every datagram that
    came, forged ones too: positions outside the window are passed over.)"""
    log = mavutil.mavlink_connection(path, dialect="cotiming")
    boots, stamps, sent = [], [], []
    while True:
        m = log.recv_match(type=["GLOBAL_POSITION_INT", "COMMAND_INT"])
        if m is None:
            break
        if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcComponent() == 1:
            b = m.time_boot_ms / 1000.0
            if since_boot <= b <= until_boot:
                boots.append(b)
                stamps.append(m._timestamp)
        elif m.get_type() == "COMMAND_INT" and m.command == mav.MAV_CMD_GUIDED_CHANGE_HEADING:
            sent.append(m._timestamp)
    log.close()
    if len(boots) < 2:
        return 0.0, 0.0
    span = boots[-1] - boots[0]
    commands = sum(1 for t in sent if stamps[0] <= t <= stamps[-1])
    return (len(boots) - 1) / span, commands / span


@unittest.skipIf(arduplane() is None,
                 "no ArduPlane SITL binary: set $ARDUPLANE, or put one at ../shared/ardupilot/arduplane "
                 "(build it from https://github.com/ArduPilot/ardupilot: "
                 "./waf configure --board sitl && ./waf plane)")
class RealArduPlane(unittest.TestCase):
    def fly(self, wind=None, popup=False, forge=False, threats=THREATS, sign=False):
        """`sign`: ArduPlane's key set by SETUP_SIGNING before arming, the daemon with the same
        `autopilot_signing_key` on SERIAL1 (which then takes only signed frames) and the ground
        station signing on SERIAL0."""
        with ArduPlane(arduplane(), wind=wind) as ap:
            key_path = None
            if sign:
                key_path = os.path.join(ap.dir, "ap.key")
                with open(key_path, "w") as fh:
                    fh.write(KEY.hex() + "\n")
                os.chmod(key_path, 0o600)
            ap.take_off(self, key=KEY if sign else None)
            cfg = ('autopilot_signing_key = "%s"\n' % key_path if sign else "")
            cfg += ('[airframe]\nairspeed_min = 10.0\nairspeed_max = 30.0\nroll_limit_deg = 45.0\n')
            params = {"COOP_V_MIN": 16.0, "COOP_V_MAX": 24.0, "COOP_TURN_RATE": 10.0, "COOP_KAPPA": 0.9}

            class Endpoint:  # what Daemon needs of a simulator: the autopilot's address
                def port(self, sysid=1):
                    return ap.companion_port

            d = Daemon(Endpoint(), params=params, extra_config=cfg)
            # udpin: ArduPlane sends to the daemon's port from wherever it likes.
            with open(d.config) as fh:
                text = fh.read().replace('autopilot = "127.0.0.1:%d"' % ap.companion_port,
                                         'autopilot = "udpin:127.0.0.1:%d"' % ap.companion_port)
            text = text.replace("origin = [40.2338, -111.6585, 1387.0]", "origin = [%r, %r, %r]" % HOME)
            with open(d.config, "w") as fh:
                fh.write(text)
            d.start()
            try:
                w = Watch(ap.gcs)
                self.assertTrue(w.until(lambda w: w.state() is not None, 30),
                                "no NAMED_VALUE_FLOAT from the daemon through ArduPlane:\n" + d.output()[-3000:])
                # The mission and fence come after the daemon started (ArduPlane gives no ids).
                self.assertEqual(upload(ap.gcs, items(mission_text()), mav.MAV_MISSION_TYPE_MISSION).type,
                                 mav.MAV_MISSION_ACCEPTED)
                self.assertEqual(upload(ap.gcs, items(fence_text(threats), True), mav.MAV_MISSION_TYPE_FENCE).type,
                                 mav.MAV_MISSION_ACCEPTED)
                pv = set_param(ap.gcs, "COOP_TURN_RATE", 10.0, sysid=1, tries=5)
                self.assertIsNotNone(pv, "PARAM_SET to component 191 through ArduPlane")
                ack = start_mission(ap.gcs, sysid=1, timeout=30)
                self.assertIsNotNone(ack)
                self.assertEqual(ack.result, mav.MAV_RESULT_ACCEPTED, d.output()[-3000:])
                self.assertTrue(w.until(lambda w: w.state() == mav.COOP_STATE_FLYING
                                        and math.isfinite(w.named.get("CT_ARRIVE", math.nan)), 30), d.output()[-3000:])
                start_boot = w.boot
                planned = w.named["CT_ARRIVE"]
                result = {}
                if forge:
                    # A far-future position report for system 1 from another socket.
                    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    fake = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
                    for boot in (0xFFFFFFFF, int((w.boot + 1000) * 1000)):
                        msg = fake.global_position_int_encode(boot, int(HOME[0] * 1e7), int(HOME[1] * 1e7), 0, 0, 0, 0, 0, 0)
                        s.sendto(msg.pack(fake), ("127.0.0.1", ap.companion_port))
                    s.close()
                    w.until(lambda w: False, 2)
                    self.assertEqual(w.state(), mav.COOP_STATE_FLYING, "a forged frame changed the mission")
                    self.assertFalse(any("missed" in t for t in w.texts))
                if popup:
                    t_flight = planned - w.boot
                    self.assertTrue(w.until(lambda w: w.boot >= planned - 0.65 * t_flight, 120))
                    track = geojson_track(d)
                    n, e = track[int(0.55 * len(track))]
                    result["popup"] = (n, e)
                    before = len(w.texts)
                    a = upload(ap.gcs, items(fence_text(threats + [(n, e, 120)]), True), mav.MAV_MISSION_TYPE_FENCE)
                    self.assertEqual(a.type, mav.MAV_MISSION_ACCEPTED)
                    t_up = time.time()
                    ok = w.until(lambda w: any(t.startswith("replanned") for t in w.texts[before:]), 15)
                    took = time.time() - t_up
                    self.assertTrue(ok, "no re-plan after the fence upload: %s" % w.texts[-6:])
                    result["replan_s"] = took
                    print("fence circle uploaded mid-flight: replanned %.2f s (wall) later, speedup %d" % (took, SPEEDUP))
                    self.assertLess(took, 3.0)
                    clear = min(math.hypot(a - n, b - e) for a, b in geojson_track(d))
                    self.assertGreater(clear, 120.0, "the new plan passes %.0f m from the pop-up" % clear)
                done = w.until(lambda w: w.state() in (mav.COOP_STATE_ARRIVED, mav.COOP_STATE_MISSED),
                               (planned - w.boot) / SPEEDUP + 60)
                self.assertTrue(done, "no arrival: %s\n%s" % (w.texts[-6:], d.output()[-3000:]))
                w.until(lambda w: w.mode == 12, 20)
                self.assertEqual(w.mode, 12, "not in LOITER after the arrival: %s" % w.texts[-4:])
                dist, at = w.closest
                err = at - w.named["CT_ARRIVE"]
                pos_hz, cmd_hz = tlog_rates(os.path.join(d.workdir, "uav1.tlog"), start_boot, at)
                print("ArduPlane%s%s: arrival %+.2f s from the plan, %.1f m from the target; telemetry %.1f Hz, "
                      "heading setpoints %.1f Hz (vehicle time); NAMED_VALUE_FLOAT seen %d"
                      % (" in %g m/s wind" % wind[0] if wind else ", calm", ", signed" if sign else "",
                         err, dist, pos_hz, cmd_hz, w.named_count))
                if sign:
                    g = ap.gcs.mav.signing
                    said = [x for x in d.output().splitlines() if "autopilot link:" in x and "rejected" in x]
                    print("signed: the ground station took %d signed frames (%d bad, %d unsigned refused); "
                          "the daemon said %s" % (g.goodsig_count, g.badsig_count, g.reject_count, said or "no rejections"))
                    self.assertGreater(g.goodsig_count, 1000)
                    self.assertEqual(g.reject_count, 0, "ArduPlane or the daemon sent unsigned frames")
                sys.stdout.flush()
                self.assertEqual(w.state(), mav.COOP_STATE_ARRIVED)
                self.assertLess(dist, 30.0)
                self.assertLess(abs(err), 1.0)
                self.assertGreaterEqual(pos_hz, 8.0)
                self.assertGreaterEqual(cmd_hz, 5.0)
                if popup:
                    n, e = result["popup"]
                    flown = min(math.hypot(a - n, b - e) for _, a, b in w.track)
                    print("pop-up circle r=120 m: flown %.0f m from its centre" % flown)
                    self.assertGreater(flown, 120.0)
            finally:
                d.stop()
            self.assertNotIn("panicked", d.output())

    def test_calm_with_a_popup_threat_and_a_forged_frame(self):
        self.fly(popup=True, forge=True)

    def test_six_metres_a_second_of_wind_on_signed_links(self):
        self.fly(wind=(6.0, 240.0), sign=True)

    def test_wind_and_a_u_turn_just_before_the_target(self):
        # One more threat on the direct way: the path goes round and comes back to the target
        # through a left turn of about 100 degrees 15-20 s before it: the case that arrived
        # 1-3 s early while the tracker followed a point moving at constant ground speed with a
        # fixed course lead.
        self.fly(wind=(6.0, 240.0), threats=[(1756, 615, 80)] + THREATS)


if __name__ == "__main__":
    unittest.main(verbosity=2)
