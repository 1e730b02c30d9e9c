"""pymavlink scripted tests of cotiming-sitl: the real binary over real UDP.

Run: python3 tests/test_sitl.py (after `cargo build --release`); tests/run does both.
"""

import math
import os
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import (  # noqa: E402
    Sitl,
    command_int,
    command_long,
    connect,
    download,
    drain,
    fresh,
    load_dialect,
    sim_seconds,
    upload,
    wait_for,
    write,
)

mav = load_dialect()

from pymavlink import mavutil, mavwp  # noqa: E402

GUIDED = 15
CRUISE = 7


# A mission around the SITL's default origin (Provo): home, takeoff, three waypoints, RTL.
MISSION = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t40.2338\t-111.6585\t1387.0\t1
1\t0\t3\t22\t15\t0\t0\t0\t40.2350\t-111.6585\t60.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t40.2400\t-111.6500\t100.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t40.2450\t-111.6400\t100.0\t1
4\t0\t3\t16\t0\t0\t0\t0\t40.2500\t-111.6300\t100.0\t1
5\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""

# Two circular keep-out zones (radar threats) and a return point.
FENCE = """QGC WPL 110
0\t0\t0\t5000\t0\t0\t0\t0\t40.2338\t-111.6585\t0\t1
1\t0\t0\t5004\t150\t0\t0\t0\t40.2420\t-111.6450\t0\t1
2\t0\t0\t5004\t200\t0\t0\t0\t40.2480\t-111.6350\t0\t1
"""


def load_mission():
    wp = mavwp.MAVWPLoader()
    wp.load(write("mission.txt", MISSION))
    return [wp.wp(i) for i in range(wp.count())]


def load_fence(text=FENCE):
    f = mavwp.MissionItemProtocol_Fence()
    f.load(write("fence.txt", text))
    return [f.item(i) for i in range(f.count())]


