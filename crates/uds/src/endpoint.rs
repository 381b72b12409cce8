//! What every endpoint of this transport has: its claim on the role, its socket, its receive
//! buffer, its wait strategy and its drop counters.

use std::path::{Path, PathBuf};

use ptswarm_msgs::{Role, ServiceNames};
use ptswarm_transport::{DropCounters, TransportError, WaitStrategy};

use crate::paths::{role_stem, run_dir, socket_path, Presence};
use crate::socket::{Dest, RecvBuf, Socket, Waiter};

/// One process's endpoint. Field order is drop order: the socket is closed, then the files are
/// removed and the lock released.
pub(crate) struct Endpoint {
    pub(crate) names: ServiceNames,
    pub(crate) run_tag: u64,
    pub(crate) dir: PathBuf,
    pub(crate) role: Role,
    pub(crate) waiter: Waiter,
    pub(crate) buf: Box<RecvBuf>,
    pub(crate) drops: DropCounters,
    pub(crate) socket: Socket,
    _presence: Presence,
}

impl Endpoint {
    /// Claims `role` in run `run_id` and binds its socket.
    pub(crate) fn new(
        run_id: &str,
        role: Role,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        let names = ServiceNames::new(run_id)?;
        let dir = run_dir(run_id)?;
        let presence = Presence::claim(&dir, role)?;
        let socket = Socket::bind(presence.socket_path())?;
        Ok(Self {
            run_tag: names.run_tag(),
            names,
            dir,
            role,
            waiter: Waiter::new(wait),
            buf: RecvBuf::new(),
            drops: DropCounters::default(),
            socket,
            _presence: presence,
        })
    }

    /// The destination of `role` in this run.
    pub(crate) fn dest(&self, role: Role) -> Result<Dest, TransportError> {
        Dest::new(socket_path(&self.dir, &role_stem(role)))
    }

    /// The node name of this endpoint (as the iceoryx2 transport names it).
    pub(crate) fn node_name(&self) -> String {
        self.names.node_name(self.role)
    }

    /// The bound socket path.
    pub(crate) fn socket_path(&self) -> &Path {
        self.socket.path()
    }
}
