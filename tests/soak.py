"""Resource use of the real binaries over a long flight: one cotiming-sitl with the paper's
three vehicles and three `cotiming daemon`s, flying missions back and forth across the battle
area at a high speedup until HOURS of simulated time have passed. Every simulated 10 minutes
it samples each process's resident memory and CPU time from /proc and the size of each
daemon's runtime files (tlog and log, both with small rotation limits here, so rotation is
exercised); at the end it prints the table and checks that memory stayed bounded and that the
files stayed within their limits.

Not part of ./tests/run (the in-process tests/long_run.rs is: 10 simulated hours in about a
minute, with a heap count); this is the real processes' figure:

    cargo build --release && python3 tests/soak.py --hours 10 --speedup 100
"""

import argparse
import math
import os
import sys
import time
import tomllib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sitl_harness import ROOT, Daemon, Sitl, connect, items, set_param, start_mission, upload, wait_for  # noqa: E402
import test_team  # noqa: E402
from test_team import ALL, TEAM, Watch, free_udp_port, geo, mav, settled  # noqa: E402

# The two targets (north, east m): the paper's, and the south-west of the field.
TARGETS = [(4600.0, 4300.0), (500.0, 1000.0)]
# An area 1.5 km wider than the paper's on every side: ArduPlane-style LOITER after an arrival
# circles where the aircraft is, past the target, and the next mission must start inside.
AREA = (-1500.0, -1500.0, 6500.0, 6500.0)
ALTITUDES = [100.0, 120.0, 140.0]
TLOG_MAX_MB = 2.0
LOG_MAX_MB = 0.05
KEEP = 2


def mission_text(uav, target):
    lat, lon = geo(*target)
    return "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.2338000\t-111.6585000\t1387.0\t1\n" \
        "1\t0\t3\t16\t0\t30\t0\t0\t%.7f\t%.7f\t%.1f\t1\n" % (lat, lon, ALTITUDES[uav])


def fence_text():
    with open(os.path.join(ROOT, "configs", "scenarios", "simultaneous.toml"), "rb") as fh:
        threats = tomllib.load(fh)["world"]["threats"]
    n0, e0, n1, e1 = AREA
    corners = [(n0, e0), (n0, e1), (n1, e1), (n1, e0)]
    lines = ["QGC WPL 110"]
    for k, (n, e) in enumerate(corners):
        lat, lon = geo(n, e)
        lines.append("%d\t0\t0\t5001\t4\t0\t0\t0\t%.7f\t%.7f\t0\t1" % (k, lat, lon))
    for n, e in threats:
        if all(math.hypot(n - tn, e - te) > 900.0 for tn, te in TARGETS):
            lat, lon = geo(n, e)
            lines.append("%d\t0\t0\t5004\t100\t0\t0\t0\t%.7f\t%.7f\t0\t1" % (len(lines) - 1, lat, lon))
    return "\n".join(lines) + "\n"


def proc_sample(pid):
    """(resident kB, peak resident kB, CPU s) of a process."""
    rss = hwm = 0
    with open("/proc/%d/status" % pid) as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1])
            elif line.startswith("VmHWM:"):
                hwm = int(line.split()[1])
    with open("/proc/%d/stat" % pid) as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return rss, hwm, cpu


