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
//! ([`Liveness::Dead`]); that is how [`ptswarm_transport::PlantTransport::dead_peers`] and
//! `plant_alive` work over this transport. A lock file is created under a temporary name, locked,
//! and then renamed into place, so a visible lock file is always locked by a live owner or
//! belongs to a dead one, never to one that is starting.
//!
//! Each endpoint removes its files when dropped, and the last one removes the run directory.
//! Files of killed processes are removed by [`cleanup_run`] / [`cleanup_stale_runs`] (called by
//! `ptswarm launch` and `ptswarm plant` at start and by the launcher at exit), and by the plant
//! when it reports a dead peer.

use std::collections::BTreeSet;
use std::ffi::CString;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};

use ptswarm_msgs::{Role, ServiceNames};
use ptswarm_transport::TransportError;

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
            // SAFETY: getuid(2) cannot fail and has no preconditions.
            let uid = unsafe { libc::getuid() };
            PathBuf::from(format!("/tmp/ptswarm-uds-{uid}"))
        }
    }
}

/// `<base>/<run-id>`: the directory of run `run_id`'s sockets and lock files.
pub fn run_dir(run_id: &str) -> Result<PathBuf, TransportError> {
    ServiceNames::new(run_id)?;
    Ok(base_dir().join(run_id))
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

/// What a lock file says about its owner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// The lock is held: the owner is alive.
    Alive,
    /// The file exists and its lock is free: the owner died without cleaning up.
    Dead,
    /// There is no such file.
    Absent,
}

fn cpath(path: &Path) -> Option<CString> {
    CString::new(path.as_os_str().as_bytes()).ok()
}

/// Probes the lock file at `path` (a shared, non-blocking `flock`, released at once).
pub fn probe(path: &Path) -> Liveness {
    let Some(c) = cpath(path) else {
        return Liveness::Absent;
    };
    // SAFETY: `c` is a valid NUL-terminated path; the returned fd is owned below.
    let fd = unsafe { libc::open(c.as_ptr(), libc::O_RDONLY | libc::O_CLOEXEC) };
    if fd < 0 {
        return Liveness::Absent;
    }
    // SAFETY: `fd` is a fresh descriptor nobody else owns.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    // SAFETY: flock(2) on a valid descriptor.
    let rc = unsafe { libc::flock(fd.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) };
    if rc == 0 {
        Liveness::Dead
    } else {
        Liveness::Alive
    }
}

fn same_file(fd: &OwnedFd, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    let Ok(on_disk) = std::fs::metadata(path) else {
        return false;
    };
    // SAFETY: an all-zero `stat` is a valid value for fstat(2) to overwrite.
    let mut st: libc::stat = unsafe { core::mem::zeroed() };
    // SAFETY: fstat(2) on a valid descriptor with a valid out-pointer.
    let rc = unsafe { libc::fstat(fd.as_raw_fd(), &mut st) };
    rc == 0 && on_disk.dev() == st.st_dev && on_disk.ino() == st.st_ino
}

fn create_dir(dir: &Path) -> Result<(), TransportError> {
    use std::os::unix::fs::DirBuilderExt;
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|e| TransportError::Node {
            name: dir.display().to_string(),
            reason: format!("cannot create the run directory: {e}"),
        })
}

/// A process's claim on its role in a run: the locked lock file, and the socket path it binds.
/// Dropping it removes both files (when they are still its own) and the run directory when empty.
pub(crate) struct Presence {
    dir: PathBuf,
    lock_path: PathBuf,
    socket_path: PathBuf,
    lock: OwnedFd,
}

