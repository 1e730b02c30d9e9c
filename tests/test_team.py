"""pymavlink scripted tests of the team on the real binaries: one cotiming-sitl with the
paper's three vehicles (configs/team/sitl.toml) and three `cotiming daemon`s on loopback,
driven over MAVLink only, as a ground station would: each vehicle gets its mission and fence
by the mission protocol, each daemon its window (COOP_DELTA, COOP_TAU) by PARAM_SET, and
MISSION_START goes to UAV 1 alone, which starts the team's mission.

The team link is signed (a key made by `cotiming keygen`) and watched by a monitor socket
that every daemon counts among its peers: the test decodes COOP_FUNCTION and the votes in
COOP_PEER with the mavgen module of the project's XML, recomputes the digest, and checks that
every vote is the brute-force optimum of exactly the functions on the wire.

Run: python3 tests/test_team.py (after `cargo build --release`); tests/run does both.
"""

import hashlib
import math
import os
import socket
import struct
import sys
import tempfile
import threading
import time
import tomllib
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import (  # noqa: E402
    ROOT, Daemon, Sitl, connect, load_dialect, members_bytes, set_param, start_mission, team_config,
    team_key, upload, wait_for, write,
)

ALL = members_bytes([1, 2, 3])
CHUNK = 10  # pieces per COOP_FUNCTION

mav = load_dialect()

from pymavlink import mavutil, mavwp  # noqa: E402

TEAM = os.path.join(ROOT, "configs", "team")
SPEEDUP = 20
START_MS = 5_000
ORIGIN = (40.2338, -111.6585)
R_EARTH = 6378137.0


def scenario(name):
    with open(os.path.join(ROOT, "configs", "scenarios", name + ".toml"), "rb") as fh:
        return tomllib.load(fh)


def local(lat, lon):
    """North, east (m) from the origin (equirectangular: centimetres over 5 km)."""
    n = math.radians(lat - ORIGIN[0]) * R_EARTH
    e = math.radians(lon - ORIGIN[1]) * R_EARTH * math.cos(math.radians(ORIGIN[0]))
    return n, e


def geo(n, e):
    lat = ORIGIN[0] + math.degrees(n / R_EARTH)
    lon = ORIGIN[1] + math.degrees(e / (R_EARTH * math.cos(math.radians(ORIGIN[0]))))
    return lat, lon


TARGET = local(*[float(x) for x in open(os.path.join(TEAM, "mission1.txt")).read().split("\n")[2].split("\t")[8:10]])


def mission_items(i):
    wp = mavwp.MAVWPLoader()
    wp.load(os.path.join(TEAM, "mission%d.txt" % i))
    return [wp.wp(k) for k in range(wp.count())]


def fence_items(text=None):
    f = mavwp.MissionItemProtocol_Fence()
    f.load(write("fence.txt", text) if text else os.path.join(TEAM, "fence.txt"))
    return [f.item(k) for k in range(f.count())]


def fence_with(extra):
    """configs/team/fence.txt with more exclusion circles (north, east, radius)."""
    lines = open(os.path.join(TEAM, "fence.txt")).read().rstrip("\n").split("\n")
    for n, e, r in extra:
        lat, lon = geo(n, e)
        lines.append("%d\t0\t0\t5004\t%g\t0\t0\t0\t%.7f\t%.7f\t0\t1" % (len(lines) - 1, r, lat, lon))
    return "\n".join(lines) + "\n"


def free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Monitor(threading.Thread):
    """A silent peer on the team link: decodes everything the daemons send to all peers."""

    def __init__(self, host="127.0.0.1"):
        super().__init__(daemon=True)
        self.host = host
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.msgs = []  # (wall time, sysid, message)
        self.lock = threading.Lock()
        self.running = True

    def run(self):
        while self.running:
            try:
                data, _ = self.sock.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            for m in self.parser.parse_buffer(data) or []:
                with self.lock:
                    self.msgs.append((time.time(), m.get_srcSystem(), m))

    def stop(self):
        self.running = False
        self.join(2)
        self.sock.close()

    def of(self, mtype):
        with self.lock:
            return [(t, s, m) for t, s, m in self.msgs if m.get_type() == mtype]


