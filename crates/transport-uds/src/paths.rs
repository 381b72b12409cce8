//! Where a run's sockets live, which process holds which file, liveness by file lock, and the
//! cleanup of what dead processes left behind.
//!
//! Every process of a run owns two files in the run directory `<base>/<run-id>/`:
//!
//! | file | what |
//! |---|---|
//! | `<role>.lock` | held with `flock(LOCK_EX)` for the life of the process; contains its PID |
//! | `<role>.sock` | its bound `SOCK_DGRAM` socket, where every message for it arrives |
//!
//! `<role>` is the [`Role`]'s path with `/` replaced by `-`: `plant`, `leader`, `uav-3`,
//! `bench-server`, `bench-client`. The kernel releases a `flock` when its process dies, however it
//! dies (SIGKILL included), so a lock file whose lock can be taken belongs to a dead process
//! ([`Liveness::Dead`]); that is how `ptswarm_transport::PlantTransport::dead_peers` and
//! `plant_alive` work over this transport. A lock file is created under a temporary name, locked,
//! and then renamed into place, so a visible lock file is always locked by a live owner or
//! belongs to a dead one, never to one that is starting.
//!
//! Each endpoint removes its files when dropped, and the last one removes the run directory.
//! Files of killed processes are removed by [`cleanup_stale_runs`] (called by
//! `ptswarm launch` and `ptswarm plant` at start and by the launcher at exit), and by the plant
//! when it reports a dead peer.

use std::collections::BTreeSet;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use ptswarm_msgs::{Role, ServiceNames};
pub use ptswarm_transport::Liveness;
use rustix::fs::{flock, FlockOperation};

use crate::UdsError;

/// Environment variable that overrides [`base_dir`].
pub const BASE_DIR_ENV: &str = "PTSWARM_UDS_DIR";

/// Longest socket path `sockaddr_un` can hold (108 bytes with the terminating NUL).
pub const MAX_SOCKET_PATH: usize = 107;

/// The directory that holds one subdirectory per run: `$PTSWARM_UDS_DIR`, else
/// `/tmp/ptswarm-uds-<uid>` (per user, so two users of a host never collide).
pub fn base_dir() -> PathBuf {
    match std::env::var_os(BASE_DIR_ENV) {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => {
            let uid = rustix::process::getuid().as_raw();
            PathBuf::from(format!("/tmp/ptswarm-uds-{uid}"))
        }
    }
}

/// `<base>/<run-id>`: the directory of run `run_id`'s sockets and lock files.
pub fn run_dir(names: &ServiceNames) -> PathBuf {
    base_dir().join(names.run_id())
}

/// File stem of a role: its [`Role`] path with `/` replaced by `-`.
pub fn role_stem(role: Role) -> String {
    role.to_string().replace('/', "-")
}

/// The role of a file stem made by [`role_stem`] (every role but [`Role::Tool`]).
pub fn role_of_stem(stem: &str) -> Option<Role> {
    match stem {
        "plant" => Some(Role::Plant),
        "leader" => Some(Role::Leader),
        "launcher" => Some(Role::Launcher),
        "bench-server" => Some(Role::BenchServer),
        "bench-client" => Some(Role::BenchClient),
        _ => {
            let digits = stem.strip_prefix("uav-")?;
            if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            digits.parse().ok().map(Role::Follower)
        }
    }
}

/// `<dir>/<stem>.sock`.
pub(crate) fn socket_path(dir: &Path, stem: &str) -> PathBuf {
    dir.join(format!("{stem}.sock"))
}

/// `<dir>/<stem>.lock`.
pub(crate) fn lock_path(dir: &Path, stem: &str) -> PathBuf {
    dir.join(format!("{stem}.lock"))
}

/// Probes the lock file at `path` (a shared, non-blocking `flock`, released at once).
pub fn probe(path: &Path) -> Liveness {
    let Ok(file) = File::open(path) else {
        return Liveness::Absent;
    };
    if flock(&file, FlockOperation::NonBlockingLockShared).is_ok() {
        Liveness::Dead
    } else {
        Liveness::Alive
    }
}

fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(path), file.metadata()) {
        (Ok(on_disk), Ok(open)) => on_disk.dev() == open.dev() && on_disk.ino() == open.ino(),
        _ => false,
    }
}

fn create_dir(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::DirBuilderExt;
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
}

/// A process's claim on its role in a run: the locked lock file, and the socket path it binds.
/// Dropping it removes both files (when they are still its own) and the run directory when empty.
pub(crate) struct Presence {
    dir: PathBuf,
    lock_path: PathBuf,
    socket_path: PathBuf,
    lock: File,
}

impl Presence {
    /// Creates the run directory if needed and takes `role`'s lock file; removes a stale socket
    /// of the role. Fails if a live process holds the role.
    pub(crate) fn claim(dir: &Path, role: Role) -> Result<Self, UdsError> {
        let stem = role_stem(role);
        let lock_path = lock_path(dir, &stem);
        let socket_path = socket_path(dir, &stem);
        if socket_path.as_os_str().len() > MAX_SOCKET_PATH {
            return Err(UdsError::PathTooLong(socket_path));
        }
        if probe(&lock_path) == Liveness::Alive {
            return Err(UdsError::RoleHeld { role, lock_path });
        }
        // A concurrent cleanup may remove the directory or the unlocked temporary file between
        // our steps: start over (a few times) when that happens.
        let mut attempt = 0;
        let lock = loop {
            attempt += 1;
            match Self::try_publish_lock(dir, &stem, &lock_path) {
                Ok(lock) => break lock,
                Err(e) if attempt < 5 && e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(source) => return Err(UdsError::Lock { lock_path, source }),
            }
        };
        // Whatever socket file of this role exists belongs to a dead process.
        let _ = std::fs::remove_file(&socket_path);
        Ok(Self {
            dir: dir.to_path_buf(),
            lock_path,
            socket_path,
            lock,
        })
    }

