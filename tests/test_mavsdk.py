"""MAVSDK (PyPI `mavsdk`, the native binding with the MAVSDK library built in) drives
cotiming-sitl as it drives ArduPlane: discovery, identity, telemetry, typed parameters,
mission/fence/rally transfer with MISSION_SET_CURRENT, and the actions hold, goto and RTL.

A second real client besides pymavlink and MAVProxy: what MAVSDK needs of an ArduPilot
vehicle is what a user's MAVSDK script will need of the simulator. Every MAVSDK call runs
with a timeout, so a request the simulator leaves unanswered fails the test instead of
hanging it (MAVSDK re-sends some requests forever).

Run: python3 tests/test_mavsdk.py (after `cargo build --release`); tests/run does both.
"""

import math
import os
import sys
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import Sitl, connect, drain, fresh, wait_for  # noqa: E402

import mavsdk  # noqa: E402
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.info import Info  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.param import Param, ParamResult  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

# The SITL's default start: vehicle 1 at the origin, 100 m up, flying north (see `cotiming-sitl
# --help`), on the aerosonde's limits.
ORIGIN = (40.2338, -111.6585, 1387.0)
SPEEDUP = 10

LOG = []


def _log(level, message, file, line):
    LOG.append("%s %s" % (level, message))
    return True  # kept for failure messages, not printed


mavsdk.log_subscribe(_log)


def call(f, *args, timeout=10.0):
    """f(*args) on a thread; its result, or AssertionError when it does not return in time
    (the request was left unanswered) or raises."""
    out = {}

    def run():
        try:
            out["result"] = f(*args)
        except Exception as e:  # noqa: BLE001 - reported below with the call
            out["error"] = e

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout)
    name = getattr(f, "__name__", str(f))
    if t.is_alive():
        raise AssertionError("%s%r did not return within %.0f s (MAVSDK log: %s)" % (name, args, timeout, LOG[-8:]))
    if "error" in out:
        raise AssertionError("%s%r failed: %r" % (name, args, out["error"]))
    return out["result"]


def geo(north, east):
    lat = ORIGIN[0] + north / 111_132.0
    lon = ORIGIN[1] + east / (111_320.0 * math.cos(math.radians(ORIGIN[0])))
    return lat, lon


def item(seq, command, frame, lat, lon, alt, mission_type, params=(0, 0, 0, 0)):
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=1 if seq == 0 else 0,
        autocontinue=1,
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
        x=int(round(lat * 1e7)),
        y=int(round(lon * 1e7)),
        z=alt,
        mission_type=mission_type,
    )


