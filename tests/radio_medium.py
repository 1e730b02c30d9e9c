"""A radio network for the team link, on loopback: every daemon sends its team frames to its
own port of the medium (its only `[team] peers` entry), and the medium delivers each datagram
to every other member's team socket, as one broadcast on a radio would, except over the links
cut (a one-way link: `cut(to, frm)`) and with seeded loss per receiver. A monitor receives
everything. Forged datagrams are injected with `inject`, as a stranger on the radio would send
them: to every member.

    with RadioMedium({1: port1, 2: port2, 3: port3}, monitor=mon_port, loss=0.1) as radio:
        radio.cut(1, 2)          # UAV 1 never hears UAV 2
        config peers = ["127.0.0.1:%d" % radio.port_of(i)]
"""

import random
import select
import socket
import threading


class RadioMedium:
    def __init__(self, members, monitor=None, loss=0.0, seed=1, host="127.0.0.1"):
        """`members`: system id -> the port its daemon's team socket is bound to."""
        self.members = dict(members)
        self.monitor = monitor
        self.loss = loss
        self.rng = random.Random(seed)
        self.host = host
        self.cuts = set()
        self.lock = threading.Lock()
        self.ins = {}
        for i in self.members:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((host, 0))
            self.ins[i] = s
        self.out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.out.bind((host, 0))
        self.stats = {"carried": 0, "cut": 0, "lost": 0, "injected": 0}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def port_of(self, i):
        return self.ins[i].getsockname()[1]

    def cut(self, to, frm, cut=True):
        """`to` does not hear `frm` (one way) while cut."""
        with self.lock:
            (self.cuts.add if cut else self.cuts.discard)((to, frm))

    def inject(self, data):
        """A stranger's datagram, heard by every member (and the monitor)."""
        with self.lock:
            self.stats["injected"] += 1
        for j, port in self.members.items():
            self.out.sendto(data, (self.host, port))

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(timeout=2)
        for s in list(self.ins.values()) + [self.out]:
            s.close()
        return False

    def run(self):
        by_sock = {s: i for i, s in self.ins.items()}
        while not self.stop.is_set():
            ready, _, _ = select.select(list(by_sock), [], [], 0.1)
            for s in ready:
                try:
                    data, _ = s.recvfrom(65536)
                except OSError:
                    continue
                frm = by_sock[s]
                if self.monitor is not None:
                    self.out.sendto(data, (self.host, self.monitor))
                for j, port in self.members.items():
                    if j == frm:
                        continue
                    with self.lock:
                        if (j, frm) in self.cuts:
                            self.stats["cut"] += 1
                            continue
                        if self.rng.random() < self.loss:
                            self.stats["lost"] += 1
                            continue
                        self.stats["carried"] += 1
                    try:
                        self.out.sendto(data, (self.host, port))
                    except OSError:
                        pass