def functions_of(monitor, mission, rnd):
    """Each sender's coordination function of one round, reassembled from its chunks."""
    chunks = {}
    for _, _, m in monitor.of("COOP_FUNCTION"):
        if m.team_mission == mission and m.round == rnd:
            chunks.setdefault(m.sender, {})[m.chunk] = m
    out = {}
    for sender, cs in chunks.items():
        first = cs[min(cs)]
        if len(cs) != first.chunks:
            continue
        pieces = []
        for k in range(first.chunks):
            c = cs[k]
            here = min(CHUNK, first.count - CHUNK * k)
            for j in range(here):
                pieces.append((c.theta_min[j], c.theta_max[j], c.a[j], c.b[j]))
        out[sender] = dict(t0_us=first.t0_unix_usec, ts_min_us=first.ts_min_unix_usec, delta=first.delta,
                           tau=first.tau, flags=first.flags, view=list(first.view), pieces=pieces)
    return out


def f32(x):
    return struct.pack("<f", x)


def digest(mission, rnd, members, functions):
    """The README's digest: SHA-256 over the round and its functions as on the wire."""
    h = hashlib.sha256()
    h.update(struct.pack("<II", mission, rnd) + bytes(members))
    for sender in sorted(functions):
        f = functions[sender]
        h.update(struct.pack("<BQQ", sender, f["t0_us"], f["ts_min_us"]))
        h.update(f32(f["delta"]) + f32(f["tau"]))
        h.update(struct.pack("<BB", f["flags"], len(f["pieces"])))
        for p in f["pieces"]:
            h.update(b"".join(f32(x) for x in p))
    return h.digest()[:16]


def brute_force(functions):
    """The team optimum over every combination of one piece per UAV (golden section on each
    convex sum), in times relative to the earliest t0: (cost, Ts absolute)."""
    ids = sorted(functions)
    t_ref = min(functions[i]["t0_us"] for i in ids) * 1e-6
    fs = []
    for i in ids:
        f = functions[i]
        s = f["delta"] - (f["t0_us"] * 1e-6 - t_ref)
        fs.append((s, f["tau"], f["pieces"]))

    def h(p, s, tau, ts):
        lo = max(p[0], ts + s)
        hi = min(p[1], ts + s + tau)
        a, b = p[2], p[3]
        st = math.sqrt(b / a) if a > 0 and b > 0 else (0.0 if b == 0 else float("inf"))
        th = min(max(st, lo), hi)
        return a * th + b / th

    best = None
    g = (math.sqrt(5) - 1) / 2

    def rec(k, chosen):
        nonlocal best
        if k == len(fs):
            lo = max(p[0] - s - tau for (s, tau, _), p in zip(fs, chosen))
            hi = min(p[1] - s for (s, tau, _), p in zip(fs, chosen))
            if lo > hi:
                return

            def F(ts):
                return sum(h(p, s, tau, ts) for (s, tau, _), p in zip(fs, chosen))

            cands = [(F(lo), lo), (F(hi), hi)]
            a, b = lo, hi
            while b - a > 1e-9:
                x1, x2 = b - g * (b - a), a + g * (b - a)
                f1, f2 = F(x1), F(x2)
                cands += [(f1, x1), (f2, x2)]
                if f1 <= f2:
                    b = x2
                else:
                    a = x1
            m = min(cands)
            if best is None or m[0] < best[0]:
                best = m
            return
        for p in fs[k][2]:
            rec(k + 1, chosen + [p])

    rec(0, [])
    return None if best is None else (best[0], best[1] + t_ref)


