//! The journal on the tractor's disk, so a restart of the bridge (or of the tractor)
//! loses no level change the office has not had: every entry appended as
//! `[u32 LE length][u32 LE CRC-32][CBOR JournalEntry]` (the black box's framing), read
//! back at start up to the first torn record (a power cut mid-write), the run (`boot`)
//! and its sequence continued, so the office goes on where it was. Rewritten with only
//! the entries held once it holds twice as many.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use crate::journal::Journal;
use crate::wire::{self, JournalEntry};

const FRAMING: usize = 8;
/// A record beyond this is not an entry (a hostile or corrupt file).
const MAX_ENTRY: usize = 64 * 1024;

/// The open file.
pub struct JournalFile {
    path: PathBuf,
    file: std::fs::File,
    records: usize,
    capacity: usize,
}

fn framed(e: &JournalEntry) -> Vec<u8> {
    let body = wire::encode(e);
    let mut out = Vec::with_capacity(FRAMING + body.len());
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

/// The whole records of `bytes` (entries of the file's last run) and how many bytes
/// they take.
fn read_records(bytes: &[u8]) -> (Vec<JournalEntry>, usize) {
    let mut at = 0;
    let mut out: Vec<JournalEntry> = Vec::new();
    while let Some(len) = bytes
        .get(at..at + 4)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize)
    {
        let Some(crc) = bytes
            .get(at + 4..at + 8)
            .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
        else {
            break;
        };
        let Some(body) = bytes.get(at + FRAMING..at + FRAMING + len) else {
            break;
        };
        if len == 0 || len > MAX_ENTRY || crc32fast::hash(body) != crc {
            break;
        }
        let Ok(e) = wire::decode::<JournalEntry>(body) else {
            break;
        };
        // A newer run starts over (the file of an older bridge that lost its own).
        if out
            .last()
            .is_some_and(|l| l.boot != e.boot || e.seq != l.seq + 1)
        {
            out.clear();
        }
        out.push(e);
        at += FRAMING + len;
    }
    (out, at)
}

fn open_append(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
}

impl JournalFile {
    /// Opens (or makes) the file; the journal it holds, continued, or a new one of
    /// `new_boot`. A torn tail is cut off (said in the log).
    pub fn open(
        path: &Path,
        capacity: usize,
        new_boot: u64,
    ) -> Result<(JournalFile, Journal), String> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(format!("{}: {e}", path.display())),
        };
        let (entries, whole) = read_records(&bytes);
        if whole < bytes.len() {
            tracing::warn!(
                file = %path.display(),
                "journal: {} bytes after the last whole entry cut off",
                bytes.len() - whole
            );
            let f = std::fs::OpenOptions::new()
                .write(true)
                .custom_flags(libc::O_NOFOLLOW)
                .open(path)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            f.set_len(whole as u64)
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
        let records = entries.len();
        let journal = match entries.first().map(|e| e.boot) {
            Some(boot) => Journal::resumed(boot, capacity, entries),
            None => Journal::new(new_boot, capacity),
        };
        let file = open_append(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok((
            JournalFile {
                path: path.to_path_buf(),
                file,
                records,
                capacity,
            },
            journal,
        ))
    }

    /// Appends `e` (on the disk before the entry is sent: written and synced).
    pub fn append(&mut self, e: &JournalEntry, journal: &Journal) -> std::io::Result<()> {
        self.file.write_all(&framed(e))?;
        self.file.sync_data()?;
        self.records += 1;
        if self.records > 2 * self.capacity {
            self.compact(journal)?;
        }
        Ok(())
    }

    /// Rewrites the file with the entries `journal` holds (a new file renamed over it).
    fn compact(&mut self, journal: &Journal) -> std::io::Result<()> {
        let tmp = self.path.with_extension("tmp");
        let _ = std::fs::remove_file(&tmp);
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&tmp)?;
        let held = journal.held();
        for e in held {
            f.write_all(&framed(e))?;
        }
        f.sync_all()?;
        std::fs::rename(&tmp, &self.path)?;
        self.file = open_append(&self.path)?;
        self.records = held.len();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::Happening;

    fn mark(j: &mut Journal, f: &mut JournalFile, i: u64) {
        let e = j.push(
            i as i64,
            Happening::Event {
                id: i,
                trigger: "mark".into(),
                bytes: 0,
            },
        );
        f.append(&e, j).unwrap();
    }

    #[test]
    fn a_restart_continues_the_run_a_torn_tail_is_cut_and_the_file_stays_bounded() {
        let d = std::env::temp_dir().join(format!("rw-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let path = d.join("journal");
        let (mut f, mut j) = JournalFile::open(&path, 4, 77).unwrap();
        assert_eq!((j.boot(), j.newest_seq()), (77, 0));
        for i in 1..=3 {
            mark(&mut j, &mut f, i);
        }
        drop(f);
        // A power cut in the middle of the fourth.
        let mut bytes = std::fs::read(&path).unwrap();
        let whole = bytes.len();
        bytes.extend_from_slice(&[40, 0, 0, 0, 1, 2]);
        std::fs::write(&path, &bytes).unwrap();
        let (mut f, mut j) = JournalFile::open(&path, 4, 99).unwrap();
        assert_eq!((j.boot(), j.newest_seq()), (77, 3), "the run continues");
        assert_eq!(std::fs::metadata(&path).unwrap().len(), whole as u64);
        for i in 4..=20 {
            mark(&mut j, &mut f, i);
        }
        drop(f);
        let (_, j) = JournalFile::open(&path, 4, 99).unwrap();
        assert_eq!(j.newest_seq(), 20);
        let seqs: Vec<u64> = j.since(1).entries.iter().map(|e| e.seq).collect();
        assert_eq!(seqs, [17, 18, 19, 20]);
        // Compacted: never more than twice the capacity on the disk.
        let (entries, _) = read_records(&std::fs::read(&path).unwrap());
        assert!(entries.len() <= 8, "{}", entries.len());
        // A symlink is not followed.
        let link = d.join("link");
        std::os::unix::fs::symlink(&path, &link).unwrap();
        assert!(JournalFile::open(&link, 4, 1).is_err());
        let _ = std::fs::remove_dir_all(&d);
    }
}
