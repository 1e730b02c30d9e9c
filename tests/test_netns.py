"""The team on separate hosts: the SITL and each `cotiming daemon` in its own network namespace
(`ip netns`), joined by veth pairs to a bridge in another, with `tc netem` delay, jitter (so
reordering) and loss on every UAV's link each way. The team link is MAVLink 2 signed. The team
crosses a real network stack, addresses and all, not loopback: the simultaneous mission must be
agreed and flown on time as on loopback.

Where the kernel has no netem (this sandbox's: "Specified qdisc kind is unknown"), the loss,
delay and reordering go on the team link only, through one seeded relay per ordered pair of
daemons (tests/lossy_relay.py, on the ground station's host), and the test says so.

Needs root (or CAP_NET_ADMIN) and iproute2; where the machine refuses to create namespaces the
test is skipped, saying so.

Run: python3 tests/test_netns.py (after `cargo build --release`); tests/run does both.
"""

import os
import shutil
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from lossy_relay import LossyRelay  # noqa: E402
from sitl_harness import Daemon, Sitl, connect  # noqa: E402
from test_team import TEAM, Monitor, TeamRun, mav  # noqa: E402

PREFIX = "ct%d" % (os.getpid() % 10000)
NET = "10.77.%d" % (os.getpid() % 200 + 20)
SITL_IP = NET + ".1"
GCS_IP = NET + ".254"
NETEM = ["delay", "10ms", "3ms", "loss", "3%"]
RELAY = dict(loss=0.05, dup=0.02, max_delay=0.02)


def ip(*args, ns=None):
    cmd = ["ip"] + (["-n", ns] if ns else []) + list(args)
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise OSError("%s: %s" % (" ".join(cmd), r.stderr.strip()))