class Watch:
    """Follows the three vehicles and their daemons from the ground station's connections:
    COOP_STATUS, STATUSTEXT, and each aircraft's closest approach to the target."""

    def __init__(self, gcs):
        self.gcs = gcs
        n = len(gcs)
        self.status = [None] * n
        self.texts = [[] for _ in range(n)]
        self.prev = [None] * n
        self.closest = [(float("inf"), None)] * n
        self.track = [[] for _ in range(n)]
        self.boot = 0.0
        self.last_hb = 0.0

    def poll(self):
        if time.time() - self.last_hb >= 1.0:
            self.last_hb = time.time()
            for c in self.gcs:
                c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        got = False
        for i, c in enumerate(self.gcs):
            while True:
                m = c.recv_match(type=["GLOBAL_POSITION_INT", "COOP_STATUS", "STATUSTEXT"], blocking=False)
                if m is None:
                    break
                got = True
                src = m.get_srcSystem()
                if src != i + 1:
                    continue
                t = m.get_type()
                if t == "COOP_STATUS":
                    self.status[i] = m
                elif t == "STATUSTEXT":
                    if m.id != 0 and m.chunk_seq > 0 and self.texts[i]:
                        self.texts[i][-1] += m.text
                    else:
                        self.texts[i].append(m.text)
                elif m.get_srcComponent() == 1:
                    self.position(i, m)
        if not got:
            time.sleep(0.005)

    def position(self, i, m):
        boot = m.time_boot_ms / 1000.0
        self.boot = max(self.boot, boot)
        n, e = local(m.lat * 1e-7, m.lon * 1e-7)
        vn, ve = m.vx / 100.0, m.vy / 100.0
        self.track[i].append((boot, n, e))
        if self.prev[i] is not None:
            pt, pn, pe, pvn, pve = self.prev[i]
            en, ee = pn - TARGET[0], pe - TARGET[1]
            vv = pvn * pvn + pve * pve
            dt = 0.0 if vv == 0 else max(0.0, min(boot - pt, -(en * pvn + ee * pve) / vv))
            d = math.hypot(en + pvn * dt, ee + pve * dt)
            if d < self.closest[i][0]:
                self.closest[i] = (d, pt + dt)
        self.prev[i] = (boot, n, e, vn, ve)

    def until(self, cond, timeout):
        deadline = time.time() + timeout
        while time.time() < deadline:
            self.poll()
            if cond(self):
                return True
        return False

    def states(self):
        return [None if s is None else s.state for s in self.status]

    def summary(self):
        return "\n".join("UAV %d: %s" % (i + 1, t[-8:]) for i, t in enumerate(self.texts))


def settled(w, members, uavs=(1, 2, 3)):
    """Every UAV flies the same round, of these members, and nothing is being agreed."""
    st = [w.status[i - 1] for i in uavs]
    if any(s is None or s.round == 0 for s in st):
        return False
    return all((s.team_mission, s.round, list(s.members), s.ts_unix_usec, s.round_pending)
               == (st[0].team_mission, st[0].round, members, st[0].ts_unix_usec, st[0].round)
               for s in st)


