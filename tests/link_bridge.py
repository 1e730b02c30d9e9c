"""Bridges between cotiming-sitl's UDP port and the other links a companion computer has to
an autopilot: a UDP client that sends first from an ephemeral port (ArduPlane's `udpclient`,
for the daemon's `udpin:`), a TCP server (ArduPilot SITL's `tcp:PORT`, for `tcp:`), and a
pseudo-terminal (a UART, for `serial:`). Bytes go through unchanged; what comes out of a
stream is cut into whole MAVLink frames before it becomes a datagram, as the SITL reads one
frame or more per datagram.
"""

import os
import select
import socket
import threading
import time
import tty


def companion_heartbeat():
    from pymavlink.dialects.v20 import common

    m = common.MAVLink(None, srcSystem=1, srcComponent=191)
    return m.heartbeat_encode(common.MAV_TYPE_ONBOARD_CONTROLLER, common.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(m)


def split_frames(buf):
    """(whole MAVLink 1/2 frames at the front of buf, the rest). Bytes before a start marker
    are dropped, as a receiver would."""
    out = []
    while True:
        i = min([p for p in (buf.find(b"\xfd"), buf.find(b"\xfe")) if p >= 0], default=-1)
        if i < 0:
            return out, b""
        buf = buf[i:]
        if len(buf) < 3:
            return out, buf
        if buf[0] == 0xFD:
            n = 12 + buf[1] + (13 if buf[2] & 1 else 0)
        else:
            n = 8 + buf[1]
        if len(buf) < n:
            return out, buf
        out.append(buf[:n])
        buf = buf[n:]


class Bridge:
    """Relays between the SITL's UDP port and one daemon-side link, on a thread.

    kind: "udpclient" (sends to the daemon's udpin port), "tcp" (a server the daemon
    connects to; `drop()` closes the connection and accepts the next), "pty" (the daemon opens
    `device`)."""

    def __init__(self, sitl_port, kind, daemon_port=None):
        self.kind = kind
        self.sitl = ("127.0.0.1", sitl_port)
        self.up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.up.bind(("127.0.0.1", 0))
        self.stop = threading.Event()
        self.pending = b""
        self.conn = None
        self.connections = 0
        self.bytes_to_daemon = 0
        self.bytes_from_daemon = 0
        self.refusing_until = 0.0
        # A drop asked from another thread (the test's): done by the bridge's own thread, which
        # may be in select() on the connection (closing it under select killed the bridge).
        self.drop_asked = None
        self.drop_lock = threading.Lock()
        if kind == "udpclient":
            self.down = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.down.bind(("127.0.0.1", 0))
            self.daemon_addr = ("127.0.0.1", daemon_port)
            self.endpoint = "udpin:127.0.0.1:%d" % daemon_port
        elif kind == "tcp":
            self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.server.bind(("127.0.0.1", 0))
            self.server.listen(1)
            self.endpoint = "tcp:127.0.0.1:%d" % self.server.getsockname()[1]
        elif kind == "pty":
            self.master, slave = os.openpty()
            tty.setraw(slave)
            self.device = os.ttyname(slave)
            self.slave = slave  # kept open so the master reads no EOF before the daemon opens it
            self.endpoint = "serial:%s:115200" % self.device
        else:
            raise ValueError(kind)
        # The SITL learns its peers from the frames they send, and a udpin daemon waits for the
        # autopilot to speak first: open the route with a companion heartbeat (system 1,
        # component 191, the daemon's own ids), as ArduPlane's udpclient opens its port.
        self.up.sendto(companion_heartbeat(), self.sitl)
        self.thread = threading.Thread(target=self.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5)
        for s in (self.up, getattr(self, "down", None), self.conn, getattr(self, "server", None)):
            if s is not None:
                s.close()
        if self.kind == "pty":
            os.close(self.master)
            os.close(self.slave)
        return False

    def drop(self, refuse_for=0.0):
        """TCP: closes the daemon's connection and refuses new ones for `refuse_for` s (done by
        the bridge's thread within 50 ms)."""
        with self.drop_lock:
            self.drop_asked = refuse_for

    def _drop_now(self, refuse_for=0.0):
        self.refusing_until = time.time() + refuse_for
        c, self.conn = self.conn, None
        if c is not None:
            c.close()

    def _to_daemon(self, data):
        self.bytes_to_daemon += len(data)
        if self.kind == "udpclient":
            self.down.sendto(data, self.daemon_addr)
        elif self.kind == "tcp":
            if self.conn is not None:
                try:
                    self.conn.sendall(data)
                except OSError:
                    self._drop_now()
        else:
            try:
                os.write(self.master, data)
            except OSError:
                pass

    def _from_daemon(self, data, stream):
        self.bytes_from_daemon += len(data)
        if not stream:
            self.up.sendto(data, self.sitl)
            return
        frames, self.pending = split_frames(self.pending + data)
        for f in frames:
            self.up.sendto(f, self.sitl)

    def run(self):
        while not self.stop.is_set():
            with self.drop_lock:
                asked, self.drop_asked = self.drop_asked, None
            if asked is not None:
                self._drop_now(asked)
            rs = [self.up]
            if self.kind == "udpclient":
                rs.append(self.down)
            elif self.kind == "tcp":
                if self.conn is not None:
                    rs.append(self.conn)
                elif time.time() >= self.refusing_until:
                    rs.append(self.server)
            else:
                rs.append(self.master)
            try:
                ready, _, _ = select.select(rs, [], [], 0.05)
            except (OSError, ValueError):
                return
            for r in ready:
                if r is self.up:
                    data, _ = self.up.recvfrom(65535)
                    self._to_daemon(data)
                elif self.kind == "udpclient" and r is self.down:
                    data, _ = self.down.recvfrom(65535)
                    self._from_daemon(data, stream=False)
                elif self.kind == "tcp" and r is self.server:
                    self.conn, _ = self.server.accept()
                    self.connections += 1
                    self.pending = b""
                elif self.kind == "tcp" and r is self.conn:
                    try:
                        data = self.conn.recv(65535)
                    except OSError:
                        data = b""
                    if data:
                        self._from_daemon(data, stream=True)
                    else:
                        self._drop_now()
                elif self.kind == "pty" and r == self.master:
                    try:
                        data = os.read(self.master, 65535)
                    except OSError:
                        data = b""
                    if data:
                        self._from_daemon(data, stream=True)
