"""The daemon's autopilot link over every endpoint kind a companion computer uses, each
flying the whole mission on cotiming-sitl through a bridge (tests/link_bridge.py):

- `udpin:` answered from wherever the autopilot sends (ArduPlane's `udpclient` sends from an
  ephemeral port and expects an answer);
- `tcp:` as a client of a TCP server (ArduPilot SITL's `tcp:PORT`), which reconnects when the
  server drops it mid-flight and still arrives on time;
- `serial:` on a pseudo-terminal, the UART wiring of a companion computer.

Run: python3 tests/test_endpoints.py (after `cargo build --release`); tests/run does both.
"""

import os
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from link_bridge import Bridge  # noqa: E402
from sitl_harness import free_base_port  # noqa: E402
from test_daemon import check_arrival, fly_mission  # noqa: E402

SPEEDUP = 20


class Endpoints(unittest.TestCase):
    def fly(self, kind, during=None):
        bridges = []

        def link(sitl):
            daemon_port = free_base_port(1) if kind == "udpclient" else None
            b = Bridge(sitl.port(1), kind, daemon_port)
            bridges.append(b)
            return b

        f, out = fly_mission(self, SPEEDUP, during=during, link=link)
        b = bridges[0]
        print("%s (%s): %d bytes to the daemon, %d from it" % (kind, b.endpoint, b.bytes_to_daemon, b.bytes_from_daemon))
        return f, out, b

    def test_udpin_answers_the_autopilot_where_it_sends_from(self):
        f, out, b = self.fly("udpclient")
        check_arrival(self, f, "udpin")
        self.assertGreater(b.bytes_from_daemon, 10_000, "the daemon answered the autopilot's address")

    def test_tcp_client_reconnects_when_the_server_drops_it(self):
        state = {}

        def during(f, sitl, d):
            bridge = state["bridge"]
            # 20 s of simulated flight, then the server drops the daemon and refuses it for
            # 0.5 s wall (10 s simulated): the aircraft flies its last setpoint meanwhile.
            f.until(lambda f: False, 20.0 / SPEEDUP)
            before = bridge.connections
            bridge.drop(refuse_for=0.5)
            t0 = time.time()
            ok = f.until(lambda f: bridge.connections > before, 10)
            state["reconnect"] = time.time() - t0
            self.assertTrue(ok, "the daemon reconnected:\n" + d.output()[-2000:])

        def link(sitl):
            b = Bridge(sitl.port(1), "tcp")
            state["bridge"] = b
            return b

        f, out = fly_mission(self, SPEEDUP, during=during, link=link)
        print("tcp: reconnected %.2f s wall after the drop (0.5 s refused)" % state["reconnect"])
        self.assertRegex(out, r"autopilot link: tcp:\S+ (closed|failed .*); reconnecting")
        self.assertLess(state["reconnect"], 3.0)
        check_arrival(self, f, "tcp with a reconnect")

    def test_serial_on_a_pseudo_terminal(self):
        f, out, b = self.fly("pty")
        self.assertIn("connected to serial:", out)
        check_arrival(self, f, "serial")


if __name__ == "__main__":
    unittest.main(verbosity=2)