class TeamRun:
    """One SITL with three vehicles, three daemons with a monitor on their team link."""

    def __init__(self, mission):
        sc = scenario(mission)
        self.delta = sc["timing"]["delta_s"]
        self.tau = sc["timing"]["tau_s"]
        self.mission = mission

    def __enter__(self):
        self.sitl = Sitl(vehicles=3, speedup=str(SPEEDUP), extra=["--config", os.path.join(TEAM, "sitl.toml")])
        self.sitl.__enter__()
        self.monitor = Monitor()
        self.monitor.start()
        ports = [free_udp_port() for _ in range(3)]
        self.daemons = []
        key = team_key(tempfile.mkdtemp(prefix="cotiming-team-"))
        for i in range(1, 4):
            peers = ["127.0.0.1:%d" % ports[j - 1] for j in range(1, 4) if j != i]
            peers.append("127.0.0.1:%d" % self.monitor.port)
            team = team_config(key, [1, 2, 3], "127.0.0.1:%d" % ports[i - 1], peers)
            params = {"COOP_V_MIN": 20.0, "COOP_V_MAX": 28.0, "COOP_TURN_RATE": 10.0, "COOP_KAPPA": 0.5}
            d = Daemon(self.sitl, sysid=i, params=params, extra_config=team)
            self.daemons.append(d.start())
        self.gcs = [connect(self.sitl.port(i)) for i in range(1, 4)]
        for k, g in enumerate(self.gcs):
            g.target_system = k + 1
        return self

    def __exit__(self, *exc):
        for d in self.daemons:
            d.stop()
        self.monitor.stop()
        self.sitl.__exit__(*exc)
        return False

    def prepare(self, tc, view=ALL):
        for i, g in enumerate(self.gcs):
            tgt = (i + 1, 1)
            a = upload(g, mission_items(i + 1), mav.MAV_MISSION_TYPE_MISSION, target=tgt)
            tc.assertEqual(a.type, mav.MAV_MISSION_ACCEPTED)
            a = upload(g, fence_items(), mav.MAV_MISSION_TYPE_FENCE, target=tgt)
            tc.assertEqual(a.type, mav.MAV_MISSION_ACCEPTED)
            for name, v in (("COOP_DELTA", self.delta[i]), ("COOP_TAU", self.tau[i])):
                pv = set_param(g, name, v, sysid=i + 1, tries=5)
                tc.assertIsNotNone(pv, name)
                tc.assertAlmostEqual(pv.param_value, v, places=4)
        tc.assertTrue(wait_for(self.gcs[0], "SYSTEM_TIME", lambda m: m.time_boot_ms >= START_MS, timeout=30))
        # Every daemon has its stores and hears the others ready (COOP_STATUS view), as an
        # operator would check before starting.
        time.sleep(0.5)
        w = Watch(self.gcs)
        tc.assertTrue(w.until(lambda w: all(s is not None and list(s.view) == view for s in w.status), 15),
                      "not ready: %s\n%s" % ([s and list(s.view)[:1] for s in w.status], self.outputs()))

    def start(self, tc):
        """MISSION_START to UAV 1 only; returns the Watch once every UAV flies, and the wall
        time from the start to the team's agreement."""
        t0 = time.time()
        ack = start_mission(self.gcs[0], sysid=1, timeout=30)
        tc.assertIsNotNone(ack)
        tc.assertEqual(ack.result, mav.MAV_RESULT_ACCEPTED)
        w = Watch(self.gcs)
        agreed = w.until(lambda w: settled(w, ALL), 20)
        t_agree = time.time() - t0
        tc.assertTrue(agreed, "no agreement: %s\n%s" % (w.states(), self.outputs()))
        return w, t_agree

    def outputs(self):
        return "\n".join("--- daemon %d:\n%s" % (i + 1, d.output()[-2500:]) for i, d in enumerate(self.daemons))

    def check_agreement(self, tc, w, members=(1, 2, 3)):
        """The agreed round is the same at every member, its times meet the windows, and the
        decision on the wire is the optimum of exactly the functions on the wire."""
        st = [w.status[i - 1] for i in members]
        rnd, mission, mask = st[0].round, st[0].team_mission, list(st[0].members)
        tc.assertEqual(mask, members_bytes(members))
        for s in st:
            tc.assertEqual((s.team_mission, s.round, list(s.members)), (mission, rnd, mask))
            tc.assertEqual(s.ts_unix_usec, st[0].ts_unix_usec)
        ts = st[0].ts_unix_usec * 1e-6
        for i, s in zip(members, st):
            arr = s.arrival_unix_usec * 1e-6 - ts
            tc.assertGreaterEqual(arr, self.delta[i - 1] - 1e-3, "UAV %d window" % i)
            tc.assertLessEqual(arr, self.delta[i - 1] + self.tau[i - 1] + 1e-3, "UAV %d window" % i)
        fs = functions_of(self.monitor, mission, rnd)
        tc.assertEqual(sorted(fs), list(members))
        for f in fs.values():
            tc.assertEqual(f["view"], mask, "a function of another view")
        want = [(s, m) for _, s, m in self.monitor.of("COOP_PEER")
                if m.team_mission == mission and m.round == rnd and m.vote_status != mav.COOP_VOTE_NONE]
        tc.assertEqual(sorted({s for s, _ in want}), list(members))
        d = digest(mission, rnd, mask, fs)
        for s, m in want:
            tc.assertEqual(bytes(m.vote_digest), d, "UAV %d voted on other functions" % s)
            tc.assertEqual(m.vote_status, mav.COOP_VOTE_OK)
            tc.assertEqual((m.vote_ts_unix_usec, m.vote_cost), (want[0][1].vote_ts_unix_usec, want[0][1].vote_cost))
        cost, ts_bf = brute_force(fs)
        dec = want[0][1]
        tc.assertLess(abs(dec.vote_cost - cost), 1e-5 * cost, "decision %.6f vs brute force %.6f" % (dec.vote_cost, cost))
        tc.assertLess(abs(dec.vote_ts_unix_usec * 1e-6 - ts), 1e-6)
        return dict(round=rnd, ts=ts, cost=dec.vote_cost, brute=cost, ts_brute=ts_bf, functions=fs, mission=mission)

    def check_arrivals(self, tc, w, members=(1, 2, 3), label=""):
        errs = []
        for i in members:
            s = w.status[i - 1]
            tc.assertEqual(s.state, mav.COOP_STATE_ARRIVED, "UAV %d: %s" % (i, w.texts[i - 1][-4:]))
            dist, at = w.closest[i - 1]
            err = at - s.arrival_boot_ms / 1000.0
            print("%s UAV %d: agreed arrival %.2f s (boot), closest approach %.1f m at %.2f s: error %+.2f s"
                  % (label, i, s.arrival_boot_ms / 1000.0, dist, at, err))
            tc.assertLess(dist, 30.0)
            tc.assertLess(abs(err), 1.0, "UAV %d arrived %.2f s off its agreed time" % (i, err))
            errs.append(err)
        sys.stdout.flush()
        return errs


