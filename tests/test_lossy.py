"""Transfers over a lossy link, with the real binaries and sockets: a pymavlink ground station
uploads and downloads missions and fences through tests/lossy_relay.py losing 20% of the
datagrams each way, and the daemon downloads and starts through one.

Every transfer must complete exactly or fail cleanly with the old list intact (checked by a
second, lossless connection): 100 of 100. Figures are printed.

Run: python3 tests/test_lossy.py (after `cargo build --release`); tests/run does both.
"""

import os
import random
import sys
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from lossy_relay import LossyRelay  # noqa: E402
from sitl_harness import Daemon, Sitl, connect, download, items, load_dialect, start_mission, upload, wait_for  # noqa: E402

mav = load_dialect()

import test_daemon as td  # noqa: E402

ORIGIN = (40.2338, -111.6585)
LOSS = 0.2
VEHICLES = 8
RUNS = int(os.environ.get("LOSSY_RUNS", "100"))


def lossy_upload(conn, msgs, mission_type, timeout=0.5, retries=5):
    """Uploads MISSION_ITEM_INT messages as a careful ground station does on a bad link: the
    count again while no request comes, the last item again while no ACK comes. The MISSION_ACK
    result, or None after `retries` silences in a row."""
    conn.mav.mission_count_send(1, 1, len(msgs), mission_type)
    last = None
    silent = 0
    while silent <= retries:
        m = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=timeout)
        if m is None or m.mission_type != mission_type:
            if m is None:
                silent += 1
                if last is None:
                    conn.mav.mission_count_send(1, 1, len(msgs), mission_type)
                else:
                    conn.mav.send(last)
            continue
        silent = 0
        if m.get_type() == "MISSION_ACK":
            return m.type
        if m.seq >= len(msgs):
            return None
        last = msgs[m.seq]
        conn.mav.send(last)
    return None