    /// Creates `.<stem>.lock.<pid>.<ns>`, locks it, checks that it is still the file at that
    /// path, writes the PID and renames it to `lock_path`.
    fn try_publish_lock(dir: &Path, stem: &str, lock_path: &Path) -> std::io::Result<File> {
        create_dir(dir)?;
        let pid = std::process::id();
        let tmp = dir.join(format!(
            ".{stem}.lock.{pid}.{}",
            ptswarm_transport::now_ns()
        ));
        let mut lock = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        // A new file: uncontended.
        if let Err(e) = flock(&lock, FlockOperation::LockExclusive) {
            let _ = std::fs::remove_file(&tmp);
            return Err(e.into());
        }
        if !same_file(&lock, &tmp) {
            // Removed by a cleanup before we locked it.
            return Err(std::io::ErrorKind::NotFound.into());
        }
        // The PID is for humans only.
        let _ = writeln!(lock, "{pid}");
        if let Err(e) = std::fs::rename(&tmp, lock_path) {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        Ok(lock)
    }

    /// The socket path this process binds.
    pub(crate) fn socket_path(&self) -> &Path {
        &self.socket_path
    }
}

impl Drop for Presence {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.socket_path);
        if same_file(&self.lock, &self.lock_path) {
            let _ = std::fs::remove_file(&self.lock_path);
        }
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// Removes the files of dead processes in `dir` (stale lock files, their sockets, sockets with
/// no lock file, abandoned temporary lock files) and `dir` itself when it is left empty.
/// Returns how many files were removed.
fn cleanup_dir(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut locks = BTreeSet::new();
    let mut sockets = Vec::new();
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if name.starts_with('.') && name.contains(".lock.") {
            if probe(&path) == Liveness::Dead && std::fs::remove_file(&path).is_ok() {
                removed += 1;
            }
        } else if let Some(stem) = name.strip_suffix(".lock") {
            match probe(&path) {
                Liveness::Dead => {
                    let _ = std::fs::remove_file(socket_path(dir, stem));
                    if std::fs::remove_file(&path).is_ok() {
                        removed += 1;
                    }
                }
                _ => {
                    locks.insert(stem.to_owned());
                }
            }
        } else if let Some(stem) = name.strip_suffix(".sock") {
            sockets.push(stem.to_owned());
        }
    }
    // A socket is bound only after its lock file is in place and removed before it: a socket
    // without a lock file is stale.
    for stem in sockets {
        if !locks.contains(&stem) && std::fs::remove_file(socket_path(dir, &stem)).is_ok() {
            removed += 1;
        }
    }
    let _ = std::fs::remove_dir(dir);
    removed
}

/// Removes what dead processes of run `names` left in its directory (and the directory when
/// empty). Returns how many files were removed.
pub fn cleanup_run(names: &ServiceNames) -> usize {
    cleanup_dir(&run_dir(names))
}

/// Removes what dead processes left in every run directory under [`base_dir`] (stale lock
/// files, their sockets, sockets without a lock file, abandoned temporary lock files), and the
/// directories left empty. Returns how many files were removed.
pub fn cleanup_stale_runs() -> usize {
    let Ok(entries) = std::fs::read_dir(base_dir()) else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .map(|e| cleanup_dir(&e.path()))
        .sum()
}

/// The files of run `run_id` that still exist (sockets and lock files, live or stale), and the
/// run directory itself if it exists: empty once every endpoint of the run was dropped (or its
/// process died and was cleaned up).
pub(crate) fn run_resources(names: &ServiceNames) -> Vec<PathBuf> {
    let dir = run_dir(names);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
    files.sort();
    files.insert(0, dir);
    files
}

/// The roles whose lock files are in `dir` (but `own`), and what the locks say.
pub(crate) fn peers(dir: &Path, own: Role) -> Vec<(Role, Liveness)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let own = role_stem(own);
    entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            let stem = name.strip_suffix(".lock")?;
            if stem.starts_with('.') || stem == own {
                return None;
            }
            let role = role_of_stem(stem)?;
            match probe(&entry.path()) {
                Liveness::Absent => None,
                l => Some((role, l)),
            }
        })
        .collect()
}

/// The liveness of `role` in `dir`.
pub(crate) fn liveness(dir: &Path, role: Role) -> Liveness {
    probe(&lock_path(dir, &role_stem(role)))
}

/// Removes the socket and lock file of a dead `role` in `dir`.
pub(crate) fn remove_dead(dir: &Path, role: Role) {
    let stem = role_stem(role);
    let lock = lock_path(dir, &stem);
    if probe(&lock) == Liveness::Dead {
        let _ = std::fs::remove_file(socket_path(dir, &stem));
        let _ = std::fs::remove_file(lock);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn role_stem_round_trips_works() {
        for role in [
            Role::Plant,
            Role::Leader,
            Role::Launcher,
            Role::BenchServer,
            Role::BenchClient,
            Role::Follower(0),
            Role::Follower(63),
        ] {
            assert_eq!(role_of_stem(&role_stem(role)), Some(role));
        }
        assert_eq!(role_of_stem("uav-"), None);
        assert_eq!(role_of_stem("uav-x"), None);
        assert_eq!(role_of_stem("rogue"), None);
    }
}