class Missions(unittest.TestCase):
    def fly(self, mission):
        with TeamRun(mission) as run:
            run.prepare(self)
            w, t_agree = run.start(self)
            a = run.check_agreement(self, w)
            arrivals = [(w.status[i].arrival_unix_usec * 1e-6 - a["ts"]) for i in range(3)]
            print("%s: agreed in %.2f s of wall time (round %d): Ts, arrivals Ts+%s s; decision cost %.6f = brute force %.6f"
                  % (mission, t_agree, a["round"], ["%.2f" % x for x in arrivals], a["cost"], a["brute"]))
            ok = w.until(lambda w: all(s == mav.COOP_STATE_ARRIVED for s in w.states()), 600 / SPEEDUP + 60)
            self.assertTrue(ok, "%s\n%s" % (w.summary(), run.outputs()))
            w.until(lambda w: False, 0.5)
            run.check_arrivals(self, w, label=mission)
            self.assertNotIn("panicked", run.outputs())

    def test_simultaneous(self):
        self.fly("simultaneous")

    def test_tight(self):
        self.fly("tight")

    def test_loose(self):
        self.fly("loose")


def geojson_track(d):
    import json

    with open(os.path.join(d.workdir, "uav%d.geojson" % d.sysid)) as fh:
        doc = json.load(fh)
    for feat in doc["features"]:
        if feat["properties"]["kind"] == "trajectory":
            return [local(lat, lon) for lon, lat in feat["geometry"]["coordinates"]]
    return None