def lossy_download(conn, mission_type, timeout=0.25, retries=10):
    """Downloads a list, each request repeated on silence; the items, or None."""
    def ask(send, want):
        for _ in range(retries + 1):
            send()
            deadline = time.time() + timeout
            while time.time() < deadline:
                m = conn.recv_match(type=want[0], blocking=True, timeout=max(0.0, deadline - time.time()))
                if m is not None and m.mission_type == mission_type and want[1](m):
                    return m
        return None

    c = ask(lambda: conn.mav.mission_request_list_send(1, 1, mission_type), ("MISSION_COUNT", lambda m: True))
    if c is None:
        return None
    out = []
    for seq in range(c.count):
        it = ask(lambda: conn.mav.mission_request_int_send(1, 1, seq, mission_type), ("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s))
        if it is None:
            return None
        out.append(it)
    conn.mav.mission_ack_send(1, 1, mav.MAV_MISSION_ACCEPTED, mission_type)
    return out


def key(it):
    return (it.command, it.frame, it.x, it.y, round(it.z, 3), round(it.param1, 3), round(it.param2, 3))


def random_list(rng, kind):
    """A random valid mission (home and 2-5 waypoints) or fence (a 4-vertex area and 1-6
    keep-out circles), as MISSION_ITEM_INT messages."""
    def ll(n, e):
        return int(round((ORIGIN[0] + n / 111_111.0) * 1e7)), int(round((ORIGIN[1] + e / 85_000.0) * 1e7))

    out = []
    if kind == mav.MAV_MISSION_TYPE_MISSION:
        pts = [(0, 0)] + [(rng.uniform(-3000, 3000), rng.uniform(-3000, 3000)) for _ in range(rng.randint(2, 5))]
        for seq, (n, e) in enumerate(pts):
            x, y = ll(n, e)
            out.append(mav.MAVLink_mission_item_int_message(
                1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if seq else mav.MAV_FRAME_GLOBAL_INT,
                mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, x, y, 100.0 + seq, kind))
    else:
        for seq, (n, e) in enumerate([(-500, -500), (-500, 4000), (4000, 4000), (4000, -500)]):
            x, y = ll(n, e)
            out.append(mav.MAVLink_mission_item_int_message(
                1, 1, seq, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                0, 1, 4, 0, 0, 0, x, y, 0, kind))
        for _ in range(rng.randint(1, 6)):
            x, y = ll(rng.uniform(0, 3500), rng.uniform(0, 3500))
            out.append(mav.MAVLink_mission_item_int_message(
                1, 1, len(out), mav.MAV_FRAME_GLOBAL_INT, mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                0, 1, round(rng.uniform(50, 300)), 0, 0, 0, x, y, 0, kind))
    return out


class LossyTransfers(unittest.TestCase):
    def test_uploads_and_downloads_at_20_percent_loss_complete_exactly_or_fail_cleanly(self):
        results = []
        errors = []
        with Sitl(vehicles=VEHICLES, speedup="1") as sitl:
            def worker(v):
                try:
                    results.extend(self.runs(sitl.port(v), v, RUNS // VEHICLES + (1 if v <= RUNS % VEHICLES else 0)))
                except Exception as e:  # a broken worker fails the test with its reason
                    errors.append("vehicle %d: %r" % (v, e))

            threads = [threading.Thread(target=worker, args=(v,)) for v in range(1, VEHICLES + 1)]
            t0 = time.time()
            for t in threads:
                t.start()
            for t in threads:
                t.join(timeout=600)
            wall = time.time() - t0
        self.assertEqual(errors, [])
        self.assertEqual(len(results), RUNS)
        bad = [r for r in results if r["verdict"] not in ("complete", "failed cleanly")]
        self.assertEqual(bad, [], "transfers that were neither exact nor a clean failure")
        done = [r for r in results if r["verdict"] == "complete"]
        downloads = [r for r in results if r["download"] == "exact"]
        for kind in ("mission", "fence"):
            rs = [r for r in results if r["kind"] == kind]
            ok = [r for r in rs if r["verdict"] == "complete"]
            times = sorted(r["upload_s"] for r in ok)
            print("%s uploads at %.0f%% loss each way: %d of %d complete, %d failed cleanly; %.2f / %.2f / %.2f s"
                  % (kind, LOSS * 100, len(ok), len(rs), len(rs) - len(ok), times[0], times[len(times) // 2], times[-1]))
        print("downloads through the relay: %d of %d exact, %d failed cleanly (no partial list is ever taken)"
              % (len(downloads), RUNS, RUNS - len(downloads)))
        print("%d transfers on %d vehicles in %.0f s of wall time" % (RUNS, VEHICLES, wall))
        # The protections work: nearly every transfer completes (a lost final ACK no longer
        # makes a complete upload look failed).
        self.assertGreaterEqual(len(done), 0.95 * RUNS, "too few uploads completed")
        self.assertGreaterEqual(len(downloads), 0.95 * RUNS, "too few downloads completed")

    def runs(self, port, v, n):
        rng = random.Random(1000 + v)
        out = []
        check = connect(port, sysid=230 + v, compid=190)
        # The lists as they stand before the first upload.
        held = {k: [key(i) for i in (download(check, k, target=(v, 1)) or [])]
                for k in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE)}
        with LossyRelay(port, loss=LOSS, seed=v) as relay:
            gcs = connect(relay.port, sysid=210 + v, compid=190)
            for k in range(n):
                kind = mav.MAV_MISSION_TYPE_MISSION if k % 2 == 0 else mav.MAV_MISSION_TYPE_FENCE
                msgs = random_list(rng, kind)
                for m in msgs:
                    m.target_system = v
                t0 = time.time()
                result = self.retarget(lossy_upload, gcs, v, msgs, kind)
                took = time.time() - t0
                time.sleep(0.3)  # let the SITL finish an upload it still thinks is open
                now = [key(i) for i in (download(check, kind, target=(v, 1)) or [])]
                sent = [key(m) for m in msgs]
                skip = 1 if kind == mav.MAV_MISSION_TYPE_MISSION else 0  # item 0 reads back as home
                if result == mav.MAV_MISSION_ACCEPTED:
                    verdict = "complete" if now[skip:] == sent[skip:] and len(now) == len(sent) else "ACCEPTED but the list differs"
                    if verdict == "complete":
                        held[kind] = now
                else:
                    verdict = "failed cleanly" if now == held[kind] else "reported failed but the list changed"
                got = self.retarget(lossy_download, gcs, v, kind)
                dl = "failed" if got is None else ("exact" if [key(i) for i in got] == held[kind] else "wrong")
                if dl == "wrong" and verdict in ("complete", "failed cleanly"):
                    verdict = "download differs"
                out.append({"kind": "mission" if kind == 0 else "fence", "verdict": verdict, "upload_s": took, "download": dl, "result": result})
            gcs.close()
        check.close()
        return out

    @staticmethod
    def retarget(fn, conn, v, *args):
        """Calls fn with the connection's sends aimed at vehicle v."""
        orig = (conn.mav.mission_count_send, conn.mav.mission_request_list_send,
                conn.mav.mission_request_int_send, conn.mav.mission_ack_send)
        conn.mav.mission_count_send = lambda s, c, *a: orig[0](v, c, *a)
        conn.mav.mission_request_list_send = lambda s, c, *a: orig[1](v, c, *a)
        conn.mav.mission_request_int_send = lambda s, c, *a: orig[2](v, c, *a)
        conn.mav.mission_ack_send = lambda s, c, *a: orig[3](v, c, *a)
        try:
            return fn(conn, *args)
        finally:
            (conn.mav.mission_count_send, conn.mav.mission_request_list_send,
             conn.mav.mission_request_int_send, conn.mav.mission_ack_send) = orig


class LossyDaemon(unittest.TestCase):
    def test_the_daemon_downloads_and_starts_through_20_percent_loss(self):
        """The issue measured 3.6-15.7 s from upload to an accepted start through a 20% relay
        (1.2 s lossless)."""
        took = []
        for seed in range(1, 6):
            with Sitl(speedup="1") as sitl, LossyRelay(sitl.port(1), loss=LOSS, seed=seed) as relay:
                d = Daemon(sitl, params=td.PARAMS, autopilot="127.0.0.1:%d" % relay.port).start()
                try:
                    gcs = connect(sitl.port(1))
                    self.assertEqual(upload(gcs, items(td.MISSION), mav.MAV_MISSION_TYPE_MISSION).type, mav.MAV_MISSION_ACCEPTED)
                    self.assertEqual(upload(gcs, items(td.FENCE, True), mav.MAV_MISSION_TYPE_FENCE).type, mav.MAV_MISSION_ACCEPTED)
                    t0 = time.time()
                    ack = None
                    while time.time() - t0 < 40 and (ack is None or ack.result != mav.MAV_RESULT_ACCEPTED):
                        ack = start_mission(gcs, timeout=40 - (time.time() - t0))
                    self.assertIsNotNone(ack, d.output()[-2000:])
                    self.assertEqual(ack.result, mav.MAV_RESULT_ACCEPTED, d.output()[-2000:])
                    took.append(time.time() - t0)
                    st = wait_for(gcs, "COOP_STATUS", lambda m: m.state == mav.COOP_STATE_FLYING, timeout=20)
                    self.assertIsNotNone(st, d.output()[-2000:])
                    self.assertEqual(st.candidates > 0, True)
                finally:
                    d.stop()
        took.sort()
        print("daemon through a 20%% relay, upload to accepted start: %.1f / %.1f / %.1f s (min / median / max, 5 runs)"
              % (took[0], took[len(took) // 2], took[-1]))
        self.assertLess(took[-1], 15.0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
