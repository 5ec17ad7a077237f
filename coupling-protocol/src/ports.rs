//! The iceoryx2 side of one engine in one run (PROTOCOL.md section 2): the run's configuration
//! and file prefix, its services and the eight ports an engine holds, and the files a run leaves
//! in shared memory. The endpoint ([`crate::endpoint`]) drives these ports; a test peer that has
//! to misbehave on the wire (the conformance kit) opens the same ports and drives them itself.

use crate::endpoint::CouplingError;
use crate::handshake::{Handshake, Role};
use crate::messages::{ControlMessage, Record, StepHeader};
use iceoryx2::node::{NodeListFailure, NodeView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};

pub(crate) type Ipc = ipc::Service;

/// Where iceoryx2 keeps a run's files: shared memory, and its bookkeeping folder.
pub const RESOURCE_DIRS: [&str; 2] = ["/dev/shm", "/tmp/iceoryx2"];

pub(crate) fn transport<E: core::fmt::Debug>(what: &str) -> impl FnOnce(E) -> CouplingError + '_ {
    move |e| CouplingError::Transport {
        what: what.to_owned(),
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 configuration of one run: every file it creates carries the run id.
pub fn run_config(run_id: &str) -> Result<Config, CouplingError> {
    crate::logging::route_iceoryx2_logs();
    let ok = !run_id.is_empty()
        && run_id.len() <= 40
        // No '_': it ends the prefix, so no run's prefix can be the start of another's.
        && run_id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-');
    if !ok {
        return Err(CouplingError::BadRunId(run_id.to_owned()));
    }
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(resource_prefix(run_id).as_bytes()).map_err(transport("file prefix"))?;
    Ok(config)
}

/// Prefix of every shared-memory and bookkeeping file of a run ([`RESOURCE_DIRS`]).
pub fn resource_prefix(run_id: &str) -> String {
    format!("cfddem_{run_id}_")
}

/// Every file or folder under [`RESOURCE_DIRS`] that carries the run's prefix.
pub fn resource_files(run_id: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if entry.file_name().to_string_lossy().starts_with(prefix) {
                found.push(path);
            } else if path.is_dir() {
                walk(&path, prefix, found);
            }
        }
    }
    let prefix = resource_prefix(run_id);
    let mut found = Vec::new();
    for dir in RESOURCE_DIRS {
        walk(Path::new(dir), &prefix, &mut found);
    }
    found
}

/// Removes the run's files ([`resource_files`]); returns how many went. Only for a run whose
/// engines have all exited.
pub fn remove_resource_files(run_id: &str) -> usize {
    resource_files(run_id)
        .iter()
        .filter(|p| {
            if p.is_dir() {
                std::fs::remove_dir_all(p).is_ok()
            } else {
                std::fs::remove_file(p).is_ok()
            }
        })
        .count()
}

/// The nodes (engine processes) of a run's domain, by what iceoryx2 can tell of them.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct RunNodes {
    /// Process ids of the nodes whose process is alive.
    pub alive: Vec<i64>,
    /// Nodes whose process died without cleaning up.
    pub dead: usize,
    /// Nodes this user may not inspect (another user's), or in an undefined state.
    pub unknown: usize,
}

impl RunNodes {
    /// Whether a node of the run may still be alive: its files must then stay.
    pub fn maybe_alive(&self) -> bool {
        !self.alive.is_empty() || self.unknown > 0
    }
}

/// The nodes of run `run_id`, alive or dead.
pub fn run_nodes(run_id: &str) -> Result<RunNodes, CouplingError> {
    list_nodes(&run_config(run_id)?, false).map_err(transport("list the run's nodes"))
}

