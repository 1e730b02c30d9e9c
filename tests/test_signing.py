"""MAVLink 2 signing of the autopilot link on the real binaries: cotiming-sitl with
`--signing-key` (as an ArduPlane with its key set before take-off), the daemon with
`autopilot_signing_key`, and a pymavlink ground station signing with the same key.

- Signed end to end, the mission is flown and arrives on time; every frame the ground station
  hears (the SITL's, and the daemon's routed through it) is signed with the key; strangers on
  the autopilot's port (unsigned, or signed with another key) get nothing, and their mode change
  never reaches the vehicle.
- A wrong key is refused both ways and the daemon says why; a key in the daemon only is said to
  the ground station; a key file that is missing, open to others or not a key stops either
  program at start (exit 2), never a fall back to unsigned.

Run: python3 tests/test_signing.py (after `cargo build --release`); tests/run does both.
"""

import os
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import COTIMING, SITL, Daemon, Sitl, command_long, connect, wait_for  # noqa: E402
from test_daemon import COMPANION, check_arrival, fly_mission  # noqa: E402

from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
SPEEDUP = 20
KEY = bytes(range(0xA0, 0xC0))
OTHER = bytes(range(0x10, 0x30))


def key_file(key, mode=0o600):
    fd, path = tempfile.mkstemp(prefix="cotiming-key-", suffix=".key")
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    os.chmod(path, mode)
    return path


def stranger_hears(port, key=None, link_id=5, seconds=2.0):
    """What a stranger on the vehicle's port hears while it sends heartbeats, a parameter
    list request and a change to MANUAL: the number of messages it got."""
    rogue = connect(port, sysid=254, compid=190, wait=False, key=key, link_id=link_id)
    got = 0
    deadline = time.time() + seconds
    while time.time() < deadline:
        rogue.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        rogue.mav.param_request_list_send(1, 1)
        command_long(rogue, mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)
        if rogue.recv_match(blocking=True, timeout=0.2) is not None:
            got += 1
    rogue.close()
    return got


class SignedLink(unittest.TestCase):
    def test_a_signed_autopilot_link_flies_the_mission_and_refuses_strangers(self):
        path = key_file(KEY)
        heard = {}

        def during(f, sitl, d):
            heard["unsigned"] = stranger_hears(sitl.port(1))
            heard["other key"] = stranger_hears(sitl.port(1), key=OTHER)

        try:
            f, out = fly_mission(
                self,
                SPEEDUP,
                extra=("--signing-key", path),
                daemon_config='autopilot_signing_key = "%s"' % path,
                key=KEY,
                during=during,
            )
        finally:
            os.unlink(path)
        s = f.gcs.mav.signing
        print(
            "signed: strangers heard %s; the ground station took %d signed frames, %d bad, %d unsigned refused"
            % (heard, s.goodsig_count, s.badsig_count, s.reject_count)
        )
        self.assertEqual(heard, {"unsigned": 0, "other key": 0}, "a stranger was answered")
        self.assertNotIn("someone else", out, "a stranger's mode change reached the vehicle")
        self.assertNotIn("frames rejected", out)
        self.assertGreater(s.goodsig_count, 1000)
        self.assertEqual((s.badsig_count, s.reject_count), (0, 0))
        check_arrival(self, f, "signed autopilot link")

    def test_a_wrong_key_is_refused_both_ways_and_said(self):
        """The SITL drops the daemon's frames, so (as an ArduPilot udpclient would not, but a
        UDP server that never learns the daemon does) it never answers: the daemon says it
        hears nothing, and why that may be."""
        ours, theirs = key_file(KEY), key_file(OTHER)
        try:
            with Sitl(speedup=str(SPEEDUP), extra=("--signing-key", ours)) as sitl:
                gcs = connect(sitl.port(1), key=KEY)
                with Daemon(sitl, extra_config='autopilot_signing_key = "%s"' % theirs) as d:
                    beat = wait_for(
                        gcs, "HEARTBEAT", lambda m: (m.get_srcSystem(), m.get_srcComponent()) == COMPANION, timeout=11.5
                    )
                    out = d.output()
        finally:
            os.unlink(ours)
            os.unlink(theirs)
        said = [line for line in out.splitlines() if "nothing heard from the autopilot" in line]
        print("wrong key: the daemon heard through the autopilot: %s; it said %s" % (beat is not None, said[:1]))
        self.assertIsNone(beat, "the autopilot passed on frames signed with another key")
        self.assertTrue(any("With signing on" in x for x in said), out)
        self.assertNotIn("autopilot link up", out)

    def test_a_key_in_the_daemon_only_is_said_to_the_ground_station(self):
        path = key_file(KEY)
        try:
            with Sitl(speedup=str(SPEEDUP)) as sitl:
                gcs = connect(sitl.port(1))
                with Daemon(sitl, extra_config='autopilot_signing_key = "%s"' % path) as d:
                    text = wait_for(
                        gcs,
                        "STATUSTEXT",
                        lambda m: m.get_srcComponent() == COMPANION[1] and "autopilot link:" in m.text,
                        timeout=5,
                    )
                    out = d.output()
        finally:
            os.unlink(path)
        print("key in the daemon only: the ground station heard %r" % (text.text if text else None))
        self.assertIsNotNone(text, out)
        self.assertIn("unsigned", text.text)

    def test_bad_keys_stop_both_programs(self):
        cases = [
            (key_file(KEY, 0o644), "chmod 600"),
            (key_file(b"short"), "not 64 hex digits"),
            ("/nonexistent/cotiming.key", "cannot read the signing key"),
        ]
        try:
            for path, says in cases:
                r = subprocess.run([SITL, "--signing-key", path, "--speedup", "1"], capture_output=True, text=True, timeout=10)
                self.assertEqual(r.returncode, 2, "SITL %s: %s" % (says, r.stderr))
                self.assertIn(says, r.stderr)
                work = tempfile.mkdtemp(prefix="cotiming-badkey-")
                cfg = os.path.join(work, "uav1.toml")
                with open(cfg, "w") as f:
                    f.write(
                        'system_id = 1\nautopilot = "127.0.0.1:9"\norigin = [40.2338, -111.6585, 1387.0]\n'
                        'autopilot_signing_key = "%s"\n' % path
                    )
                r = subprocess.run(
                    [COTIMING, "daemon", "--config", cfg, "--state-dir", work], capture_output=True, text=True, timeout=10
                )
                self.assertEqual(r.returncode, 2, "daemon %s: %s" % (says, r.stderr))
                self.assertIn(says, r.stderr)
                self.assertIn("uav1.toml:4", r.stderr, "the error points at the key's line")
                self.assertNotIn(KEY.hex(), r.stderr + r.stdout, "a key is never printed")
            print("bad keys: both programs exit 2 with the reason (%s)" % ", ".join(s for _, s in cases))
        finally:
            for path, _ in cases[:2]:
                os.unlink(path)


if __name__ == "__main__":
    unittest.main(verbosity=2)
