"""Shared helpers for the pymavlink scripted tests.

They start the real binaries (built by `cargo build --release`), talk to them over real UDP
with pymavlink, and use the project's own dialect, generated from src/mav/dialect/cotiming.xml by
pymavlink's mavgen, so Rust and Python agree on every message.
"""

import atexit
import json
import os
import random
import shutil
import socket
import subprocess
import sys
import tempfile
import time

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.generator import mavgen  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN_DIR = os.environ.get("COTIMING_BIN_DIR", os.path.join(ROOT, "target", "release"))
SITL = os.path.join(BIN_DIR, "cotiming-sitl")
COTIMING = os.path.join(BIN_DIR, "cotiming")
DIALECT_XML = os.path.join(ROOT, "src", "mav", "dialect", "cotiming.xml")

_dialect_dir = None


def load_dialect():
    """Generates the project's dialect with mavgen (once) and makes pymavlink use it."""
    global _dialect_dir
    if _dialect_dir is None:
        _dialect_dir = tempfile.mkdtemp(prefix="cotiming-dialect-")
        atexit.register(shutil.rmtree, _dialect_dir, True)
        opts = mavgen.Opts(
            output=os.path.join(_dialect_dir, "cotiming.py"),
            wire_protocol="2.0",
            language="Python3",
            validate=True,
        )
        if not mavgen.mavgen(opts, [DIALECT_XML]):
            raise RuntimeError("mavgen could not generate the dialect from " + DIALECT_XML)
        import pymavlink.dialects.v20 as v20

        v20.__path__.append(_dialect_dir)
    mavutil.set_dialect("cotiming")
    return mavutil.mavlink


def free_base_port(vehicles=1):
    """A base port with `vehicles` free UDP ports 10 apart."""
    for _ in range(200):
        base = random.randrange(20000, 60000, 10)
        ok = True
        for i in range(vehicles):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                s.bind(("127.0.0.1", base + 10 * i))
            except OSError:
                ok = False
            finally:
                s.close()
        if ok:
            return base
    raise RuntimeError("no free UDP ports")


