//! iceoryx2's root path: the directory of its node and service files. In a directory
//! other users can write (iceoryx2's default is /tmp/iceoryx2) any of them can make it
//! first, delete rollwatch's files from it, or fill its file system. rollwatch keeps it
//! where only its own user reaches, and refuses one that another user could change.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Made at boot by systemd/tmpfiles.d (root-owned /run: no user can make it first) for the
/// units' user.
pub const RUN_ROOT: &str = "/run/rollwatch-iox";

/// The root path when `[daemon] iceoryx2_root_path` says nothing, the same for the daemon
/// and its clients of one user: /run/rollwatch-iox if it is this user's (the units'),
/// else `$XDG_RUNTIME_DIR/rollwatch-iox` (a login's own, 0700), else
/// `/tmp/rollwatch-iox-<uid>` (made 0700 by the daemon; one another user made first is
/// refused, named). Always with a trailing slash, as iceoryx2 wants it.
pub fn default_root_path() -> String {
    let uid = unsafe { libc::geteuid() };
    if std::fs::symlink_metadata(RUN_ROOT).is_ok_and(|m| m.is_dir() && m.uid() == uid) {
        return format!("{RUN_ROOT}/");
    }
    if let Some(x) = std::env::var_os("XDG_RUNTIME_DIR") {
        let x = PathBuf::from(x);
        if x.is_absolute() && std::fs::symlink_metadata(&x).is_ok_and(|m| m.uid() == uid) {
            return format!("{}/rollwatch-iox/", x.display());
        }
    }
    format!("/tmp/rollwatch-iox-{uid}/")
}

/// The login name of `uid`, from the password database.
pub fn user_name(uid: u32) -> Option<String> {
    let mut buf = vec![0 as libc::c_char; 1024];
    let mut pwd: libc::passwd = unsafe { std::mem::zeroed() };
    let mut result: *mut libc::passwd = std::ptr::null_mut();
    // SAFETY: getpwuid_r writes into our buffers of the lengths given.
    let rc = unsafe { libc::getpwuid_r(uid, &mut pwd, buf.as_mut_ptr(), buf.len(), &mut result) };
    if rc != 0 || result.is_null() {
        return None;
    }
    // SAFETY: on success pw_name points to a NUL-terminated string inside `buf`.
    let name = unsafe { std::ffi::CStr::from_ptr(pwd.pw_name) };
    Some(name.to_string_lossy().into_owned())
}

/// "PATH (owner uid N (name), mode 0NNN)".
fn describe(path: &Path, m: &std::fs::Metadata) -> String {
    format!(
        "{} (owner uid {}{}, mode {:04o})",
        path.display(),
        m.uid(),
        user_name(m.uid()).map_or(String::new(), |n| format!(" ({n})")),
        m.mode() & 0o7777
    )
}

