//! Size limits for the files a daemon writes for as long as it runs: the `.tlog` of its links
//! and its log. A daemon flies for hours, at high speedups the tlog grows by hundreds of MB an
//! hour, and a companion computer's disk is small; so past its limit a file is renamed
//! `uav1.1.tlog` (the older ones moving up to `uav1.2.tlog`, ...), a new one is begun, and the
//! oldest beyond `keep` is deleted. Copies keep their extension, so `mavlogdump.py` and ground
//! stations still open them. A record (one tlog frame, one log line) is never split across
//! two files.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// A file's size limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limit {
    /// Bytes past which the file is rotated; 0 for no limit.
    pub max_bytes: u64,
    /// Rotated copies kept besides the file being written (0: the full file is deleted).
    pub keep: u32,
}

impl Limit {
    pub const NONE: Limit = Limit {
        max_bytes: 0,
        keep: 0,
    };
}

/// The `k`-th rotated copy of `path` (`k >= 1`): `uav1.tlog` gives `uav1.1.tlog`, a name
/// without an extension `name.1`.
pub fn rotated(path: &Path, k: u32) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
    let name = match (stem, path.extension()) {
        (Some(s), Some(e)) => format!("{s}.{k}.{}", e.to_string_lossy()),
        (Some(s), None) => format!("{s}.{k}"),
        (None, _) => format!("{k}"),
    };
    path.with_file_name(name)
}

/// What a rotation did, for the log.
#[derive(Debug, Clone, PartialEq)]
pub struct Rotated {
    /// Where the full file went (`None` when `keep` is 0 and it was deleted).
    pub to: Option<PathBuf>,
    /// The oldest copy, deleted to keep `keep`.
    pub deleted: Option<PathBuf>,
}

/// An append-only file that rotates at its limit.
#[derive(Debug)]
pub struct RotatingFile {
    path: PathBuf,
    limit: Limit,
    out: BufWriter<File>,
    written: u64,
    /// Rotations since it was opened.
    pub rotations: u64,
}

