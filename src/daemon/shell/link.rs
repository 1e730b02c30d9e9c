//! The daemon's UDP links as the shell runs them: its sockets and the standard `.tlog` both
//! links are recorded to (8-byte big-endian microseconds of wall time, then the frame bytes,
//! as `mavlogdump.py` reads them).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::daemon::shell::rotation::{Limit, Rotated, RotatingFile};

/// The sending end of a `.tlog`: cheap to clone, never blocks the link. A full queue (a disk
/// that cannot keep up) drops the record and counts it; the writer says how many.
#[derive(Debug, Clone)]
pub struct TlogTx {
    tx: std::sync::mpsc::SyncSender<(u64, Vec<u8>)>,
    dropped: Arc<AtomicU64>,
}

/// The thread writing a `.tlog`; [`TlogThread::finish`] waits until it has written and
/// flushed everything sent before every [`TlogTx`] was dropped.
#[derive(Debug)]
pub struct TlogThread(Option<std::thread::JoinHandle<()>>);

impl TlogThread {
    pub fn finish(self) {
        if let Some(t) = self.0 {
            let _ = t.join();
        }
    }
}

pub fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Records every frame of a datagram.
pub fn record(tlog: &Option<TlogTx>, datagram: &[u8]) {
    if let Some(t) = tlog
        && t.tx.try_send((wall_us(), datagram.to_vec())).is_err()
    {
        t.dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// Starts the writer of the `.tlog` at `path` (appended to, rotated at `limit`) on its own
/// thread, so that file IO never stalls the links; `queue` records may wait for it.
pub fn tlog(path: PathBuf, limit: Limit, queue: usize) -> (TlogTx, TlogThread) {
    let (tx, rx) = std::sync::mpsc::sync_channel(queue);
    let dropped = Arc::new(AtomicU64::new(0));
    let counted = dropped.clone();
    let thread = std::thread::Builder::new()
        .name("tlog".into())
        .spawn(move || tlog_writer(&path, limit, &rx, &counted));
    let thread = match thread {
        Ok(t) => Some(t),
        // No thread: every record is dropped as the queue is gone; said here.
        Err(e) => {
            tracing::error!("cannot start the tlog writer: {e}; not logging");
            None
        }
    };
    (TlogTx { tx, dropped }, TlogThread(thread))
}

/// Writes records until every sender is gone; flushes at least once a second, and says what
/// it rotated and what the queue dropped.
fn tlog_writer(
    path: &Path,
    limit: Limit,
    rx: &std::sync::mpsc::Receiver<(u64, Vec<u8>)>,
    dropped: &AtomicU64,
) {
    use std::sync::mpsc::RecvTimeoutError;
    let mut file = match RotatingFile::open(path, limit) {
        Ok(f) => Some(f),
        Err(e) => {
            tracing::error!("cannot open the tlog {}: {e}; not logging", path.display());
            None
        }
    };
    let mut flushed = Instant::now();
    let mut said_dropped = 0;
    loop {
        match rx.recv_timeout(Duration::from_secs(1)) {
            Ok((t, bytes)) => {
                if let Some(f) = &mut file {
                    match f.write_record(&[&t.to_be_bytes(), &bytes]) {
                        Ok(None) => {}
                        Ok(Some(r)) => say_rotated(f.path(), limit, &r),
                        Err(e) => {
                            tracing::error!(
                                "writing the tlog {} failed: {e}; not logging any more",
                                path.display()
                            );
                            file = None;
                        }
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if flushed.elapsed() >= Duration::from_secs(1) {
            flushed = Instant::now();
            if let Some(f) = &mut file {
                let _ = f.flush();
            }
            let n = dropped.load(Ordering::Relaxed);
            if n > said_dropped {
                tracing::warn!(
                    "tlog {}: {} records dropped (the disk did not keep up); {n} since start",
                    path.display(),
                    n - said_dropped
                );
                said_dropped = n;
            }
        }
    }
    if let Some(f) = &mut file {
        let _ = f.flush();
    }
}

/// Says a rotation in the log.
fn say_rotated(path: &Path, limit: Limit, r: &Rotated) {
    let mb = limit.max_bytes as f64 / 1e6;
    match (&r.to, &r.deleted) {
        (Some(to), Some(old)) => tracing::info!(
            "{} reached {mb:.1} MB: now {}; deleted {} (keeping {})",
            path.display(),
            to.display(),
            old.display(),
            limit.keep
        ),
        (Some(to), None) => {
            tracing::info!(
                "{} reached {mb:.1} MB: now {}",
                path.display(),
                to.display()
            )
        }
        (None, _) => tracing::info!(
            "{} reached {mb:.1} MB: deleted and begun again (no copies kept)",
            path.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::shell::rotation::rotated;

    /// The `.tlog` records of a file: (time, frame length) as `mavlogdump.py` would split
    /// them (here every frame is a 21-byte HEARTBEAT).
    fn records(path: &Path) -> Vec<u64> {
        let bytes = std::fs::read(path).unwrap_or_default();
        assert_eq!(bytes.len() % 29, 0, "{}: split record", path.display());
        bytes
            .chunks(29)
            .map(|r| {
                assert_eq!(r[8], 0xFD);
                u64::from_be_bytes(r[..8].try_into().unwrap())
            })
            .collect()
    }

    #[test]
    fn the_tlog_writer_rotates_at_its_limit_and_writes_everything_before_it_finishes() {
        let d = std::env::temp_dir().join(format!("cotiming-tlog-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("uav1.tlog");
        let limit = Limit {
            max_bytes: 29 * 100,
            keep: 3,
        };
        let (tx, thread) = tlog(p.clone(), limit, 10_000);
        let hb = cotiming_mav::frame::encode(
            1,
            191,
            0,
            &cotiming_mav::dialect::cotiming::MavMessage::HEARTBEAT(Default::default()),
        );
        assert_eq!(hb.len(), 21);
        let tx = Some(tx);
        for _ in 0..1_000 {
            record(&tx, &hb);
        }
        drop(tx);
        thread.finish();
        // 1,000 records of 29 B, 100 a file: the last 400 are kept, in order.
        let files = [rotated(&p, 3), rotated(&p, 2), rotated(&p, 1), p.clone()];
        let all: Vec<u64> = files.iter().flat_map(|f| records(f)).collect();
        assert_eq!(all.len(), 400);
        assert!(all.windows(2).all(|w| w[0] <= w[1]));
        assert!(!rotated(&p, 4).exists());
        let _ = std::fs::remove_dir_all(&d);
    }
}