/// Why `root` cannot be trusted with rollwatch's files, or `Ok`: the root path and every
/// directory and file two levels into it (iceoryx2's `nodes/`, `services/` and each
/// node's directory) must be this user's and not a symbolic link, its directories closed
/// to other users (no write for the group, nothing for others: iceoryx2 makes them 0750);
/// every directory above it must be writable by no one but root and this user unless it
/// is sticky (as /tmp is), so that nobody can swap the root path for another. `create`:
/// make it (0700) when it is missing; a client leaves that to the daemon.
pub fn check(root: &str, create: bool) -> Result<(), String> {
    let uid = unsafe { libc::geteuid() };
    let path = PathBuf::from(root.trim_end_matches('/'));
    let fix = format!(
        "remove it (as root or its owner) or name another ([daemon] iceoryx2_root_path); the \
         systemd units keep it in {RUN_ROOT}, made at boot for the rollwatch user"
    );
    for a in path.ancestors().skip(1) {
        let Ok(m) = std::fs::metadata(a) else {
            continue;
        };
        let writable_by_others = m.mode() & 0o022 != 0 && m.mode() & 0o1000 == 0;
        if writable_by_others && m.uid() != uid && m.uid() != 0 {
            return Err(format!(
                "iceoryx2's root path {root} lies in {}, which another user can change: \
                 it could be replaced; {fix}",
                describe(a, &m)
            ));
        }
    }
    match std::fs::symlink_metadata(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && create => {
            std::fs::DirBuilder::new()
                .mode(0o700)
                .create(&path)
                .map_err(|e| format!("iceoryx2's root path {root}: cannot make it: {e}"))?;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o700))
                .map_err(|e| format!("iceoryx2's root path {root}: {e}"))?;
            return Ok(());
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(format!("iceoryx2's root path {root}: {e}")),
        Ok(_) => {}
    }
    let judge = |p: &Path, m: &std::fs::Metadata| -> Result<(), String> {
        let what = if m.file_type().is_symlink() {
            Some("is a symbolic link".to_string())
        } else if m.uid() != uid {
            Some(format!("is not this user's (uid {uid})"))
        } else if m.is_dir() && m.mode() & 0o027 != 0 {
            Some("is open to other users (no group write, nothing for others)".to_string())
        } else {
            None
        };
        match what {
            None => Ok(()),
            Some(w) => Err(format!(
                "iceoryx2's root path: {} {w}: rollwatch will not keep its files where \
                 another user can change or delete them; {fix}",
                describe(p, m)
            )),
        }
    };
    let walk = |dir: &Path, f: &mut dyn FnMut(&Path, &std::fs::Metadata) -> Result<(), String>| {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return Ok(());
        };
        for e in entries.flatten() {
            if let Ok(m) = std::fs::symlink_metadata(e.path()) {
                f(&e.path(), &m)?;
            }
        }
        Ok(())
    };
    judge(
        &path,
        &std::fs::symlink_metadata(&path).map_err(|e| e.to_string())?,
    )?;
    walk(&path, &mut |p, m| {
        judge(p, m)?;
        if m.is_dir() && !m.file_type().is_symlink() {
            walk(p, &mut |q, n| {
                judge(q, n)?;
                if n.is_dir() && !n.file_type().is_symlink() {
                    walk(q, &mut |r, o| judge(r, o))?;
                }
                Ok(())
            })?;
        }
        Ok(())
    })
}

/// A file system with less than this free (or no free inode) cannot take a node's files.
const MIN_FREE_BYTES: u64 = 256 * 1024;

/// Which of the file systems iceoryx2 writes (the root path's, /dev/shm) is full, in
/// words, or `None`.
pub fn full_file_system(root: &str) -> Option<String> {
    let root = Path::new(root.trim_end_matches('/'));
    let at = root
        .ancestors()
        .find(|a| a.exists())
        .unwrap_or(Path::new("/"));
    [at, Path::new("/dev/shm")].into_iter().find_map(|p| {
        let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).ok()?;
        let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
        // SAFETY: a NUL-terminated path and a struct to fill.
        if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
            return None;
        }
        let free = s.f_bavail as u64 * s.f_frsize as u64;
        (free < MIN_FREE_BYTES || (s.f_files > 0 && s.f_favail == 0)).then(|| {
            format!(
                "no space left on the file system of {} ({free} bytes, {} inodes free): \
                 iceoryx2 cannot make its files there; free space on it (any local user can \
                 fill a shared /tmp or /dev/shm: the systemd units keep rollwatch's apart)",
                p.display(),
                s.f_favail
            )
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_the_users_own_and_ends_with_a_slash() {
        let r = default_root_path();
        assert!(r.ends_with('/'), "{r}");
        let uid = unsafe { libc::geteuid() };
        assert!(
            r == format!("{RUN_ROOT}/")
                || r.ends_with("/rollwatch-iox/")
                || r == format!("/tmp/rollwatch-iox-{uid}/"),
            "{r}"
        );
    }

    #[test]
    fn a_root_path_is_made_closed_and_then_accepted() {
        let d = std::env::temp_dir().join(format!("rw-root-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let root = format!("{}/iox/", d.display());
        check(&root, true).unwrap();
        let m = std::fs::metadata(d.join("iox")).unwrap();
        assert_eq!(m.mode() & 0o777, 0o700);
        check(&root, false).unwrap();
        // Opened to others: refused, named.
        std::fs::create_dir_all(d.join("iox/services")).unwrap();
        std::fs::set_permissions(
            d.join("iox/services"),
            std::fs::Permissions::from_mode(0o777),
        )
        .unwrap();
        let e = check(&root, false).unwrap_err();
        assert!(e.contains("iox/services") && e.contains("0777"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