/// The nodes of a run's domain; with `remove_dead`, each dead node's stale resources are
/// removed as it is found (iceoryx2's own clean-up).
fn list_nodes(config: &Config, remove_dead: bool) -> Result<RunNodes, NodeListFailure> {
    let mut nodes = RunNodes::default();
    Node::<Ipc>::list(config, |state| {
        match state {
            NodeState::Alive(view) => nodes
                .alive
                .push(view.id().pid::<Ipc>().map_or(-1, |p| i64::from(p.value()))),
            NodeState::Dead(view) => {
                nodes.dead += 1;
                if remove_dead {
                    let _ = view.try_remove_stale_resources();
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => nodes.unknown += 1,
        }
        CallbackProgression::Continue
    })?;
    Ok(nodes)
}

/// How long the files of a run without any node must be left alone before they count as a
/// dead run's: a run that is starting creates its domain segment an instant before its node.
pub const NODELESS_GRACE: std::time::Duration = std::time::Duration::from_secs(60);

/// Removes what run `run_id` left behind if, and only if, no process of it can be alive: the
/// stale resources of its dead nodes (iceoryx2's own clean-up), then every file of the run.
/// A run with no node at all counts as dead once its newest file is older than `nodeless_grace`
/// ([`NODELESS_GRACE`] for another's run; zero for one whose engines are known to have exited).
/// Returns how many files went, or the nodes that keep them.
pub fn remove_dead_run(
    run_id: &str,
    nodeless_grace: std::time::Duration,
) -> Result<usize, RunNodes> {
    let Ok(config) = run_config(run_id) else {
        return Ok(0);
    };
    // First look, removing nothing: while any process of the run may be alive, its dead
    // peer's resources are the survivor's to notice (it reports the death) and to remove.
    let nodes = match list_nodes(&config, false) {
        Ok(nodes) if !nodes.maybe_alive() => {
            let _ = list_nodes(&config, true);
            nodes
        }
        Ok(nodes) => return Err(nodes),
        Err(_) => {
            return Err(RunNodes {
                unknown: 1,
                ..RunNodes::default()
            })
        }
    };
    let files = resource_files(run_id);
    if nodes.dead == 0 && files.iter().any(|f| modified_within(f, nodeless_grace)) {
        return Err(nodes);
    }
    Ok(remove_resource_files(run_id))
}

fn modified_within(path: &Path, span: std::time::Duration) -> bool {
    std::fs::symlink_metadata(path)
        .and_then(|m| m.modified())
        .is_ok_and(|t| t.elapsed().map_or(true, |age| age < span))
}

/// The ids of every run that has files under [`RESOURCE_DIRS`].
pub fn runs_with_files() -> Vec<String> {
    fn walk(dir: &Path, ids: &mut std::collections::BTreeSet<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if let Some(id) = name
                .strip_prefix("cfddem_")
                .and_then(|rest| rest.split_once('_'))
                .map(|(id, _)| id)
            {
                ids.insert(id.to_owned());
            } else if entry.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&entry.path(), ids);
            }
        }
    }
    let mut ids = std::collections::BTreeSet::new();
    for dir in RESOURCE_DIRS {
        walk(Path::new(dir), &mut ids);
    }
    ids.into_iter().collect()
}

/// The user this process runs as (the owner of `/proc/self`).
fn own_uid() -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata("/proc/self").ok().map(|m| m.uid())
}

/// Files of run `run_id` that belong to another user than `uid`, with their owner.
pub fn files_not_owned_by(run_id: &str, uid: u32) -> Vec<(PathBuf, u32)> {
    use std::os::unix::fs::MetadataExt;
    resource_files(run_id)
        .into_iter()
        .filter_map(|p| {
            let owner = std::fs::symlink_metadata(&p).ok()?.uid();
            (owner != uid).then_some((p, owner))
        })
        .collect()
}

/// Refuses a run whose files another user has already made: that user could stop the run or
/// read what it exchanges.
pub fn refuse_foreign_files(run_id: &str) -> Result<(), CouplingError> {
    let Some(uid) = own_uid() else {
        return Ok(());
    };
    match files_not_owned_by(run_id, uid).first() {
        None => Ok(()),
        Some((path, owner)) => Err(CouplingError::ForeignFile {
            run_id: run_id.to_owned(),
            path: path.clone(),
            owner: *owner,
        }),
    }
}

/// Takes the permissions of group and others off every file of the run this user owns.
fn make_private(run_id: &str) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let Some(uid) = own_uid() else { return };
    for path in resource_files(run_id) {
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.uid() == uid && meta.mode() & 0o077 != 0 && !meta.file_type().is_symlink() {
            let mode = meta.mode() & 0o700;
            if let Err(e) = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)) {
                tracing::warn!("{}: cannot make it private: {e}", path.display());
            }
        }
    }
}

/// iceoryx2 keeps one small persistent segment per domain (a node counter,
/// `<prefix>...node...global_mgmt` in /dev/shm); services and nodes are removed with their last
/// user, this segment is not. Removes it once no node of the domain `config` is left, so that a
/// finished or failed run leaves no file behind.
pub fn remove_domain_if_empty(config: &Config) {
    let mut nodes = 0;
    let listed = Node::<Ipc>::list(config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    if listed.is_ok() && nodes == 0 {
        // NOTE: iceoryx2 exposes this removal only in its (hidden) testing module. It is safe
        // here: no node of this run's domain exists any more, and run ids are unique.
        let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(config) };
    }
}

/// The run's domain, held by every engine: the last one to leave removes the domain's segment.
struct RunDomain {
    config: Config,
}

impl Drop for RunDomain {
    fn drop(&mut self) {
        remove_domain_if_empty(&self.config);
    }
}

fn service_name(run_id: &str, suffix: &str) -> Result<ServiceName, CouplingError> {
    ServiceName::new(&format!("cfddem/{run_id}/{suffix}")).map_err(transport("service name"))
}

