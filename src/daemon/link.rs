//! The daemon's UDP links as the shell runs them: its sockets and the standard `.tlog` both
//! links are recorded to (8-byte big-endian microseconds of wall time, then the frame bytes,
//! as `mavlogdump.py` reads them).

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use tokio::sync::mpsc;

/// Sender of .tlog records: (wall time in microseconds, frame bytes).
pub type TlogTx = mpsc::Sender<(u64, Vec<u8>)>;

pub fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Records every frame of a datagram (a full log queue drops the record rather than stall
/// the link).
pub fn record(tlog: &Option<TlogTx>, datagram: &[u8]) {
    if let Some(t) = tlog {
        let _ = t.try_send((wall_us(), datagram.to_vec()));
    }
}

/// Writes .tlog records until every sender is gone; flushes at least once a second.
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
