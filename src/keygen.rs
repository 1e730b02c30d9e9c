//! `cotiming keygen FILE`: a MAVLink 2 signing key for the team link (or an autopilot link),
//! 32 random bytes as 64 hex digits, written with mode 600 and never over an existing file
//! (a team's key replaced by accident would cut the UAV off from its team).

use std::io::Write;
use std::path::Path;

/// Why no key was written.
#[derive(Debug, thiserror::Error)]
pub enum KeygenError {
    #[error("{0} exists: not overwritten (remove it first to make a new key)")]
    Exists(String),
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("no random bytes from the system: {0}")]
    Random(std::io::Error),
}

/// 32 bytes from the system's random source.
fn random_key() -> Result<[u8; 32], KeygenError> {
    let mut k = [0u8; 32];
    let mut filled = 0;
    while filled < k.len() {
        // SAFETY: the pointer and length describe the unfilled tail of `k`.
        let n = unsafe { libc::getrandom(k[filled..].as_mut_ptr().cast(), k.len() - filled, 0) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                continue;
            }
            return Err(KeygenError::Random(e));
        }
        filled += n as usize;
    }
    Ok(k)
}

/// Writes a new key to `path` (mode 600; refused if the file exists).
pub fn keygen(path: &Path) -> Result<(), KeygenError> {
    let shown = path.display().to_string();
    let key = random_key()?;
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.mode(0o600);
    }
    let mut f = o.open(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::AlreadyExists => KeygenError::Exists(shown.clone()),
        _ => KeygenError::Write {
            path: shown.clone(),
            source,
        },
    })?;
    writeln!(f, "{hex}")
        .and_then(|_| f.sync_all())
        .map_err(|source| KeygenError::Write {
            path: shown,
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_loads_and_is_never_overwritten() {
        let dir = std::env::temp_dir().join(format!("cotiming-keygen-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("team.key");
        keygen(&p).unwrap();
        let k = cotiming_mav::signing::Key::load(&p).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            assert_eq!(
                std::fs::metadata(&p).unwrap().permissions().mode() & 0o777,
                0o600
            );
        }
        let before = std::fs::read(&p).unwrap();
        assert!(matches!(keygen(&p), Err(KeygenError::Exists(_))));
        assert_eq!(std::fs::read(&p).unwrap(), before);
        let q = dir.join("other.key");
        keygen(&q).unwrap();
        assert!(cotiming_mav::signing::Key::load(&q).unwrap() != k, "random");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