class MavsdkDrivesTheSitl(unittest.TestCase):
    def setUp(self):
        self.sitl = Sitl(speedup=str(SPEEDUP)).__enter__()
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        result = self.mavsdk.add_any_connection("udpout://127.0.0.1:%d" % self.sitl.port())
        self.assertEqual(int(result), 0, "connection added")
        self.system = call(self.mavsdk.first_autopilot, 10.0, timeout=15)
        self.assertIsNotNone(self.system, "MAVSDK discovered the autopilot")
        self.telemetry = Telemetry(self.system)
        # A pymavlink ground station beside MAVSDK, to see what the vehicle does.
        self.gcs = connect(self.sitl.port(), sysid=254)

    def tearDown(self):
        self.mavsdk.destroy()
        self.sitl.__exit__(None, None, None)

    def mode(self):
        """The vehicle's mode from its next heartbeat (the link also carries MAVSDK's)."""
        drain(self.gcs)
        hb = wait_for(self.gcs, "HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1, timeout=5)
        return hb.custom_mode if hb else None

    def test_identity_and_telemetry(self):
        self.assertEqual(self.system.autopilot_type(), mavsdk.Autopilot.ARDUPILOT)
        v = call(Info(self.system).get_version)
        self.assertEqual((v.flight_sw_major, v.flight_sw_minor, v.flight_sw_patch), (4, 7, 0), "ArduPlane 4.7.0")
        self.assertTrue(call(self.telemetry.in_air), "in_air from EXTENDED_SYS_STATE")
        self.assertEqual(call(self.telemetry.landed_state), LandedState.IN_AIR)
        p = call(self.telemetry.position)
        self.assertLess(abs(p.latitude_deg - ORIGIN[0]), 0.01)
        self.assertLess(abs(p.relative_altitude_m - 100.0), 15.0)
        # GUIDED has no MAVSDK flight mode: MAVSDK reads it as UNKNOWN on ArduPlane 4.7 too
        # (checked against the real one); the modes it names are tested with the actions.
        self.assertEqual(self.mode(), 15)

    def test_typed_parameters(self):
        param = Param(self.system)
        self.assertEqual(call(param.get_param_int, "AIRSPEED_MIN"), 15)
        self.assertAlmostEqual(call(param.get_param_float, "ROLL_LIMIT_DEG"), 30.0, places=3)
        call(param.set_param_int, "WP_LOITER_RAD", 90)
        self.assertEqual(call(param.get_param_int, "WP_LOITER_RAD"), 90)
        # An integer read of a float parameter is refused, as on ArduPilot.
        with self.assertRaises(AssertionError) as e:
            call(param.get_param_int, "ROLL_LIMIT_DEG")
        self.assertIn(str(ParamResult.WRONG_TYPE.name), str(e.exception))
        names = [p.name for p in call(param.get_all_params).int_params]
        self.assertIn("SYSID_THISMAV", names)

    def test_mission_fence_and_rally_transfer(self):
        raw = MissionRaw(self.system)
        mission = [item(i, 16, 3, *geo(500.0 * i, 0.0), 100.0, 0) for i in range(4)]
        call(raw.upload_mission, mission)
        # MISSION_SET_CURRENT answered with MISSION_CURRENT; later calls still work.
        call(raw.set_current_mission_item, 2, timeout=5)
        current = wait_for(self.gcs, "MISSION_CURRENT", lambda m: m.seq == 2, timeout=5)
        self.assertIsNotNone(current, "MISSION_CURRENT reports item 2")
        back = call(raw.download_mission)
        self.assertEqual(len(back), 4)
        for a, b in zip(mission[1:], back[1:]):
            self.assertEqual((a.command, a.x, a.y), (b.command, b.x, b.y))
        fence = [
            item(0, 5004, 0, *geo(800.0, 300.0), 0.0, 1, params=(150.0, 0, 0, 0)),
            item(1, 5004, 0, *geo(1500.0, -200.0), 0.0, 1, params=(200.0, 0, 0, 0)),
        ]
        call(raw.upload_geofence, fence)
        back = call(raw.download_geofence)
        self.assertEqual([(b.command, round(b.param1)) for b in back], [(5004, 150), (5004, 200)])
        rally = [item(0, 5100, 3, *geo(-300.0, 0.0), 80.0, 2)]
        call(raw.upload_rally_points, rally)
        back = call(raw.download_rallypoints)
        self.assertEqual(len(back), 1)

    def test_hold_goto_and_return(self):
        action = Action(self.system)
        call(action.hold)
        self.assertEqual(self.mode(), 12, "hold is LOITER")
        self.assertEqual(call(self.telemetry.flight_mode), FlightMode.HOLD)
        # goto: DO_REPOSITION, flown in GUIDED to the point and circled there.
        lat, lon = geo(-1500.0, 1500.0)
        call(action.goto_location, lat, lon, ORIGIN[2] + 150.0, 0.0)
        self.assertEqual(self.mode(), 15, "goto flies in GUIDED")
        deadline = time.time() + 200.0 / SPEEDUP + 10
        closest = float("inf")
        while time.time() < deadline:
            g = fresh(self.gcs, "GLOBAL_POSITION_INT", timeout=2)
            if g is None:
                continue
            dn = (g.lat / 1e7 - lat) * 111_132.0
            de = (g.lon / 1e7 - lon) * 111_320.0 * math.cos(math.radians(lat))
            closest = min(closest, math.hypot(dn, de))
            if closest < 300 and abs(g.relative_alt / 1000.0 - 150.0) < 15:
                break
        self.assertLess(closest, 300.0, "reached the goto point's circle")
        call(action.return_to_launch)
        self.assertEqual(self.mode(), 11)
        self.assertEqual(call(self.telemetry.flight_mode), FlightMode.RETURN_TO_LAUNCH)


if __name__ == "__main__":
    unittest.main(verbosity=2)