impl Presence {
    /// Creates the run directory if needed and takes `role`'s lock file; removes a stale socket
    /// of the role. Fails if a live process holds the role.
    pub(crate) fn claim(dir: &Path, role: Role) -> Result<Self, TransportError> {
        let stem = role_stem(role);
        let lock_path = lock_path(dir, &stem);
        let socket_path = socket_path(dir, &stem);
        if socket_path.as_os_str().len() > MAX_SOCKET_PATH {
            return Err(TransportError::InvalidArgument(format!(
                "socket path {} is longer than {MAX_SOCKET_PATH} bytes (set {BASE_DIR_ENV} to a shorter directory)",
                socket_path.display()
            )));
        }
        if probe(&lock_path) == Liveness::Alive {
            return Err(TransportError::Node {
                name: lock_path.display().to_string(),
                reason: format!("role {role} of this run is held by a live process"),
            });
        }
        // A concurrent cleanup may remove the directory or the unlocked temporary file between
        // our steps: start over (a few times) when that happens.
        let mut attempt = 0;
        let lock = loop {
            attempt += 1;
            match Self::try_publish_lock(dir, &stem, &lock_path) {
                Ok(lock) => break lock,
                Err(e) if attempt < 5 && e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => {
                    return Err(TransportError::Node {
                        name: lock_path.display().to_string(),
                        reason: format!("cannot create the lock file: {e}"),
                    })
                }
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
    fn try_publish_lock(dir: &Path, stem: &str, lock_path: &Path) -> std::io::Result<OwnedFd> {
        create_dir(dir)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::NotFound, e.to_string()))?;
        let pid = std::process::id();
        let tmp = dir.join(format!(
            ".{stem}.lock.{pid}.{}",
            ptswarm_transport::now_ns()
        ));
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        let lock = OwnedFd::from(file);
        // SAFETY: flock(2) on the descriptor we just opened (a new file: uncontended).
        if unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) } != 0 {
            let e = std::io::Error::last_os_error();
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        if !same_file(&lock, &tmp) {
            // Removed by a cleanup before we locked it.
            return Err(std::io::ErrorKind::NotFound.into());
        }
        let text = format!("{pid}\n");
        // SAFETY: write(2) of a valid buffer to our own descriptor; the PID is for humans only.
        let _ = unsafe { libc::write(lock.as_raw_fd(), text.as_ptr().cast(), text.len()) };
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

/// Removes what dead processes of run `run_id` left in its directory (and the directory when
/// empty). Returns how many files were removed.
pub fn cleanup_run(run_id: &str) -> Result<usize, TransportError> {
    Ok(cleanup_dir(&run_dir(run_id)?))
}

/// [`cleanup_run`] for every run under [`base_dir`]. Call it when a run starts.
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
pub fn run_resources(run_id: &str) -> Result<Vec<PathBuf>, TransportError> {
    let dir = run_dir(run_id)?;
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(Vec::new());
    };
    let mut files: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
    files.sort();
    files.insert(0, dir);
    Ok(files)
}

/// Liveness of one peer (the plant, as a follower or the leader sees it).
pub(crate) struct PeerLiveness {
    lock_path: PathBuf,
    node_name: String,
    seen_alive: bool,
}

impl PeerLiveness {
    pub(crate) fn new(dir: &Path, names: &ServiceNames, role: Role) -> Self {
        Self {
            lock_path: lock_path(dir, &role_stem(role)),
            node_name: names.node_name(role),
            seen_alive: false,
        }
    }

    pub(crate) fn alive(&mut self) -> bool {
        let alive = probe(&self.lock_path) == Liveness::Alive;
        self.seen_alive |= alive;
        alive
    }

    /// `Err(PeerLost)` when the peer was seen alive before and is not any more; a peer that has
    /// not started yet is not lost.
    pub(crate) fn check(&mut self) -> Result<(), ptswarm_transport::RecvError> {
        if !self.alive() && self.seen_alive {
            Err(ptswarm_transport::RecvError::PeerLost(
                self.node_name.clone(),
            ))
        } else {
            Ok(())
        }
    }
}

/// Watches the lock files of one run for peers that die (the plant's `dead_peers`).
pub(crate) struct PeerWatch {
    dir: PathBuf,
    own_stem: String,
    names: ServiceNames,
    /// Stems of peers seen alive and not yet reported lost.
    seen: BTreeSet<String>,
}

impl PeerWatch {
    pub(crate) fn new(dir: &Path, names: &ServiceNames, own: Role) -> Self {
        Self {
            dir: dir.to_path_buf(),
            own_stem: role_stem(own),
            names: names.clone(),
            seen: BTreeSet::new(),
        }
    }

    fn node_name(&self, stem: &str) -> String {
        match role_of_stem(stem) {
            Some(role) => self.names.node_name(role),
            None => format!("{}{stem}", self.names.prefix()),
        }
    }

    /// Node names (as [`ServiceNames::node_name`]) of peers found dead (whose files are removed
    /// here) or vanished since the last call.
    pub(crate) fn poll(&mut self) -> Vec<String> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut lost = Vec::new();
        let mut present = BTreeSet::new();
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(stem) = name.strip_suffix(".lock") else {
                continue;
            };
            if stem.starts_with('.') || stem == self.own_stem {
                continue;
            }
            match probe(&entry.path()) {
                Liveness::Alive => {
                    present.insert(stem.to_owned());
                    self.seen.insert(stem.to_owned());
                }
                Liveness::Dead => {
                    self.seen.remove(stem);
                    let _ = std::fs::remove_file(socket_path(&self.dir, stem));
                    let _ = std::fs::remove_file(entry.path());
                    lost.push(self.node_name(stem));
                }
                Liveness::Absent => {}
            }
        }
        let vanished: Vec<String> = self
            .seen
            .iter()
            .filter(|s| !present.contains(*s))
            .cloned()
            .collect();
        for stem in vanished {
            self.seen.remove(&stem);
            lost.push(self.node_name(&stem));
        }
        lost.sort();
        lost.dedup();
        lost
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
