"""A UDP relay for tests that drops, delays, duplicates and reorders datagrams on a seeded
schedule, each way on its own: a client (a ground station, a daemon) talks to the relay's port
as if it were the far end; the relay forwards to `target` from its own socket and sends the
answers back to the client last heard.

    with LossyRelay(target_port, loss=0.2, seed=7) as relay:
        conn = connect(relay.port)

Delay is uniform in [0, max_delay] per datagram, so delayed datagrams overtake each other
(reordering); `dup` is the chance a datagram goes twice. The schedule depends on the seed and
the order datagrams arrive in, not on wall time. Counts of what it did are in `stats`.
"""

import heapq
import random
import select
import socket
import threading
import time


class LossyRelay:
    def __init__(self, target_port, loss=0.0, dup=0.0, max_delay=0.0, seed=1, host="127.0.0.1", target_host=None):
        """Listens on `host`; forwards to `target_host` (default: `host`) at `target_port`."""
        self.target = (target_host or host, target_port)
        # Each way has its own generator, so one way's traffic does not shift the other's.
        self.rng = {"up": random.Random(seed * 2 + 1), "down": random.Random(seed * 2 + 2)}
        self.loss, self.dup, self.max_delay = loss, dup, max_delay
        self.client_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_sock.bind((host, 0))
        self.port = self.client_sock.getsockname()[1]
        self.far_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.far_sock.bind((host, 0))
        self.client = None
        self.queue = []  # (due, n, socket, address, bytes)
        self.n = 0
        self.stats = {"up": 0, "down": 0, "dropped": 0, "duplicated": 0}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(timeout=2)
        self.client_sock.close()
        self.far_sock.close()
        return False

    def schedule(self, way, sock, addr, data):
        rng = self.rng[way]
        self.stats[way] += 1
        copies = 2 if rng.random() < self.dup else 1
        if copies == 2:
            self.stats["duplicated"] += 1
        for _ in range(copies):
            if rng.random() < self.loss:
                self.stats["dropped"] += 1
                continue
            due = time.monotonic() + self.max_delay * rng.random()
            self.n += 1
            heapq.heappush(self.queue, (due, self.n, sock, addr, data))

    def run(self):
        socks = [self.client_sock, self.far_sock]
        while not self.stop.is_set():
            now = time.monotonic()
            while self.queue and self.queue[0][0] <= now:
                _, _, sock, addr, data = heapq.heappop(self.queue)
                if addr is not None:
                    try:
                        sock.sendto(data, addr)
                    except OSError:
                        pass
            wait = 0.1 if not self.queue else max(0.0, min(0.1, self.queue[0][0] - now))
            ready, _, _ = select.select(socks, [], [], wait)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.client_sock:
                    self.client = addr
                    self.schedule("up", self.far_sock, self.target, data)
                else:
                    self.schedule("down", self.client_sock, self.client, data)


if __name__ == "__main__":
    # A relay for a session by hand: python3 tests/lossy_relay.py TARGET_PORT LOSS [SEED]
    import sys

    target, loss = int(sys.argv[1]), float(sys.argv[2])
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    with LossyRelay(target, loss=loss, seed=seed) as r:
        print("relay on udp 127.0.0.1:%d -> %d, %.0f%% loss each way" % (r.port, target, loss * 100))
        try:
            while True:
                time.sleep(5)
                print(r.stats)
        except KeyboardInterrupt:
            pass
