"""The team on a radio network, with the real binaries: three daemons whose team link is a
broadcast medium on loopback (tests/radio_medium.py) that cuts links one way, loses frames
per receiver, and carries a stranger's forged frames. Each test flies the paper's
simultaneous-arrival mission to the end and checks every UAV's arrival against its agreed
time.

- Signed (the default): UAV 1 never hears UAV 2 for the whole flight, 10% loss, and a
  forgery campaign (unsigned frames claiming UAV 2 and 3: a function for a new round, a
  heartbeat of mission 0xFFFFFFFF, rounds 0xFFFFFFFF) all along. Every forgery is refused by
  the signature; the team agrees through the one-way link and arrives on time.
- Unsigned (`insecure = true`, as said at WARN): UAVs 1 and 3 never hear each other (only
  through UAV 2), the roster names a UAV 4 that a stranger forges heartbeats for (a ghost),
  and counter forgeries arrive all along. The ghost is left out for want of a function, the
  counters are not followed, and the team arrives on time.

Run: python3 tests/test_radio.py (after `cargo build --release`); tests/run does both.
"""

import os
import sys
import tempfile
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from radio_medium import RadioMedium  # noqa: E402
from sitl_harness import Daemon, Sitl, connect, members_bytes, team_config, team_key  # noqa: E402
from test_team import (  # noqa: E402
    ALL, SPEEDUP, TEAM, Monitor, TeamRun, free_udp_port, mav, settled,
)


class RadioRun(TeamRun):
    """TeamRun over a RadioMedium: every daemon's only peer is its port of the medium."""

    def __init__(self, mission, signed=True, roster=(1, 2, 3), loss=0.0, cuts=()):
        super().__init__(mission)
        self.signed, self.roster, self.loss, self.cuts = signed, list(roster), loss, list(cuts)

    def __enter__(self):
        self.sitl = Sitl(vehicles=3, speedup=str(SPEEDUP), extra=["--config", os.path.join(TEAM, "sitl.toml")])
        self.sitl.__enter__()
        self.monitor = Monitor()
        self.monitor.start()
        ports = {i: free_udp_port() for i in (1, 2, 3)}
        self.radio = RadioMedium(ports, monitor=self.monitor.port, loss=self.loss, seed=5).__enter__()
        for to, frm in self.cuts:
            self.radio.cut(to, frm)
        key = team_key(tempfile.mkdtemp(prefix="cotiming-radio-")) if self.signed else None
        self.daemons = []
        for i in (1, 2, 3):
            team = team_config(key, self.roster, "127.0.0.1:%d" % ports[i],
                               ["127.0.0.1:%d" % self.radio.port_of(i)])
            params = {"COOP_V_MIN": 20.0, "COOP_V_MAX": 28.0, "COOP_TURN_RATE": 10.0, "COOP_KAPPA": 0.5}
            self.daemons.append(Daemon(self.sitl, sysid=i, params=params, extra_config=team).start())
        self.gcs = [connect(self.sitl.port(i)) for i in (1, 2, 3)]
        for k, g in enumerate(self.gcs):
            g.target_system = k + 1
        return self

    def __exit__(self, *exc):
        self.campaign_stop.set() if hasattr(self, "campaign_stop") else None
        self.radio.__exit__(*exc)
        return super().__exit__(*exc)

    def campaign(self, frames, period=0.2):
        """Injects `frames()` (a list of datagrams) every `period` s until the run ends."""
        self.campaign_stop = threading.Event()
        self.injected = 0

        def loop():
            while not self.campaign_stop.is_set():
                for d in frames():
                    self.radio.inject(d)
                    self.injected += 1
                time.sleep(period)

        threading.Thread(target=loop, daemon=True).start()


def forger(sysid):
    """An unsigned MAVLink 2 sender claiming `sysid`, component 191."""
    m = mav.MAVLink(None, srcSystem=sysid, srcComponent=191)
    m.robust_parsing = True
    return m