def files_of(workdir, stem):
    """Sizes (bytes) of a daemon's tlog and log and their rotated copies, by name."""
    return {f: os.path.getsize(os.path.join(workdir, f)) for f in sorted(os.listdir(workdir))
            if f.startswith(stem + ".") and f.endswith((".tlog", ".log"))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=1.0, help="simulated hours to fly (default 1)")
    ap.add_argument("--speedup", type=float, default=100.0, help="simulator speedup (default 100)")
    args = ap.parse_args()
    fence = items(fence_text(), True)
    wall0 = time.time()
    with Sitl(vehicles=3, speedup=str(args.speedup), extra=["--config", os.path.join(TEAM, "sitl.toml")]) as sitl:
        ports = [free_udp_port() for _ in range(3)]
        daemons = []
        for i in range(1, 4):
            peers = ", ".join('"127.0.0.1:%d"' % ports[j - 1] for j in range(1, 4) if j != i)
            extra = ('tlog_max_mb = %r\nlog_file = "uav%d.log"\nlog_max_mb = %r\nrotate_keep = %d\n'
                     '[team]\nmembers = [1, 2, 3]\ninsecure = true\nbind = "127.0.0.1:%d"\npeers = [%s]\n'
                     % (TLOG_MAX_MB, i, LOG_MAX_MB, KEEP, ports[i - 1], peers))
            params = {"COOP_V_MIN": 20.0, "COOP_V_MAX": 28.0, "COOP_TURN_RATE": 10.0}
            daemons.append(Daemon(sitl, sysid=i, params=params, extra_config=extra).start())
        gcs = [connect(sitl.port(i)) for i in range(1, 4)]
        # At once LOITER where they are: at this speedup the setting up below takes minutes
        # of simulated flight, which would take the aircraft out of the area.
        for i, g in enumerate(gcs):
            g.mav.command_long_send(i + 1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 12, 0, 0, 0, 0, 0)
            ack = wait_for(g, "COMMAND_ACK", lambda a: a.command == mav.MAV_CMD_DO_SET_MODE, timeout=5)
            assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED, "LOITER on UAV %d: %s" % (i + 1, ack)
        procs = [("sitl", sitl.proc.pid)] + [("uav%d" % (i + 1), d.proc.pid) for i, d in enumerate(daemons)]
        samples = []
        missions = 0
        errors = []
        failures = []
        try:
            w = Watch(gcs)
            sim_end = args.hours * 3600.0
            last_sample = -1e9
            while w.boot < sim_end:
                target = TARGETS[missions % 2]
                for i, g in enumerate(gcs):
                    a = upload(g, items(mission_text(i, target)), mav.MAV_MISSION_TYPE_MISSION, target=(i + 1, 1))
                    assert a is not None and a.type == mav.MAV_MISSION_ACCEPTED, "mission upload to UAV %d" % (i + 1)
                    if missions == 0:
                        a = upload(g, fence, mav.MAV_MISSION_TYPE_FENCE, target=(i + 1, 1))
                        assert a is not None and a.type == mav.MAV_MISSION_ACCEPTED, "fence upload"
                w = Watch(gcs)
                # Every daemon has read the new mission and sees the team (COOP_STATUS view).
                w.until(lambda w: w.boot > 0 and all(s is not None and list(s.view) == ALL for s in w.status), 30)
                time.sleep(0.3)
                ack = start_mission(gcs[0], sysid=1, timeout=30)
                if ack is None or ack.result != mav.MAV_RESULT_ACCEPTED:
                    failures.append("mission %d: start %s" % (missions, ack))
                    break
                # Watch measures the closest approach to test_team.TARGET.
                test_team.TARGET = target
                if not w.until(lambda w: settled(w, ALL), 60):
                    failures.append("mission %d: no agreement: %s" % (missions, w.summary()))
                    break
                arrived = w.until(lambda w: all(s is not None and s.state in (mav.COOP_STATE_ARRIVED, mav.COOP_STATE_MISSED)
                                                for s in w.status), 900.0 / args.speedup * 3 + 60)
                if not arrived:
                    failures.append("mission %d: no arrival: %s" % (missions, w.summary()))
                    break
                w.until(lambda w: False, 20.0 / args.speedup + 0.3)
                errs = []
                for i in range(3):
                    s = w.status[i]
                    dist, at = w.closest[i]
                    errs.append(float("nan") if at is None else at - s.arrival_boot_ms / 1000.0)
                errors.append(errs)
                missions += 1
                if w.boot - last_sample >= 600.0 or w.boot >= sim_end:
                    last_sample = w.boot
                    row = {"sim_h": w.boot / 3600.0, "wall_s": time.time() - wall0, "missions": missions}
                    for name, pid in procs:
                        row[name] = proc_sample(pid)
                    row["files"] = [sum(files_of(d.workdir, "uav%d" % (i + 1)).values()) for i, d in enumerate(daemons)]
                    samples.append(row)
                    print("%.2f h simulated, %.0f s wall, %d missions: RSS %s kB; CPU %s s; runtime files %s kB; last errors %s"
                          % (row["sim_h"], row["wall_s"], missions,
                             " ".join("%s %d" % (n, row[n][0]) for n, _ in procs),
                             " ".join("%s %.1f" % (n, row[n][2]) for n, _ in procs),
                             " ".join("%.0f" % (b / 1024) for b in row["files"]),
                             " ".join("%+.2f" % e for e in errs)))
                    sys.stdout.flush()
        finally:
            for d in daemons:
                d.stop()
        print("\n%d missions, %.2f simulated hours in %.0f s of wall time (speedup %g)"
              % (missions, samples[-1]["sim_h"] if samples else 0.0, time.time() - wall0, args.speedup))
        ok = not failures
        for f in failures:
            print("FAIL", f)
        if len(samples) >= 3:
            sim_h = samples[-1]["sim_h"] - samples[1]["sim_h"]
            for name, _ in procs:
                first, last = samples[1][name], samples[-1][name]
                peak = max(s[name][1] for s in samples)
                cpu = (last[2] - first[2]) / max(1e-9, sim_h)
                grew = last[0] - first[0]
                print("%s: RSS %d -> %d kB (%+d kB over %.1f h), peak %d kB; %.1f CPU s per simulated hour"
                      % (name, first[0], last[0], grew, sim_h, peak, cpu))
                # Bounded: no more than 8 MB of growth after the first sample, whatever the length.
                if grew > 8 * 1024:
                    ok = False
                    print("FAIL %s grew %d kB" % (name, grew))
        limit = (KEEP + 1) * (TLOG_MAX_MB + LOG_MAX_MB) * 1e6 + 64 * 1024
        for i, d in enumerate(daemons):
            fs = files_of(d.workdir, "uav%d" % (i + 1))
            total = sum(fs.values())
            print("uav%d runtime files: %s (%.1f kB in all, limit %.1f kB)"
                  % (i + 1, ", ".join("%s %.0f kB" % (f, b / 1024) for f, b in fs.items()), total / 1024, limit / 1024))
            if total > limit:
                ok = False
                print("FAIL uav%d files %.0f kB" % (i + 1, total / 1024))
        flat = [abs(e) for errs in errors for e in errs if not math.isnan(e)]
        if flat:
            print("arrival errors over %d missions: worst %.2f s, mean %.3f s" % (len(errors), max(flat), sum(flat) / len(flat)))
        print("PASS" if ok else "FAIL")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