class Changes(unittest.TestCase):
    def test_popup_threat_makes_the_team_re_agree_and_arrive_on_time(self):
        with TeamRun("simultaneous") as run:
            run.prepare(self)
            w, _ = run.start(self)
            first = run.check_agreement(self, w)
            ts = first["ts"]
            # 40% of the way, a 150 m threat on UAV 2's path ahead, in its fence only, where
            # every UAV can still turn away from it: at least 1.2 km from each (its radius, two
            # 160 m entry turns and the ~10 s of flight before the re-plan starts, with room).
            # Closer, the team crosses its edge and says so (team_sim.rs tests that case).
            t_flight = w.status[1].arrival_boot_ms / 1000.0 - w.boot
            self.assertTrue(w.until(lambda w: w.boot >= w.status[1].arrival_boot_ms / 1000.0 - 0.6 * t_flight, 60))
            track = geojson_track(run.daemons[1])
            here = [w.track[i][-1][1:] for i in range(3)]
            far = [p for p in track[int(0.6 * len(track)):]
                   if min(math.hypot(p[0] - a, p[1] - b) for a, b in here) >= 1200.0]
            self.assertTrue(far, "no point of UAV 2's track is 1.2 km from every UAV: %s" % here)
            n, e = far[0]
            t_up = time.time()
            a = upload(run.gcs[1], fence_items(fence_with([(n, e, 150)])), mav.MAV_MISSION_TYPE_FENCE, target=(2, 1))
            self.assertEqual(a.type, mav.MAV_MISSION_ACCEPTED)
            ok = w.until(lambda w: w.status[0].round > first["round"] and settled(w, ALL), 30)
            self.assertTrue(ok, "no re-agreement: %s\n%s" % (w.summary(), run.outputs()))
            again = run.check_agreement(self, w)
            print("pop-up threat: re-agreed in %.2f s of wall time (round %d -> %d), Ts moved %+.2f s"
                  % (time.time() - t_up, first["round"], again["round"], again["ts"] - ts))
            self.assertTrue(any("pop-up threat" in t for t in w.texts[0]), w.texts[0])
            for d in run.daemons:
                clear = min(math.hypot(a - n, b - e) for a, b in geojson_track(d))
                self.assertGreater(clear, 150.0, "UAV %d's plan passes %.0f m from the pop-up" % (d.sysid, clear))
            ok = w.until(lambda w: all(s == mav.COOP_STATE_ARRIVED for s in w.states()), 600 / SPEEDUP + 60)
            self.assertTrue(ok, "%s\n%s" % (w.summary(), run.outputs()))
            w.until(lambda w: False, 0.5)
            for i in range(3):
                flown = min(math.hypot(a - n, b - e) for _, a, b in w.track[i][len(w.track[i]) // 2:])
                self.assertGreater(flown, 150.0, "UAV %d flew %.0f m from the pop-up" % (i + 1, flown))
            run.check_arrivals(self, w, label="pop-up")

    def test_killed_daemon_the_others_re_agree_and_arrive(self):
        with TeamRun("tight") as run:
            run.prepare(self)
            w, _ = run.start(self)
            first = run.check_agreement(self, w)
            self.assertTrue(w.until(lambda w: w.boot >= w.status[0].arrival_boot_ms / 1000.0 - 250, 60))
            run.daemons[2].kill()
            t_kill = time.time()
            ok = w.until(lambda w: w.status[0].round > first["round"] and settled(w, members_bytes([1, 2]), (1, 2)), 15)
            took = time.time() - t_kill
            self.assertTrue(ok, "UAVs 1 and 2 did not re-agree: %s\n%s" % (w.summary(), run.outputs()))
            again = run.check_agreement(self, w, members=(1, 2))
            print("daemon 3 killed: UAVs 1, 2 re-agreed %.2f s of wall time later (dropped after 2.5 s of silence), Ts moved %+.2f s"
                  % (took, again["ts"] - first["ts"]))
            self.assertLess(took, 3.0, "the others must have re-agreed within 3 s of the kill")
            # Said to the ground station (by either; a STATUSTEXT can be lost on UDP).
            self.assertTrue(any("UAV 3 lost" in t for t in w.texts[0] + w.texts[1]), w.texts[:2])
            ok = w.until(lambda w: all(w.status[i].state == mav.COOP_STATE_ARRIVED for i in (0, 1)), 600 / SPEEDUP + 60)
            self.assertTrue(ok, "%s\n%s" % (w.summary(), run.outputs()))
            w.until(lambda w: False, 0.5)
            run.check_arrivals(self, w, members=(1, 2), label="after the kill")


if __name__ == "__main__":
    unittest.main(verbosity=2)
