//! The daemon's MAVLink links over UDP: framing out (MAVLink 2, component 191, one sequence
//! counter per link), datagrams in, and the .tlog both are recorded to.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use crate::dialect::cotiming::MavMessage;
use crate::mavframe::{self, Frame};

/// The daemon's component id (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const COMPONENT: u8 = 191;

/// A frame received, parsed if its fields are valid in the dialect.
#[derive(Debug)]
pub struct Inbound {
    pub frame: Frame,
    pub msg: Option<MavMessage>,
}

/// Sender of .tlog records: (wall time in microseconds, frame bytes).
pub type TlogTx = mpsc::Sender<(u64, Vec<u8>)>;

pub fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Where received frames go: one channel per concern, chosen by message id, so a task wakes
/// only for what it handles (at 20x speedup the autopilot sends well over a thousand frames a
/// second, and most are telemetry for one task).
#[derive(Default)]
pub struct Dispatch {
    routes: Vec<(Vec<u32>, mpsc::Sender<Arc<Inbound>>)>,
    dropped: u64,
}

impl Dispatch {
    /// A channel receiving every frame whose message id is in `ids`.
    pub fn route(&mut self, ids: &[u32]) -> mpsc::Receiver<Arc<Inbound>> {
        let (tx, rx) = mpsc::channel(1024);
        self.routes.push((ids.to_vec(), tx));
        rx
    }

    fn deliver(&mut self, f: Inbound) {
        let f = Arc::new(f);
        for (ids, tx) in &self.routes {
            if ids.contains(&f.frame.msgid) && tx.try_send(f.clone()).is_err() {
                // A full queue means its task is far behind; the frame is dropped, not queued
                // without bound (a closed one means the task ended).
                self.dropped += 1;
                if self.dropped.is_power_of_two() {
                    tracing::warn!(
                        "a task is not keeping up: {} frames dropped so far",
                        self.dropped
                    );
                }
            }
        }
    }
}

/// One UDP link: our socket and where its frames go.
pub struct Link {
    pub name: &'static str,
    socket: Arc<UdpSocket>,
    sysid: u8,
    seq: AtomicU8,
    tlog: Option<TlogTx>,
}

impl Link {
    pub fn new(
        name: &'static str,
        socket: Arc<UdpSocket>,
        sysid: u8,
        tlog: Option<TlogTx>,
    ) -> Link {
        Link {
            name,
            socket,
            sysid,
            seq: AtomicU8::new(0),
            tlog,
        }
    }

    pub fn socket(&self) -> &Arc<UdpSocket> {
        &self.socket
    }

    fn record(&self, bytes: &[u8]) {
        if let Some(t) = &self.tlog {
            // A full log queue drops the record rather than stall the link.
            let _ = t.try_send((wall_us(), bytes.to_vec()));
        }
    }

    /// Encodes and sends `msg` to each of `to`; send errors are logged, never fatal (the peer
    /// may simply not be up yet).
    pub async fn send(&self, to: &[SocketAddr], msg: &MavMessage) {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed);
        let bytes = mavframe::encode(self.sysid, COMPONENT, seq, msg);
        self.send_bytes(to, &bytes).await;
    }

    pub async fn send_bytes(&self, to: &[SocketAddr], bytes: &[u8]) {
        self.record(bytes);
        for addr in to {
            if let Err(e) = self.socket.send_to(bytes, addr).await {
                tracing::debug!(link = self.name, %addr, "send failed: {e}");
            }
        }
    }

    pub fn next_seq(&self) -> u8 {
        self.seq.fetch_add(1, Ordering::Relaxed)
    }

    /// Receives datagrams for ever, publishing every frame. A receive error (ICMP port
    /// unreachable while the peer is down, say) is logged and followed by a pause, so the loop
    /// never spins.
    pub async fn receive(self: Arc<Self>, mut out: Dispatch) {
        let mut buf = vec![0u8; 65_536];
        let mut bad_frames: u64 = 0;
        loop {
            let (n, _from) = match self.socket.recv_from(&mut buf).await {
                Ok(x) => x,
                Err(e) => {
                    tracing::debug!(link = self.name, "receive error: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            };
            for f in mavframe::frames(&buf[..n]) {
                match f {
                    Ok(frame) => {
                        self.record(&frame.bytes);
                        let msg = frame.parse().ok();
                        out.deliver(Inbound { frame, msg });
                    }
                    Err(e) => {
                        bad_frames += 1;
                        if bad_frames.is_power_of_two() {
                            tracing::warn!(
                                link = self.name,
                                "dropped a bad frame ({e}); {bad_frames} so far"
                            );
                        }
                    }
                }
            }
        }
    }
}

/// Writes .tlog records (8-byte big-endian microseconds, then the frame) until every sender is
/// gone; flushes at least once a second.
pub async fn tlog_writer(path: std::path::PathBuf, mut rx: mpsc::Receiver<(u64, Vec<u8>)>) {
    use tokio::io::AsyncWriteExt;
    let file = match tokio::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .await
    {
        Ok(f) => f,
        Err(e) => {
            tracing::error!("cannot open the tlog {}: {e}; not logging", path.display());
            while rx.recv().await.is_some() {}
            return;
        }
    };
    let mut w = tokio::io::BufWriter::new(file);
    let mut flush = tokio::time::interval(Duration::from_secs(1));
    loop {
        tokio::select! {
            r = rx.recv() => match r {
                Some((t, bytes)) => {
                    let ok = w.write_all(&t.to_be_bytes()).await.is_ok()
                        && w.write_all(&bytes).await.is_ok();
                    if !ok {
                        tracing::error!("writing the tlog failed; stopping it");
                        return;
                    }
                }
                None => break,
            },
            _ = flush.tick() => { let _ = w.flush().await; }
        }
    }
    let _ = w.flush().await;
}