/// One engine's ports in a run, sending `Tx` records and receiving `Rx` records. Field order is
/// drop order: the ports, then the node, then the domain, so that the node's resources are
/// released after every port and the domain after the node.
pub struct Ports<Tx: Record, Rx: Record> {
    pub data_pub: Publisher<Ipc, [Tx], StepHeader>,
    pub data_sub: Subscriber<Ipc, [Rx], StepHeader>,
    pub ctrl_pub: Publisher<Ipc, ControlMessage, ()>,
    pub ctrl_sub: Subscriber<Ipc, ControlMessage, ()>,
    pub hs_pub: Publisher<Ipc, Handshake, ()>,
    pub hs_sub: Subscriber<Ipc, Handshake, ()>,
    /// Wakes the peer (its `wake/<peer role>` event).
    pub notifier: Notifier<Ipc>,
    /// Woken by the peer (our `wake/<role>` event).
    pub listener: Listener<Ipc>,
    pub config: Config,
    pub node: Node<Ipc>,
    _domain: RunDomain,
}

impl<Tx: Record, Rx: Record> Ports<Tx, Rx> {
    /// Creates this engine's node in run `run_id` and opens (or creates) the run's services
    /// for `role`, with data messages of up to `capacity` records.
    pub fn open(run_id: &str, role: Role, capacity: usize) -> Result<Self, CouplingError> {
        let config = run_config(run_id)?;
        refuse_foreign_files(run_id)?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(role.as_str()).map_err(transport("node name"))?)
            .config(&config)
            .create::<Ipc>()
            .map_err(transport("create node"))?;
        // iceoryx2 makes the domain's segment readable and writable by all; this run's files are
        // its user's only.
        make_private(run_id);
        // A crashed earlier run with the same id may have left resources behind.
        node.try_cleanup_dead_nodes();

        let data_pub = node
            .service_builder(&service_name(run_id, Tx::SERVICE)?)
            .publish_subscribe::<[Tx]>()
            .user_header::<StepHeader>()
            .max_publishers(1)
            .max_subscribers(1)
            .history_size(0)
            .open_or_create()
            .map_err(transport("open the outgoing data service"))?
            .publisher_builder()
            .initial_max_slice_len(capacity)
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .map_err(transport("create the data publisher"))?;
        let data_sub = node
            .service_builder(&service_name(run_id, Rx::SERVICE)?)
            .publish_subscribe::<[Rx]>()
            .user_header::<StepHeader>()
            .max_publishers(1)
            .max_subscribers(1)
            .history_size(0)
            .open_or_create()
            .map_err(transport("open the incoming data service"))?
            .subscriber_builder()
            .create()
            .map_err(transport("create the data subscriber"))?;

        let control = |r: Role| -> Result<_, CouplingError> {
            node.service_builder(&service_name(run_id, &format!("control/{r}"))?)
                .publish_subscribe::<ControlMessage>()
                .max_publishers(1)
                .max_subscribers(1)
                .history_size(1)
                .open_or_create()
                .map_err(transport("open a control service"))
        };
        let ctrl_pub = control(role)?
            .publisher_builder()
            .create()
            .map_err(transport("create the control publisher"))?;
        let ctrl_sub = control(role.peer())?
            .subscriber_builder()
            .create()
            .map_err(transport("create the control subscriber"))?;

        let handshake = |r: Role| -> Result<_, CouplingError> {
            node.service_builder(&service_name(run_id, &format!("handshake/{r}"))?)
                .publish_subscribe::<Handshake>()
                .max_publishers(1)
                .max_subscribers(1)
                .history_size(1)
                .open_or_create()
                .map_err(transport("open a handshake service"))
        };
        let hs_pub = handshake(role)?
            .publisher_builder()
            .create()
            .map_err(transport("create the handshake publisher"))?;
        let hs_sub = handshake(role.peer())?
            .subscriber_builder()
            .create()
            .map_err(transport("create the handshake subscriber"))?;

        let wake = |r: Role| -> Result<_, CouplingError> {
            node.service_builder(&service_name(run_id, &format!("wake/{r}"))?)
                .event()
                .max_notifiers(1)
                .max_listeners(1)
                .open_or_create()
                .map_err(transport("open a wake-up event service"))
        };
        let listener = wake(role)?
            .listener_builder()
            .create()
            .map_err(transport("create the listener"))?;
        let notifier = wake(role.peer())?
            .notifier_builder()
            .create()
            .map_err(transport("create the notifier"))?;

        Ok(Self {
            data_pub,
            data_sub,
            ctrl_pub,
            ctrl_sub,
            hs_pub,
            hs_sub,
            notifier,
            listener,
            _domain: RunDomain {
                config: config.clone(),
            },
            config,
            node,
        })
    }
}