impl RotatingFile {
    /// Opens `path` to append (a file from an earlier run is continued, and counts against
    /// the limit).
    pub fn open(path: &Path, limit: Limit) -> io::Result<RotatingFile> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        let written = file.metadata()?.len();
        Ok(RotatingFile {
            path: path.to_path_buf(),
            limit,
            out: BufWriter::new(file),
            written,
            rotations: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one record made of `parts`, whole: the file is rotated first when the record
    /// would take it past the limit (a record larger than the limit gets a file of its own).
    pub fn write_record(&mut self, parts: &[&[u8]]) -> io::Result<Option<Rotated>> {
        let n: u64 = parts.iter().map(|p| p.len() as u64).sum();
        let rotated = if self.would_rotate(n) {
            Some(self.rotate()?)
        } else {
            None
        };
        for p in parts {
            self.out.write_all(p)?;
        }
        self.written += n;
        Ok(rotated)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Whether a record of `n` bytes would rotate the file first.
    pub fn would_rotate(&self, n: u64) -> bool {
        self.limit.max_bytes > 0 && self.written > 0 && self.written + n > self.limit.max_bytes
    }

    fn rotate(&mut self) -> io::Result<Rotated> {
        self.out.flush()?;
        let keep = self.limit.keep;
        let mut deleted = None;
        if keep == 0 {
            std::fs::remove_file(&self.path)?;
        } else {
            let oldest = rotated(&self.path, keep);
            if oldest.exists() {
                std::fs::remove_file(&oldest)?;
                deleted = Some(oldest);
            }
            for k in (1..keep).rev() {
                let from = rotated(&self.path, k);
                if from.exists() {
                    std::fs::rename(&from, rotated(&self.path, k + 1))?;
                }
            }
            std::fs::rename(&self.path, rotated(&self.path, 1))?;
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)?;
        self.out = BufWriter::new(file);
        self.written = 0;
        self.rotations += 1;
        Ok(Rotated {
            to: (keep > 0).then(|| rotated(&self.path, 1)),
            deleted,
        })
    }
}

/// The daemon's log as a file: each write is one line of the log (as `tracing`'s formatter
/// writes them), flushed at once so that the last lines before a crash are kept. A file begun
/// by a rotation opens with a line saying where the earlier lines went (the log cannot log
/// about itself).
#[derive(Debug)]
pub struct LogFile(pub RotatingFile);

impl Write for LogFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.0.would_rotate(buf.len() as u64) {
            let limit = self.0.limit;
            let note = format!(
                "(log rotated at {:.1} MB: earlier lines in {}, {} copies kept)\n",
                limit.max_bytes as f64 / 1e6,
                rotated(&self.0.path, 1).display(),
                limit.keep
            );
            self.0.write_record(&[note.as_bytes()])?;
        }
        self.0.write_record(&[buf])?;
        self.0.flush()?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

impl Drop for RotatingFile {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("cotiming-rotation-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn size(p: &Path) -> u64 {
        std::fs::metadata(p).map_or(0, |m| m.len())
    }

    #[test]
    fn rotated_names_keep_the_extension() {
        assert_eq!(
            rotated(Path::new("/r/uav1.tlog"), 2),
            PathBuf::from("/r/uav1.2.tlog")
        );
        assert_eq!(rotated(Path::new("log"), 1), PathBuf::from("log.1"));
    }

    #[test]
    fn a_file_past_its_limit_rotates_keeping_the_newest_copies_and_whole_records() {
        let d = dir("keep");
        let p = d.join("uav1.tlog");
        let limit = Limit {
            max_bytes: 100,
            keep: 2,
        };
        let mut f = RotatingFile::open(&p, limit).unwrap();
        let mut said = Vec::new();
        // 40 records of 30 bytes (8 + 22, as a tlog's time and frame): 3 per file.
        for k in 0..40u8 {
            if let Some(r) = f.write_record(&[&[k; 8], &[k; 22]]).unwrap() {
                said.push(r);
            }
        }
        f.flush().unwrap();
        assert_eq!(f.rotations, 13);
        assert_eq!(said.len(), 13);
        assert_eq!(said[0].deleted, None);
        assert_eq!(said[2].deleted, Some(rotated(&p, 2)));
        for path in [p.clone(), rotated(&p, 1), rotated(&p, 2)] {
            let n = size(&path);
            assert!(n <= 100 && n % 30 == 0, "{}: {n} B", path.display());
        }
        assert!(!rotated(&p, 3).exists());
        // The newest records are in the file, the ones before in copy 1, then copy 2.
        let last = std::fs::read(&p).unwrap();
        assert_eq!(last[0], 39);
        assert_eq!(std::fs::read(rotated(&p, 1)).unwrap()[0], 36);
        assert_eq!(std::fs::read(rotated(&p, 2)).unwrap()[0], 33);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn an_earlier_run_counts_against_the_limit_and_no_limit_never_rotates() {
        let d = dir("append");
        let p = d.join("uav1.log");
        std::fs::write(&p, [b'x'; 90]).unwrap();
        let limit = Limit {
            max_bytes: 100,
            keep: 0,
        };
        let mut f = RotatingFile::open(&p, limit).unwrap();
        let r = f.write_record(&[&[b'y'; 20]]).unwrap();
        assert_eq!(
            r,
            Some(Rotated {
                to: None,
                deleted: None
            })
        );
        f.flush().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), vec![b'y'; 20]);
        let mut g = RotatingFile::open(&d.join("free.log"), Limit::NONE).unwrap();
        for _ in 0..100 {
            assert_eq!(g.write_record(&[&[0; 100]]).unwrap(), None);
        }
        g.flush().unwrap();
        assert_eq!(size(&d.join("free.log")), 10_000);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_record_larger_than_the_limit_gets_a_file_of_its_own() {
        let d = dir("large");
        let p = d.join("big.tlog");
        let limit = Limit {
            max_bytes: 10,
            keep: 1,
        };
        let mut f = RotatingFile::open(&p, limit).unwrap();
        assert_eq!(f.write_record(&[&[1; 25]]).unwrap(), None);
        assert!(f.write_record(&[&[2; 5]]).unwrap().is_some());
        f.flush().unwrap();
        assert_eq!(size(&rotated(&p, 1)), 25);
        assert_eq!(size(&p), 5);
        let _ = std::fs::remove_dir_all(&d);
    }
}
