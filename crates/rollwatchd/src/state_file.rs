//! The operator's implement choice, kept across restarts: one small file in the daemon's
//! state directory (systemd's StateDirectory=, /var/lib/rollwatch), written atomically on
//! every switch — a temporary file, fsync, rename, fsync of the directory — so a crash or
//! a power cut leaves the old choice or the new one, never half of either. A switch takes
//! effect only once it is stored. At start the stored choice wins over the
//! configuration's `active_implement` when it names a configured implement.

use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::switching::Peer;

/// The file's name in the state directory.
pub const FILE_NAME: &str = "active-implement.toml";
/// Larger than this is not ours.
const MAX_BYTES: u64 = 4096;

/// What the file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredChoice {
    /// An `[[implement]]` name, or "none".
    pub active_implement: String,
    pub switched_by_uid: u32,
    pub switched_by_pid: i32,
    pub switched_at_unix_s: i64,
}

/// The state file of one daemon.
#[derive(Debug, Clone)]
pub struct StateFile {
    path: PathBuf,
    tmp: PathBuf,
}

impl StateFile {
    pub fn in_dir(dir: &Path) -> StateFile {
        StateFile {
            path: dir.join(FILE_NAME),
            tmp: dir.join(format!(".{FILE_NAME}.tmp")),
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The stored choice; `Ok(None)` when there is none yet.
    pub fn load(&self) -> Result<Option<StoredChoice>, String> {
        let f = match std::fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: {e}", self.path.display())),
        };
        let meta = f
            .metadata()
            .map_err(|e| format!("{}: {e}", self.path.display()))?;
        if !meta.is_file() || meta.len() > MAX_BYTES {
            return Err(format!(
                "{}: not a regular file of at most {MAX_BYTES} bytes",
                self.path.display()
            ));
        }
        let mut text = String::new();
        f.take(MAX_BYTES)
            .read_to_string(&mut text)
            .map_err(|e| format!("{}: {e}", self.path.display()))?;
        toml::from_str(&text)
            .map(Some)
            .map_err(|e| format!("{}: {}", self.path.display(), e.message()))
    }

    /// Stores `name` as the choice `by` made at `unix_s`, atomically and durably.
    pub fn store(&self, name: &str, by: &Peer, unix_s: i64) -> std::io::Result<()> {
        let choice = StoredChoice {
            active_implement: name.to_string(),
            switched_by_uid: by.uid,
            switched_by_pid: by.pid,
            switched_at_unix_s: unix_s,
        };
        let body = toml::to_string(&choice).map_err(std::io::Error::other)?;
        let text = format!(
            "# rollwatchd's active implement: written on every switch (rollwatch implement \
             set), read at start.\n{body}"
        );
        // A fresh temporary, never through whatever was left at its name.
        let _ = std::fs::remove_file(&self.tmp);
        let result = (|| {
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o640)
                .custom_flags(libc::O_NOFOLLOW)
                .open(&self.tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)?;
            if let Some(dir) = self.path.parent() {
                std::fs::File::open(dir)?.sync_all()?;
            }
            Ok(())
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rw-state-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn stored_choice_round_trips_and_replaces_the_old_one() {
        let f = StateFile::in_dir(&dir("trip"));
        assert_eq!(f.load().unwrap(), None);
        let by = Peer {
            pid: 7,
            uid: 0,
            ..Peer::default()
        };
        f.store("sprayer", &by, 1_800_000_000).unwrap();
        f.store("none", &by, 1_800_000_001).unwrap();
        let c = f.load().unwrap().unwrap();
        assert_eq!(c.active_implement, "none");
        assert_eq!(c.switched_at_unix_s, 1_800_000_001);
        assert!(!f.tmp.exists());
    }

    #[test]
    fn a_leftover_temporary_or_a_planted_link_is_never_written_through() {
        let d = dir("link");
        let f = StateFile::in_dir(&d);
        let target = d.join("victim");
        std::fs::write(&target, "keep").unwrap();
        std::os::unix::fs::symlink(&target, &f.tmp).unwrap();
        f.store("sprayer", &Peer::default(), 0).unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep");
        assert_eq!(f.load().unwrap().unwrap().active_implement, "sprayer");
    }

    #[test]
    fn a_foreign_or_oversized_file_is_an_error_not_a_choice() {
        let d = dir("bad");
        let f = StateFile::in_dir(&d);
        std::fs::write(f.path(), "active_implement = 3\n").unwrap();
        assert!(f.load().is_err());
        std::fs::write(f.path(), vec![b'#'; 10_000]).unwrap();
        assert!(f.load().unwrap_err().contains("at most"));
        std::fs::remove_file(f.path()).unwrap();
        std::fs::create_dir(f.path()).unwrap();
        assert!(f.load().is_err());
    }
}