class Streams(unittest.TestCase):
    def test_rates_in_simulated_time(self):
        with Sitl(speedup=10) as s:
            c = connect(s.port())
            drain(c)
            stamps = {}
            deadline = time.time() + 2.5
            while time.time() < deadline:
                m = c.recv_match(blocking=True, timeout=0.5)
                if m is None:
                    continue
                t = getattr(m, "time_boot_ms", None)
                if t is not None:
                    stamps.setdefault(m.get_type(), []).append(t / 1000.0)
            for name, hz in [("GLOBAL_POSITION_INT", 10), ("ATTITUDE", 10), ("LOCAL_POSITION_NED", 10), ("SYSTEM_TIME", 1)]:
                ts = stamps.get(name, [])
                self.assertGreater(len(ts), 5, name)
                rate = (len(ts) - 1) / (ts[-1] - ts[0])
                self.assertAlmostEqual(rate, hz, delta=0.1 * hz, msg=name)

    def test_message_interval_changes_a_stream(self):
        with Sitl(speedup=10) as s:
            c = connect(s.port())
            ack = command_long(c, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 40000)  # 25 Hz
            self.assertEqual(ack.result, mav.MAV_RESULT_ACCEPTED)
            self.assertEqual(command_long(c, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1).result,
                             mav.MAV_RESULT_ACCEPTED)
            self.assertEqual(command_long(c, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, -1).result,
                             mav.MAV_RESULT_DENIED)
            self.assertEqual(command_long(c, mav.MAV_CMD_GET_MESSAGE_INTERVAL, 33).result,
                             mav.MAV_RESULT_ACCEPTED)
            self.assertEqual(wait_for(c, "MESSAGE_INTERVAL", timeout=3).interval_us, 40000)
            drain(c)
            stamps, attitudes = [], 0
            deadline = time.time() + 2.0
            while time.time() < deadline:
                m = c.recv_match(blocking=True, timeout=0.5)
                if m is None:
                    continue
                if m.get_type() == "GLOBAL_POSITION_INT":
                    stamps.append(m.time_boot_ms / 1000.0)
                attitudes += m.get_type() == "ATTITUDE"
            rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
            self.assertAlmostEqual(rate, 25, delta=2.5)
            self.assertEqual(attitudes, 0)

    def test_all_streamed_messages_arrive(self):
        with Sitl(speedup=5) as s:
            c = connect(s.port())
            seen = set()
            deadline = time.time() + 3
            while time.time() < deadline:
                m = c.recv_match(blocking=True, timeout=0.5)
                if m is not None and m.get_srcSystem() == 1:
                    seen.add(m.get_type())
            for name in ["HEARTBEAT", "SYS_STATUS", "SYSTEM_TIME", "GLOBAL_POSITION_INT", "ATTITUDE",
                         "VFR_HUD", "GPS_RAW_INT", "LOCAL_POSITION_NED", "MISSION_CURRENT"]:
                self.assertIn(name, seen)
            hb = fresh(c, "HEARTBEAT")
            self.assertEqual(hb.type, mav.MAV_TYPE_FIXED_WING)
            self.assertEqual(hb.autopilot, mav.MAV_AUTOPILOT_ARDUPILOTMEGA)
            self.assertEqual(hb.custom_mode, GUIDED)
            self.assertEqual(c.flightmode, "GUIDED")

    def test_two_peers_and_routing_to_a_companion(self):
        with Sitl(speedup=2) as s:
            gcs = connect(s.port())
            other = connect(s.port(), sysid=254, compid=190)
            self.assertIsNotNone(fresh(other, "GLOBAL_POSITION_INT"))
            self.assertIsNotNone(fresh(gcs, "GLOBAL_POSITION_INT"))
            # A companion computer, component 191 of system 1, on its own socket.
            comp = connect(s.port(), sysid=1, compid=191, wait=False)
            comp.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            time.sleep(0.3)
            drain(comp)
            # The GCS commands the companion through the autopilot: it is forwarded there.
            gcs.mav.command_long_send(1, 191, mav.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
            m = wait_for(comp, "COMMAND_LONG", lambda m: m.command == mav.MAV_CMD_MISSION_START, timeout=3)
            self.assertIsNotNone(m, "COMMAND_LONG for component 191 routed to it")
            # Its answer is routed back to the GCS that asked.
            drain(gcs)
            comp.mav.command_ack_send(mav.MAV_CMD_MISSION_START, mav.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)
            a = wait_for(gcs, "COMMAND_ACK", lambda a: a.command == mav.MAV_CMD_MISSION_START and a.get_srcComponent() == 191, timeout=3)
            self.assertIsNotNone(a, "the companion's ACK routed back to the GCS")
            # Its status texts reach every ground station.
            drain(other)
            comp.mav.statustext_send(mav.MAV_SEVERITY_INFO, b"companion up")
            t = wait_for(other, "STATUSTEXT", lambda m: "companion up" in m.text, timeout=3)
            self.assertIsNotNone(t)


class Commands(unittest.TestCase):
    def test_heading_speed_and_altitude_are_flown(self):
        with Sitl(speedup=10) as s:
            c = connect(s.port())
            a = command_int(c, mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 90, 5)
            self.assertEqual(a.result, mav.MAV_RESULT_ACCEPTED)
            self.assertEqual(command_int(c, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 28).result, mav.MAV_RESULT_ACCEPTED)
            a = command_int(c, mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=130, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT)
            self.assertEqual(a.result, mav.MAV_RESULT_ACCEPTED)
            t0 = sim_seconds(c)
            while sim_seconds(c) < t0 + 40:
                time.sleep(0.2)
            hud = fresh(c, "VFR_HUD")
            gp = fresh(c, "GLOBAL_POSITION_INT")
            self.assertAlmostEqual(hud.airspeed, 28.0, delta=0.5)
            course = math.degrees(math.atan2(gp.vy, gp.vx)) % 360
            self.assertAlmostEqual(course, 90.0, delta=2.0)
            self.assertAlmostEqual(gp.relative_alt / 1000.0, 130.0, delta=2.0)

    def test_arduplane_error_replies(self):
        with Sitl(speedup=1) as s:
            c = connect(s.port())
            R = mav
            cases = [
                (mav.MAV_CMD_GUIDED_CHANGE_HEADING, dict(p1=0, p2=360, p3=1), R.MAV_RESULT_DENIED),
                (mav.MAV_CMD_GUIDED_CHANGE_HEADING, dict(p1=7, p2=10, p3=1), R.MAV_RESULT_DENIED),
                (mav.MAV_CMD_GUIDED_CHANGE_SPEED, dict(p1=1, p2=25), R.MAV_RESULT_DENIED),
                (mav.MAV_CMD_GUIDED_CHANGE_SPEED, dict(p1=0, p2=80), R.MAV_RESULT_FAILED),
                (mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, dict(z=0), R.MAV_RESULT_DENIED),
                (mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, dict(z=50, frame=mav.MAV_FRAME_LOCAL_NED), R.MAV_RESULT_DENIED),
                (mav.MAV_CMD_DO_SET_MODE, dict(p1=0, p2=GUIDED), R.MAV_RESULT_DENIED),
                (mav.MAV_CMD_DO_SET_MODE, dict(p1=1, p2=10), R.MAV_RESULT_FAILED),
                (mav.MAV_CMD_NAV_LAND, dict(), R.MAV_RESULT_UNSUPPORTED),
            ]
            for cmd, kw, want in cases:
                a = command_int(c, cmd, **kw)
                self.assertIsNotNone(a, "no ACK for %d %r" % (cmd, kw))
                self.assertEqual(a.result, want, "%d %r" % (cmd, kw))
            # An id the dialect has no name for is answered, not dropped.
            a = command_long(c, 43999)
            self.assertEqual(a.result, R.MAV_RESULT_UNSUPPORTED)
            # Out of GUIDED the guided commands fail; back in GUIDED they work.
            self.assertEqual(command_long(c, mav.MAV_CMD_DO_SET_MODE, 1, CRUISE).result, R.MAV_RESULT_ACCEPTED)
            self.assertEqual(wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == CRUISE, timeout=3).custom_mode, CRUISE)
            self.assertEqual(command_int(c, mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 10, 1).result, R.MAV_RESULT_FAILED)
            self.assertEqual(command_long(c, mav.MAV_CMD_DO_SET_MODE, 1, GUIDED).result, R.MAV_RESULT_ACCEPTED)
            self.assertEqual(command_long(c, mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 10, 1).result, R.MAV_RESULT_ACCEPTED)
            # Commands broadcast to component 0 are ours too.
            self.assertEqual(command_int(c, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 24, target=(1, 0)).result, R.MAV_RESULT_ACCEPTED)

    def test_requested_messages(self):
        with Sitl(speedup=1) as s:
            c = connect(s.port())
            self.assertEqual(command_long(c, mav.MAV_CMD_REQUEST_MESSAGE, 148).result, mav.MAV_RESULT_ACCEPTED)
            v = wait_for(c, "AUTOPILOT_VERSION", timeout=3)
            for cap in ["MISSION_INT", "COMMAND_INT", "MAVLINK2", "MISSION_FENCE", "MISSION_RALLY"]:
                self.assertTrue(v.capabilities & getattr(mav, "MAV_PROTOCOL_CAPABILITY_" + cap), cap)
            self.assertEqual(command_long(c, mav.MAV_CMD_REQUEST_MESSAGE, 300).result, mav.MAV_RESULT_ACCEPTED)
            self.assertEqual(wait_for(c, "PROTOCOL_VERSION", timeout=3).max_version, 200)
            self.assertEqual(command_long(c, mav.MAV_CMD_REQUEST_MESSAGE, 242).result, mav.MAV_RESULT_ACCEPTED)
            h = wait_for(c, "HOME_POSITION", timeout=3)
            self.assertAlmostEqual(h.latitude / 1e7, 40.2338, places=4)
            self.assertEqual(command_long(c, mav.MAV_CMD_REQUEST_MESSAGE, 9999).result, mav.MAV_RESULT_FAILED)

    def test_parameters(self):
        with Sitl(speedup=1) as s:
            c = connect(s.port())
            drain(c)
            c.mav.param_request_list_send(1, 1)
            names = {}
            while True:
                p = wait_for(c, "PARAM_VALUE", timeout=2)
                if p is None:
                    break
                names[p.param_id] = p.param_value
                if len(names) == p.param_count:
                    break
            self.assertIn("AIRSPEED_MAX", names)
            self.assertEqual(names["SYSID_THISMAV"], 1)
            drain(c)
            c.mav.param_set_send(1, 1, b"AIRSPEED_MAX", float("nan"), mav.MAV_PARAM_TYPE_REAL32)
            p = wait_for(c, "PARAM_VALUE", lambda p: p.param_id == "AIRSPEED_MAX", timeout=3)
            self.assertEqual(p.param_value, names["AIRSPEED_MAX"], "the old value is echoed")
            c.mav.param_set_send(1, 1, b"AIRSPEED_MAX", 31.0, mav.MAV_PARAM_TYPE_REAL32)
            p = wait_for(c, "PARAM_VALUE", lambda p: p.param_id == "AIRSPEED_MAX", timeout=3)
            self.assertEqual(p.param_value, 31.0)
            self.assertEqual(command_int(c, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 32).result, mav.MAV_RESULT_FAILED)