class Hosts:
    """Namespaces `<prefix>-sitl`, `-uav1..3` and the bridge `-br`; this process (the ground
    station and the team monitor) reaches them from the root namespace at GCS_IP."""

    def __init__(self):
        self.made = []
        self.br = PREFIX + "-br"
        self.netem = True
        self.why_no_netem = None

    def add(self, name, addr, netem):
        ns = "%s-%s" % (PREFIX, name)
        ip("netns", "add", ns)
        self.made.append(ns)
        a, b = "%s%sa" % (PREFIX, name), "%s%sb" % (PREFIX, name)
        ip("link", "add", a, "type", "veth", "peer", "name", b)
        ip("link", "set", a, "netns", ns)
        ip("link", "set", b, "netns", self.br)
        ip("link", "set", b, "master", "br0", "up", ns=self.br)
        ip("link", "set", "lo", "up", ns=ns)
        ip("addr", "add", addr + "/24", "dev", a, ns=ns)
        ip("link", "set", a, "up", ns=ns)
        if netem and self.netem:
            # Each way: out of the host, and out of the bridge towards it.
            for where, dev in ((ns, a), (self.br, b)):
                r = subprocess.run(["ip", "netns", "exec", where, "tc", "qdisc", "add", "dev", dev, "root", "netem"]
                                   + NETEM, capture_output=True, text=True)
                if r.returncode != 0:
                    self.netem = False
                    self.why_no_netem = r.stderr.strip()
                    break
        return ["ip", "netns", "exec", ns]

    def __enter__(self):
        try:
            return self._make()
        except BaseException:
            self.__exit__()
            raise

    def _make(self):
        ip("netns", "add", self.br)
        self.made.append(self.br)
        ip("link", "add", "br0", "type", "bridge", ns=self.br)
        ip("link", "set", "br0", "up", ns=self.br)
        self.sitl = self.add("sitl", SITL_IP, False)
        self.uav = [self.add("uav%d" % i, "%s.%d" % (NET, 10 + i), True) for i in range(1, 4)]
        g, gb = PREFIX + "gcs", PREFIX + "gcsb"
        ip("link", "add", g, "type", "veth", "peer", "name", gb)
        ip("link", "set", gb, "netns", self.br)
        ip("link", "set", gb, "master", "br0", "up", ns=self.br)
        ip("addr", "add", GCS_IP + "/24", "dev", g)
        ip("link", "set", g, "up")
        return self

    def __exit__(self, *exc):
        for ns in reversed(self.made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        return False


def can_make_namespaces():
    if shutil.which("ip") is None or shutil.which("tc") is None:
        return "iproute2 (ip, tc) is not installed"
    r = subprocess.run(["ip", "netns", "add", PREFIX + "-probe"], capture_output=True, text=True)
    if r.returncode != 0:
        return "this machine refuses to create network namespaces (%s): needs root or CAP_NET_ADMIN" % r.stderr.strip()
    subprocess.run(["ip", "netns", "del", PREFIX + "-probe"], capture_output=True)
    return None


class NetnsTeamRun(TeamRun):
    """TeamRun with every process on its own host and a signed team link."""

    def __init__(self, mission, hosts):
        super().__init__(mission)
        self.hosts = hosts

    def __enter__(self):
        h = self.hosts
        self.sitl = Sitl(vehicles=3, speedup="10", extra=["--config", os.path.join(TEAM, "sitl.toml")],
                         prefix=h.sitl, host=SITL_IP)
        self.sitl.__enter__()
        self.monitor = Monitor(host=GCS_IP)
        self.monitor.start()
        key = os.urandom(32).hex()
        # The monitor checks the signatures (pymavlink's own signing): what it decodes passed.
        self.monitor.parser.signing.secret_key = bytes.fromhex(key)
        self.relays = {}
        if not h.netem:
            for i in range(1, 4):
                for j in range(1, 4):
                    if i != j:
                        r = LossyRelay(14600, loss=RELAY["loss"], dup=RELAY["dup"], max_delay=RELAY["max_delay"],
                                       seed=10 * i + j, host=GCS_IP, target_host="%s.%d" % (NET, 10 + j))
                        self.relays[(i, j)] = r.__enter__()
        self.daemons = []
        for i in range(1, 4):
            if self.relays:
                peers = ['"%s:%d"' % (GCS_IP, self.relays[(i, j)].port) for j in range(1, 4) if j != i]
            else:
                peers = ['"%s.%d:14600"' % (NET, 10 + j) for j in range(1, 4) if j != i]
            peers.append('"%s:%d"' % (GCS_IP, self.monitor.port))
            workdir = tempfile.mkdtemp(prefix="cotiming-netns-")
            with open(os.path.join(workdir, "team.key"), "w") as f:
                f.write(key)
            os.chmod(os.path.join(workdir, "team.key"), 0o600)
            team = '[team]\nmembers = [1, 2, 3]\nbind = "%s.%d:14600"\npeers = [%s]\nsigning_key = "team.key"\n' % (
                NET, 10 + i, ", ".join(peers))
            params = {"COOP_V_MIN": 20.0, "COOP_V_MAX": 28.0, "COOP_TURN_RATE": 10.0, "COOP_KAPPA": 0.5}
            d = Daemon(self.sitl, sysid=i, workdir=workdir, params=params, extra_config=team, prefix=h.uav[i - 1])
            self.daemons.append(d.start())
        self.gcs = [connect(self.sitl.port(i), host=SITL_IP) for i in range(1, 4)]
        for k, g in enumerate(self.gcs):
            g.target_system = k + 1
        return self

    def __exit__(self, *exc):
        super().__exit__(*exc)
        for r in self.relays.values():
            r.__exit__(*exc)
        return False


class SeparateHosts(unittest.TestCase):
    def test_a_signed_team_on_separate_hosts_through_netem_arrives_on_time(self):
        why = can_make_namespaces()
        if why:
            raise unittest.SkipTest(why)
        with Hosts() as hosts:
            with NetnsTeamRun("simultaneous", hosts) as run:
                run.prepare(self)
                w, t_agree = run.start(self)
                a = run.check_agreement(self, w)
                if hosts.netem:
                    how = "netem %s each way on every link" % " ".join(NETEM)
                else:
                    how = ("no netem in this kernel (%s): team link through relays, %s each way"
                           % (hosts.why_no_netem, RELAY))
                print("separate hosts (%s; signed): agreed in %.2f s of wall time (round %d)" % (how, t_agree, a["round"]))
                ok = w.until(lambda w: all(s == mav.COOP_STATE_ARRIVED for s in w.states()), 600 / 10 + 60)
                self.assertTrue(ok, "%s\n%s" % (w.summary(), run.outputs()))
                w.until(lambda w: False, 0.5)
                errs = run.check_arrivals(self, w, label="separate hosts")
                out = run.outputs()
                self.assertNotIn("panicked", out)
                # Every frame the monitor decoded passed pymavlink's signature check, and none failed.
                peers = run.monitor.of("COOP_PEER")
                sig = run.monitor.parser.signing
                print("monitor: %d COOP_PEER, signatures good %d, bad %d" % (len(peers), sig.goodsig_count, sig.badsig_count))
                self.assertTrue(peers and all(m.get_signed() for _, _, m in peers))
                self.assertEqual(sig.badsig_count, 0)
                print("separate hosts: arrival errors %s s" % ["%+.2f" % e for e in errs])
                if run.relays:
                    dropped = sum(r.stats["dropped"] for r in run.relays.values())
                    sent = sum(r.stats["up"] + r.stats["down"] for r in run.relays.values())
                    print("team link relays: %d of %d datagrams dropped" % (dropped, sent))
                    self.assertGreater(dropped, 0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