def counter_forgeries(run):
    """A function for a round far ahead, a heartbeat of mission 0xFFFFFFFF and of round
    0xFFFFFFFF, claiming UAVs 2 and 3 with their own incarnations as sniffed off the air (so
    they do not merely look like a second daemon with that id)."""
    out = []
    st = run.monitor.of("COOP_PEER")
    mission = st[-1][2].team_mission if st else 1
    for sid in (2, 3):
        inc = next((m.incarnation for _, s, m in reversed(st) if s == sid), 0xBAD)
        f = forger(sid)
        view = members_bytes(run.roster)
        out.append(f.coop_function_encode(1_800_000_000_000_000, 0, mission, 0xFFFFFFFF, inc, 0.0, 0.0,
                                          [200.0] + [0.0] * 9, [240.0] + [0.0] * 9, [0.05] + [0.0] * 9,
                                          [3e4] + [0.0] * 9, sid, 1, 0, 1, 0, view).pack(f))
        for m, r in ((0xFFFFFFFF, 1), (mission, 0xFFFFFFFF)):
            out.append(f.coop_peer_encode(0, 0, m, r, 0, inc, 0.0, mav.COOP_PEER_ACTIVE, mav.COOP_VOTE_NONE,
                                          view, [0] * 32, [0] * 32, [0] * 32, [0] * 32, [0] * 16, [0] * 16).pack(f))
    return out


class Radio(unittest.TestCase):
    def fly(self, run, label, view=ALL, campaign=None):
        """Prepares and starts the mission; `campaign` (frames to inject) runs from before the
        start in a signed team, and from the agreement on in an unsigned one (unsigned, a
        forged heartbeat before any mission is a forged MISSION_START: nothing tells it from
        a teammate's)."""
        run.prepare(self, view)
        if campaign and run.signed:
            run.campaign(campaign)
        w, t_agree = run.start(self)
        if campaign and not run.signed:
            first = w.status[0].round
            run.campaign(campaign)
            # The forgeries from here to the arrival; a ghost among them makes the team
            # re-agree, and leave it out: settled again on the three, later than before.
            ok = w.until(lambda w: w.status[0].round > first and settled(w, ALL), 30)
            self.assertTrue(ok, "no re-agreement without the ghost: %s\n%s" % (w.summary(), run.outputs()))
        a = run.check_agreement(self, w)
        print("%s: agreed in %.2f s of wall time (round %d)" % (label, t_agree, a["round"]))
        ok = w.until(lambda w: all(s == mav.COOP_STATE_ARRIVED for s in w.states()), 600 / SPEEDUP + 60)
        self.assertTrue(ok, "%s\n%s" % (w.summary(), run.outputs()))
        w.until(lambda w: False, 0.5)
        errs = run.check_arrivals(self, w, label=label)
        self.assertNotIn("panicked", run.outputs())
        print("%s: medium %s; %d forged frames injected" % (label, run.radio.stats, getattr(run, "injected", 0)))
        return w, errs

    def test_signed_team_flies_through_a_one_way_link_and_a_forgery_campaign(self):
        with RadioRun("simultaneous", signed=True, loss=0.1, cuts=[(1, 2)]) as run:
            w, _ = self.fly(run, "signed, one-way 2->1, 10% loss, forgeries",
                            campaign=lambda: counter_forgeries(run))
            out = run.daemons[0].output()
            self.assertIn("rejected", out, "the forgeries were counted as rejected")

    def test_unsigned_team_flies_through_a_relay_a_ghost_and_counter_forgeries(self):
        with RadioRun("simultaneous", signed=False, roster=(1, 2, 3, 4), cuts=[(1, 3), (3, 1)]) as run:

            def ghost_and_counters():
                g = forger(4)
                hb = g.coop_peer_encode(0, 0, 0, 0, 0, 0x6057, 0.0, mav.COOP_PEER_READY, mav.COOP_VOTE_NONE,
                                        members_bytes([1, 2, 3, 4]), [0] * 32, [0] * 32, [0] * 32, [0] * 32,
                                        [0] * 16, [0] * 16).pack(g)
                return [hb] + counter_forgeries(run)

            # The ghost (in the roster, forged alive from the agreement on) is counted until a
            # round leaves it out for want of a function.
            w, _ = self.fly(run, "insecure, 1 and 3 only through 2, a ghost, forgeries",
                            campaign=ghost_and_counters)
            said = "\n".join(d.output() for d in run.daemons)
            self.assertIn("team link UNSIGNED", said)
            self.assertIn("no function from UAV 4", said)
            for s in w.status:
                self.assertLess(s.team_mission, 1000, "a forged mission number was followed")


if __name__ == "__main__":
    unittest.main(verbosity=2)