def terminate(proc):
    """SIGTERM, then SIGKILL if the process is still there after 5 s."""
    if proc and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class Sitl:
    """A running cotiming-sitl; use as a context manager. Without `base_port` every vehicle
    binds a port of the system's choosing (`--base-port 0`), read from its `--ports-file`, so
    no port is chosen and released for another program to take first."""

    def __init__(self, vehicles=1, speedup="1", extra=(), base_port=None, prefix=(), host="127.0.0.1"):
        """`prefix`: what to run it under (`ip netns exec NS`); `host`: the address it binds."""
        if not os.path.exists(SITL):
            raise RuntimeError(SITL + " is missing: run `cargo build --release` first")
        self.vehicles = vehicles
        self.host = host
        self.ports = {}
        self.ports_dir = tempfile.mkdtemp(prefix="cotiming-sitl-ports-")
        self.ports_file = os.path.join(self.ports_dir, "ports.json")
        self.given = base_port
        self.args = list(prefix) + [
            SITL,
            "--bind",
            host,
            "--vehicles",
            str(vehicles),
            "--base-port",
            str(base_port or 0),
            "--ports-file",
            self.ports_file,
            "--speedup",
            str(speedup),
            "--log",
            "warn",
        ] + list(extra)
        self.proc = None
        self.log = None

    @property
    def base(self):
        """Vehicle 1's port (what a restarted simulator is given to bind the same one)."""
        return self.port(1)

    def port(self, sysid=1):
        if sysid not in self.ports and self.given:
            return self.given + 10 * (sysid - 1)
        if sysid not in self.ports:
            raise RuntimeError("the simulator has not started: its ports are the system's choice (give base_port to know them before)")
        return self.ports[sysid]

    def __enter__(self):
        # Output to a file, not a pipe nobody reads (a full pipe would stall the simulator).
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(self.args, stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.time() + 20
        while not os.path.exists(self.ports_file):
            if self.proc.poll() is not None or time.time() > deadline:
                self.log.seek(0)
                terminate(self.proc)
                raise RuntimeError("cotiming-sitl did not start: " + self.log.read().decode(errors="replace"))
            time.sleep(0.02)
        with open(self.ports_file) as f:
            self.ports = {v["system_id"]: int(v["udp"].rsplit(":", 1)[1]) for v in json.load(f)["vehicles"]}
        return self

    def __exit__(self, *exc):
        terminate(self.proc)
        if self.log:
            self.log.close()
        shutil.rmtree(self.ports_dir, True)
        return False


def members_bytes(ids):
    """A set of system ids as the dialect's uint8_t[32] member sets carry it (bit id % 8 of
    byte id / 8), as a list of 32 ints, which is how pymavlink decodes it."""
    b = [0] * 32
    for i in ids:
        b[i // 8] |= 1 << (i % 8)
    return b


def team_key(directory):
    """A team signing key made by `cotiming keygen` in `directory`: its absolute path."""
    path = os.path.abspath(os.path.join(directory, "team.key"))
    if not os.path.exists(path):
        subprocess.run([COTIMING, "keygen", path], check=True, capture_output=True)
    return path


def team_config(key, members, bind, peers):
    """The `[team]` table of a daemon: signed with `key` (None: insecure = true)."""
    lines = ["[team]", "members = [%s]" % ", ".join(str(m) for m in members),
             'bind = "%s"' % bind, "peers = [%s]" % ", ".join('"%s"' % p for p in peers)]
    lines.append('signing_key = "%s"' % key if key else "insecure = true")
    return "\n".join(lines) + "\n"


class Daemon:
    """A running `cotiming daemon` for vehicle `sysid` of a Sitl, with its files in `workdir`
    (kept across restarts, as on a companion computer); use as a context manager."""

    def __init__(self, sitl, sysid=1, workdir=None, params=None, extra_config="", autopilot=None, prefix=()):
        self.sysid = sysid
        self.prefix = list(prefix)
        # The autopilot's host: a Sitl's, or loopback for anything else with a `port` (an
        # ArduPlane endpoint, say).
        host = getattr(sitl, "host", "127.0.0.1")
        local = "127.0.0.1" if host == "127.0.0.1" else "0.0.0.0"
        self.workdir = workdir or tempfile.mkdtemp(prefix="cotiming-daemon-")
        self.config = os.path.join(self.workdir, "uav%d.toml" % sysid)
        lines = [
            "system_id = %d" % sysid,
            'autopilot = "%s"' % (autopilot or "%s:%d" % (host, sitl.port(sysid))),
            'bind = "%s:0"' % local,
            "origin = [40.2338, -111.6585, 1387.0]",
            'params_file = "uav%d.params"' % sysid,
            'state_file = "uav%d.state"' % sysid,
            'tlog = "uav%d.tlog"' % sysid,
            'geojson = "uav%d.geojson"' % sysid,
            'log_level = "info"',
            extra_config,
        ]
        if params:
            lines.append("[params]")
            lines += ["%s = %r" % kv for kv in params.items()]
        with open(self.config, "w") as f:
            f.write("\n".join(lines) + "\n")
        self.proc = None
        self.log_path = os.path.join(self.workdir, "daemon.log")

    def start(self):
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            self.prefix + [COTIMING, "daemon", "--config", self.config, "--state-dir", self.workdir],
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        time.sleep(0.2)
        if self.proc.poll() is not None:
            raise RuntimeError("cotiming daemon exited: " + self.output())
        return self

    def kill(self):
        """SIGKILL: no chance to tidy up, as in a crash."""
        if self.proc and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.log.close()

    def stop(self):
        terminate(self.proc)
        if not self.log.closed:
            self.log.close()

    def output(self):
        with open(self.log_path, "rb") as f:
            return f.read().decode(errors="replace")

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False


def connect(port, sysid=255, compid=190, wait=True, host="127.0.0.1", key=None, link_id=0):
    """A GCS-like pymavlink connection to a vehicle's endpoint, after its first heartbeat.
    With `key` (32 bytes) it signs every frame from the first, and takes only signed ones."""
    load_dialect()
    conn = mavutil.mavlink_connection(
        "udpout:%s:%d" % (host, port), source_system=sysid, source_component=compid, dialect="cotiming"
    )
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=link_id)
    # A large receive buffer, so a test that falls behind a fast simulator for a moment (two
    # cores shared with the simulator and a daemon) catches up instead of losing telemetry.
    for opt in (33, socket.SO_RCVBUF):  # SO_RCVBUFFORCE (needs privilege), then the capped one
        try:
            conn.port.setsockopt(socket.SOL_SOCKET, opt, 8 << 20)
            break
        except OSError:
            pass
    if wait:
        deadline = time.time() + 10
        while time.time() < deadline:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = conn.wait_heartbeat(timeout=0.5)
            if hb is not None and conn.target_system != 0:
                conn.target_component = 1
                return conn
        raise RuntimeError("no heartbeat on port %d" % port)
    return conn


def drain(conn):
    """Discards every message already received (pymavlink queues them)."""
    while conn.recv_match(blocking=False) is not None:
        pass


def wait_for(conn, mtype, cond=lambda m: True, timeout=10.0):
    """The next message of `mtype` (a name or a list) satisfying `cond`, or None."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        m = conn.recv_match(type=mtype, blocking=True, timeout=max(0.01, deadline - time.time()))
        if m is not None and cond(m):
            return m
    return None


def fresh(conn, mtype, timeout=5.0):
    """The first `mtype` after discarding everything queued."""
    drain(conn)
    return wait_for(conn, mtype, timeout=timeout)


def command_int(conn, command, p1=0, p2=0, p3=0, p4=0, x=0, y=0, z=0, frame=None, target=(1, 1)):
    """Sends COMMAND_INT and returns its COMMAND_ACK (or None)."""
    if frame is None:
        frame = mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    drain(conn)
    conn.mav.command_int_send(target[0], target[1], frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
    return wait_for(conn, "COMMAND_ACK", lambda a: a.command == command, timeout=5)


def command_long(conn, command, *params, target=(1, 1)):
    p = list(params) + [0] * (7 - len(params))
    drain(conn)
    conn.mav.command_long_send(target[0], target[1], command, 0, *p)
    return wait_for(conn, "COMMAND_ACK", lambda a: a.command == command, timeout=5)


def sim_seconds(conn):
    """Simulated time now (s), from SYSTEM_TIME's time_boot_ms."""
    m = fresh(conn, "SYSTEM_TIME", timeout=5)
    return None if m is None else m.time_boot_ms / 1000.0


def write(name, text):
    d = tempfile.mkdtemp(prefix="cotiming-test-")
    p = os.path.join(d, name)
    with open(p, "w") as f:
        f.write(text)
    return p


def items(text, fence=False):
    """Mission or fence items from QGC WPL text, as MAVProxy's loaders read them."""
    from pymavlink import mavwp

    if fence:
        f = mavwp.MissionItemProtocol_Fence()
        f.load(write("fence.txt", text))
        return [f.item(i) for i in range(f.count())]
    wp = mavwp.MAVWPLoader()
    wp.load(write("mission.txt", text))
    return [wp.wp(i) for i in range(wp.count())]


def upload(conn, items, mission_type, legacy=False, target=(1, 1)):
    """Uploads loader items as a GCS would; returns the final MISSION_ACK (or None)."""
    drain(conn)
    conn.mav.mission_count_send(target[0], target[1], len(items), mission_type)
    while True:
        m = wait_for(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout=5)
        if m is None or m.get_type() == "MISSION_ACK":
            return m
        w = items[m.seq]
        if legacy:
            conn.mav.mission_item_send(
                target[0], target[1], m.seq, w.frame, w.command, w.current, w.autocontinue,
                w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z, mission_type,
            )
        else:
            glob = w.frame in (0, 3, 10)
            conn.mav.mission_item_int_send(
                target[0], target[1], m.seq, w.frame, w.command, w.current, w.autocontinue,
                w.param1, w.param2, w.param3, w.param4,
                int(round(w.x * 1e7)) if glob else int(w.x),
                int(round(w.y * 1e7)) if glob else int(w.y),
                w.z, mission_type,
            )


def download(conn, mission_type, target=(1, 1)):
    """Downloads a list; returns the MISSION_ITEM_INT messages."""
    drain(conn)
    conn.mav.mission_request_list_send(target[0], target[1], mission_type)
    c = wait_for(conn, "MISSION_COUNT", lambda m: m.mission_type == mission_type, timeout=5)
    if c is None:
        return None
    items = []
    for seq in range(c.count):
        conn.mav.mission_request_int_send(target[0], target[1], seq, mission_type)
        it = wait_for(conn, "MISSION_ITEM_INT", lambda m: m.seq == seq, timeout=5)
        if it is None:
            return None
        items.append(it)
    conn.mav.mission_ack_send(target[0], target[1], mavutil.mavlink.MAV_MISSION_ACCEPTED, mission_type)
    return items


def set_param(gcs, name, value, sysid=1, tries=1):
    """PARAM_SET to daemon `sysid` (component 191); the PARAM_VALUE it answers with (asked
    again up to `tries` times if none comes)."""
    mav = mavutil.mavlink
    for _ in range(tries):
        drain(gcs)
        gcs.mav.param_set_send(sysid, 191, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32)
        pv = wait_for(gcs, "PARAM_VALUE", lambda m: m.param_id == name and m.get_srcComponent() == 191, timeout=3)
        if pv is not None:
            return pv
    return None


def start_mission(gcs, sysid=1, timeout=20.0):
    """MISSION_START to daemon `sysid`, repeated while it is still downloading; the final ACK."""
    mav = mavutil.mavlink
    deadline = time.time() + timeout
    ack = None
    while time.time() < deadline:
        drain(gcs)
        gcs.mav.command_long_send(sysid, 191, mav.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = wait_for(gcs, "COMMAND_ACK", lambda a: a.command == mav.MAV_CMD_MISSION_START, timeout=2)
        if ack is not None and ack.result == mav.MAV_RESULT_IN_PROGRESS:
            # The daemon reads the stores again first (an autopilot without ids): the final
            # answer follows.
            final = wait_for(gcs, "COMMAND_ACK", lambda a: a.command == mav.MAV_CMD_MISSION_START
                             and a.result != mav.MAV_RESULT_IN_PROGRESS, timeout=15)
            return final
        if ack is not None and ack.result != mav.MAV_RESULT_TEMPORARILY_REJECTED:
            return ack
        time.sleep(0.3)
    return ack


def report(name, ok, detail=""):
    print(("PASS " if ok else "FAIL ") + name + ((": " + detail) if detail else ""))
    sys.stdout.flush()