class Missions(unittest.TestCase):
    def test_mission_and_fence_from_qgc_files(self):
        with Sitl(speedup=1) as s:
            c = connect(s.port())
            before = fresh(c, "MISSION_CURRENT")
            items = load_mission()
            ack = upload(c, items, mav.MAV_MISSION_TYPE_MISSION)
            self.assertEqual(ack.type, mav.MAV_MISSION_ACCEPTED)
            fence = load_fence()
            ack = upload(c, fence, mav.MAV_MISSION_TYPE_FENCE, legacy=True)
            self.assertEqual(ack.type, mav.MAV_MISSION_ACCEPTED)
            after = wait_for(c, "MISSION_CURRENT", lambda m: m.fence_id != before.fence_id and m.mission_id != before.mission_id, timeout=3)
            self.assertIsNotNone(after, "mission_id and fence_id change on accepted uploads")
            got = download(c, mav.MAV_MISSION_TYPE_MISSION)
            self.assertEqual(len(got), len(items))
            for w, g in zip(items[1:], got[1:]):
                self.assertEqual(g.command, w.command)
                if w.frame in (0, 3):
                    self.assertEqual(g.x, int(round(w.x * 1e7)))
            # Seq 0 reads back as home, as on ArduPilot.
            self.assertAlmostEqual(got[0].x / 1e7, 40.2338, places=4)
            got = download(c, mav.MAV_MISSION_TYPE_FENCE)
            self.assertEqual([g.command for g in got], [5000, 5004, 5004])
            self.assertEqual(got[2].param1, 200)
            # Clear the fence.
            drain(c)
            c.mav.mission_clear_all_send(1, 1, mav.MAV_MISSION_TYPE_FENCE)
            self.assertEqual(wait_for(c, "MISSION_ACK", timeout=3).type, mav.MAV_MISSION_ACCEPTED)
            self.assertEqual(download(c, mav.MAV_MISSION_TYPE_FENCE), [])

    def test_bad_items_keep_the_old_plan(self):
        with Sitl(speedup=1) as s:
            c = connect(s.port())
            self.assertEqual(upload(c, load_fence(), mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_ACCEPTED)
            # A negative radius: invalid param1, the stored fence unchanged.
            bad = load_fence(FENCE.replace("5004\t200", "5004\t-200"))
            self.assertEqual(upload(c, bad, mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_INVALID_PARAM1)
            self.assertEqual(download(c, mav.MAV_MISSION_TYPE_FENCE)[2].param1, 200)
            # A waypoint in a fence list, and a command id nobody knows, in the mission.
            wrong = load_fence(FENCE.replace("5004\t150", "16\t150"))
            self.assertEqual(upload(c, wrong, mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_UNSUPPORTED)
            items = load_mission()
            items[2].command = 31999
            self.assertEqual(upload(c, items, mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_UNSUPPORTED)
            self.assertEqual(download(c, mav.MAV_MISSION_TYPE_MISSION), [])

    def test_out_of_order_items_are_re_requested_and_silence_times_out(self):
        with Sitl(speedup=1) as s:
            c = connect(s.port())
            items = load_mission()
            drain(c)
            c.mav.mission_count_send(1, 1, len(items), mav.MAV_MISSION_TYPE_MISSION)
            r = wait_for(c, "MISSION_REQUEST_INT", timeout=3)
            self.assertEqual(r.seq, 0)
            w = items[3]
            c.mav.mission_item_int_send(1, 1, 3, w.frame, w.command, 0, 1, 0, 0, 0, 0,
                                        int(w.x * 1e7), int(w.y * 1e7), w.z, mav.MAV_MISSION_TYPE_MISSION)
            r = wait_for(c, "MISSION_REQUEST_INT", timeout=3)
            self.assertEqual(r.seq, 0, "the expected item is asked for again")
            # Then silence: five more requests 250 ms apart, then the upload is cancelled.
            t0 = time.time()
            reqs = 0
            while True:
                m = wait_for(c, ["MISSION_REQUEST_INT", "MISSION_ACK"], timeout=3)
                self.assertIsNotNone(m)
                if m.get_type() == "MISSION_ACK":
                    break
                reqs += 1
            self.assertEqual(m.type, mav.MAV_MISSION_OPERATION_CANCELLED)
            self.assertGreaterEqual(reqs, 4)
            self.assertLess(time.time() - t0, 3.0)


class Speedup(unittest.TestCase):
    def test_timestamps_are_simulated_time(self):
        """`--speedup X` runs simulated time at X times the wall clock (the README): within 5%
        over 3 s, timed on 10 Hz positions as they arrive; and the vehicle's unix clock is the
        simulated clock, to the millisecond, read from one SYSTEM_TIME at each end."""
        for speedup in (1, 20):
            with Sitl(speedup=speedup) as s:
                c = connect(s.port())
                g0, w0 = fresh(c, "GLOBAL_POSITION_INT"), time.time()
                st0 = fresh(c, "SYSTEM_TIME")
                time.sleep(3.0)
                g1, w1 = fresh(c, "GLOBAL_POSITION_INT"), time.time()
                st1 = fresh(c, "SYSTEM_TIME")
                rate = (g1.time_boot_ms - g0.time_boot_ms) / 1e3 / (w1 - w0)
                self.assertAlmostEqual(rate, speedup, delta=0.05 * speedup)
                sim = (st1.time_boot_ms - st0.time_boot_ms) / 1e3
                self.assertAlmostEqual((st1.time_unix_usec - st0.time_unix_usec) / 1e6, sim, delta=0.001)
                print("speedup %s: simulated/wall %.3f" % (speedup, rate))


class MavProxy(unittest.TestCase):
    def test_mavproxy_uploads_a_mission_and_a_fence(self):
        mavproxy = None
        for cand in ["mavproxy.py", os.path.join(os.path.dirname(sys.executable), "mavproxy.py")]:
            try:
                subprocess.run([cand, "--help"], capture_output=True, timeout=30)
                mavproxy = cand
                break
            except (OSError, subprocess.TimeoutExpired):
                continue
        self.assertIsNotNone(mavproxy, "MAVProxy is in tests/requirements.txt")
        mission = write("mission.txt", MISSION)
        fence = write("fence.txt", FENCE)
        with Sitl(speedup=1) as s:
            c = connect(s.port())
            before = fresh(c, "MISSION_CURRENT")
            env = dict(os.environ)
            env.pop("MAVLINK20", None)
            p = subprocess.Popen(
                [mavproxy, "--master=udpout:127.0.0.1:%d" % s.port(), "--no-state"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
            )
            try:
                time.sleep(4)
                p.stdin.write(("wp load " + mission + "\n").encode())
                p.stdin.flush()
                time.sleep(4)
                p.stdin.write(("fence load " + fence + "\n").encode())
                p.stdin.flush()
                time.sleep(5)
            finally:
                p.terminate()
                try:
                    out, _ = p.communicate(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    out, _ = p.communicate()
            text = out.decode(errors="replace")
            self.assertIn("TYPE_MISSION: ACCEPTED", text, text[-3000:])
            self.assertIn("TYPE_FENCE: ACCEPTED", text, text[-3000:])
            self.assertNotIn("fence breach", text)
            after = wait_for(c, "MISSION_CURRENT", lambda m: m.mission_id != before.mission_id and m.fence_id != before.fence_id, timeout=5)
            self.assertIsNotNone(after, "MAVProxy's uploads were accepted:\n" + text[-3000:])
            self.assertEqual(len(download(c, mav.MAV_MISSION_TYPE_MISSION)), 6, text[-3000:])
            self.assertEqual(len(download(c, mav.MAV_MISSION_TYPE_FENCE)), 3, text[-3000:])


if __name__ == "__main__":
    unittest.main(verbosity=2)
