//! The iteration log served live over the Foxglove WebSocket protocol
//! (feature `live`, the official Foxglove SDK's server).
//!
//! [`LiveServer`] serves the topics, schemas and messages of the iteration
//! log ([`crate::McapObserver`]) to any Foxglove viewer that connects:
//! once per replan of a receding-horizon loop, the plan just solved
//! (`/rollout/scene`, `/rollout/state`, `/tf`) and its last solver
//! iteration (`/solver/iteration`, notes on `/solver/log`), logged at the
//! wall-clock time it was published. The layout is [`crate::live_layout`].
//!
//! The loop's thread only copies the plan into one of a few buffers made
//! at start; a thread of the server's own writes the messages and hands them to
//! the SDK, whose runtime sends them. A plan published while the writer is
//! still busy with the earlier ones, faster than one per [`MIN_LIVE_PERIOD`],
//! or while no viewer is subscribed, is skipped and counted, so serving
//! never holds the loop up.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use foxglove::websocket::ServerListener;
use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle,
};
use nalgebra::DVector;
use sbcd_model::layout::Layout;
use sbcd_ocp::ContactSequence;
use sbcd_solver::{IterationInfo, Observer, ObserverAction, Rollout};

use crate::McapLogError;
use crate::file::MessageOut;
use crate::iteration::IterationWriter;
use crate::observer::{
    ROLLOUT_SCENE_TOPIC, ROLLOUT_STATE_TOPIC, ROLLOUT_TF_TOPIC, SOLVER_ITERATION_TOPIC,
    SOLVER_LOG_TOPIC, check_rollout,
};
use crate::scene::SceneConfig;
use crate::typed::ChannelSchema;

/// The iteration log's topics, all served.
const ITERATION_TOPICS: [&str; 5] = [
    ROLLOUT_SCENE_TOPIC,
    SOLVER_ITERATION_TOPIC,
    ROLLOUT_STATE_TOPIC,
    ROLLOUT_TF_TOPIC,
    SOLVER_LOG_TOPIC,
];

/// Plans copied for the writer thread and not yet written, at most.
const QUEUED_PLANS: usize = 4;

/// The wall-clock time per plan served, on average: a viewer draws at
/// most about 60 frames a second, and a loop running faster than real time
/// would otherwise keep the writer thread busy. A plan may follow the last
/// one sooner when that one came late (a loop paced at 50 Hz loses a plan
/// only after falling a whole period behind).
pub const MIN_LIVE_PERIOD: Duration = Duration::from_micros(16_667);

/// How often [`LiveServer::wait_for_viewer`] looks (and checks its stop test).
const VIEWER_POLL: Duration = Duration::from_millis(10);

/// The default address of `sbcd mpc --live`: the loopback interface, on
/// the port Foxglove's *Open connection* dialog proposes.
pub const DEFAULT_LIVE_ADDRESS: &str = "127.0.0.1:8765";

/// What a live server did, from [`LiveServer::finish`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LiveSummary {
    /// Plans handed to the writer (each one iteration log's messages).
    pub published: u64,
    /// Plans skipped because no viewer was subscribed.
    pub unwatched: u64,
    /// Plans skipped because the writer was still busy.
    pub skipped: u64,
    /// Plans skipped because they came faster than one per
    /// [`MIN_LIVE_PERIOD`].
    pub throttled: u64,
}

/// A copy of one plan for the writer thread.
struct Snapshot {
    info: IterationInfo,
    log_time_ns: u64,
    states: Vec<DVector<f64>>,
    inputs: Vec<DVector<f64>>,
}

enum Job {
    /// The windows' contacts from the next plan on.
    Contacts(ContactSequence),
    Plan(Box<Snapshot>),
}

/// A Foxglove WebSocket server of a receding-horizon loop's plans.
///
/// As an [`Observer`] of each replan's solve it keeps the last iteration's
/// figures; [`LiveServer::publish`] then serves the plan with them.
pub struct LiveServer {
    address: SocketAddr,
    handle: Option<WebSocketServerHandle>,
    channels: Vec<Arc<RawChannel>>,
    layout: Layout,
    intervals: usize,
    contacts: ContactSequence,
    last: IterationInfo,
    jobs: Option<SyncSender<Job>>,
    free: Receiver<Box<Snapshot>>,
    thread: Option<JoinHandle<Result<(), McapLogError>>>,
    /// When the next plan may be served: one [`MIN_LIVE_PERIOD`] after the
    /// last one's turn, which is at most one period before it was served.
    next_turn: Option<Instant>,
    summary: LiveSummary,
}

/// The server's channels as a [`MessageOut`]: messages go to the
/// subscribed viewers at their log time.
struct LiveOut {
    context: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    address: SocketAddr,
}

impl MessageOut for LiveOut {
    fn add_channel(&mut self, topic: &str, schema: &ChannelSchema) -> Result<u16, McapLogError> {
        let channel = ChannelBuilder::new(topic)
            .context(&self.context)
            .message_encoding(schema.message_encoding)
            .schema(schema.schema.clone())
            .build_raw()
            .map_err(|e| McapLogError::Live {
                address: self.address.to_string(),
                reason: e.to_string(),
            })?;
        self.channels.push(channel);
        Ok((self.channels.len() - 1) as u16)
    }

    fn write(
        &mut self,
        channel: u16,
        _sequence: u32,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), McapLogError> {
        self.channels[channel as usize].log_with_meta(
            data,
            PartialMetadata {
                log_time: Some(log_time_ns),
            },
        );
        Ok(())
    }

    fn end_batch(&mut self) -> Result<(), McapLogError> {
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), McapLogError> {
        for channel in &self.channels {
            channel.close();
        }
        Ok(())
    }
}

/// Logs nothing: the server's clients come and go quietly.
struct Quiet;
impl ServerListener for Quiet {}

impl LiveServer {
    /// Starts serving at `address` (port 0: one the system chooses, see
    /// [`LiveServer::address`]) the iteration log of plans drawn with
    /// `scene`. Fails if `scene` is invalid or the address cannot be bound
    /// (in use, not this machine's).
    pub fn start(address: SocketAddr, scene: SceneConfig) -> Result<Self, McapLogError> {
        scene.validate()?;
        let context = Context::new();
        let handle = WebSocketServer::new()
            .name(concat!("sbcd-mcap/", env!("CARGO_PKG_VERSION")))
            .context(&context)
            .bind(address.ip().to_string(), address.port())
            .listener(Arc::new(Quiet))
            .start_blocking()
            .map_err(|e| McapLogError::Live {
                address: address.to_string(),
                reason: e.to_string(),
            })?;
        let address = SocketAddr::new(address.ip(), handle.port());
        let contacts = scene.contacts.clone();
        let layout = Layout::new(scene.n_ends());
        let intervals = contacts.len();
        let out = LiveOut {
            context: context.clone(),
            channels: Vec::new(),
            address,
        };
        let writer = IterationWriter::new(Box::new(out), scene)?;
        let channels = ITERATION_TOPICS
            .iter()
            .filter_map(|topic| context.get_channel_by_topic(topic))
            .collect();
        let (jobs, queue) = sync_channel::<Job>(QUEUED_PLANS + 1);
        let (give_back, free) = sync_channel(QUEUED_PLANS);
        for _ in 0..QUEUED_PLANS {
            let snapshot = Snapshot {
                info: IterationInfo::default(),
                log_time_ns: 0,
                states: vec![DVector::zeros(layout.nx()); intervals + 1],
                inputs: vec![DVector::zeros(layout.nu()); intervals],
            };
            // The queue has room for every snapshot.
            let _ = give_back.send(Box::new(snapshot));
        }
        let thread = std::thread::Builder::new()
            .name("sbcd-live-writer".into())
            .spawn(move || run_writer(writer, queue, give_back))
            .map_err(|e| McapLogError::Live {
                address: address.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Self {
            address,
            handle: Some(handle),
            channels,
            layout,
            intervals,
            contacts,
            last: IterationInfo::default(),
            jobs: Some(jobs),
            free,
            thread: Some(thread),
            next_turn: None,
            summary: LiveSummary::default(),
        })
    }

    /// The address served (with the port the system chose for port 0).
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// The address as a viewer opens it: `ws://HOST:PORT`.
    pub fn url(&self) -> String {
        format!("ws://{}", self.address)
    }

    /// Whether a viewer is subscribed to any of the topics.
    pub fn has_viewer(&self) -> bool {
        self.channels.iter().any(|c| c.has_sinks())
    }

    /// Waits until a viewer subscribes to a topic, and then `settle` more
    /// (a viewer subscribes to its panels' topics one after the other), or
    /// until `stop` returns true; returns whether a viewer came.
    pub fn wait_for_viewer(&self, settle: Duration, mut stop: impl FnMut() -> bool) -> bool {
        while !self.has_viewer() {
            if stop() {
                return false;
            }
            std::thread::sleep(VIEWER_POLL);
        }
        let start = std::time::Instant::now();
        while start.elapsed() < settle && !stop() {
            std::thread::sleep(VIEWER_POLL);
        }
        true
    }

    /// Serves `plan`, the window just solved with `contacts` (the same
    /// sizes as the scene's), with the figures of the last iteration
    /// observed, at the current wall-clock time. Skips it when no viewer
    /// is subscribed, the writer is busy or plans come faster than one per
    /// [`MIN_LIVE_PERIOD`]; the copy allocates only when the contacts
    /// changed.
    pub fn publish(
        &mut self,
        plan: Rollout<'_>,
        contacts: &ContactSequence,
    ) -> Result<(), McapLogError> {
        check_rollout(self.intervals, &self.layout, &plan)?;
        if contacts.len() != self.intervals {
            return Err(McapLogError::RolloutMismatch {
                field: "contacts.len()".into(),
                expected: self.intervals,
                found: contacts.len(),
            });
        }
        if !self.has_viewer() {
            self.summary.unwatched += 1;
            return Ok(());
        }
        let now = Instant::now();
        if self.next_turn.is_some_and(|turn| now < turn) {
            self.summary.throttled += 1;
            return Ok(());
        }
        let mut snapshot = match self.free.try_recv() {
            Ok(snapshot) => snapshot,
            Err(TryRecvError::Empty) => {
                self.summary.skipped += 1;
                return Ok(());
            }
            Err(TryRecvError::Disconnected) => return Err(self.writer_stopped()),
        };
        let jobs = self.jobs.as_ref().ok_or_else(|| self.writer_stopped())?;
        if contacts.rows != self.contacts.rows {
            self.contacts.clone_from(contacts);
            if jobs.send(Job::Contacts(contacts.clone())).is_err() {
                return Err(self.writer_stopped());
            }
        }
        snapshot.info = self.last;
        snapshot.log_time_ns = now_ns();
        for (to, from) in snapshot.states.iter_mut().zip(plan.states) {
            to.copy_from(from);
        }
        for (to, from) in snapshot.inputs.iter_mut().zip(plan.inputs) {
            to.copy_from(from);
        }
        if jobs.send(Job::Plan(snapshot)).is_err() {
            return Err(self.writer_stopped());
        }
        let earliest = now.checked_sub(MIN_LIVE_PERIOD).unwrap_or(now);
        let turn = self.next_turn.map_or(earliest, |turn| turn.max(earliest));
        self.next_turn = Some(turn + MIN_LIVE_PERIOD);
        self.summary.published += 1;
        Ok(())
    }

    /// Writes what is queued, stops the server and returns what it did, or
    /// the writer's error.
    pub fn finish(mut self) -> Result<LiveSummary, McapLogError> {
        self.close()?;
        Ok(self.summary)
    }

    fn close(&mut self) -> Result<(), McapLogError> {
        drop(self.jobs.take());
        let written = match self.thread.take() {
            Some(thread) => thread.join().unwrap_or_else(|_| Err(self.writer_stopped())),
            None => Ok(()),
        };
        if let Some(handle) = self.handle.take() {
            handle.stop().wait_blocking();
        }
        written
    }

    fn writer_stopped(&self) -> McapLogError {
        McapLogError::Live {
            address: self.address.to_string(),
            reason: "the thread writing the messages stopped".into(),
        }
    }
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("address", &self.address)
            .field("summary", &self.summary)
            .finish_non_exhaustive()
    }
}

impl Observer for LiveServer {
    fn observe(&mut self, info: &IterationInfo, _rollout: Rollout<'_>) -> ObserverAction {
        self.last = *info;
        ObserverAction::Continue
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        // An error cannot be reported from drop; `finish` returns it.
        let _ = self.close();
    }
}

/// The writer thread: writes every plan in order; after an error it only
/// hands the snapshots back.
fn run_writer(
    mut writer: IterationWriter,
    queue: Receiver<Job>,
    give_back: SyncSender<Box<Snapshot>>,
) -> Result<(), McapLogError> {
    let mut error = None;
    for job in queue {
        match job {
            Job::Contacts(contacts) => writer.set_contacts(contacts),
            Job::Plan(snapshot) => {
                if error.is_none() {
                    let plan = Rollout {
                        states: &snapshot.states,
                        inputs: &snapshot.inputs,
                    };
                    error = writer
                        .write_at(&snapshot.info, plan, snapshot.log_time_ns)
                        .err();
                }
                let _ = give_back.send(snapshot);
            }
        }
    }
    match error {
        Some(e) => Err(e),
        None => writer.finish(),
    }
}

/// Nanoseconds since the Unix epoch (0 before it).
fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Reads a live server's address: `HOST:PORT` with an IP address (or
/// `localhost`) as host, `[IPv6]:PORT`, or a bare `PORT` on the loopback
/// interface; port 0 lets the system choose. The error says what was expected.
pub fn parse_live_address(text: &str) -> Result<SocketAddr, String> {
    let text = text.trim();
    if let Ok(port) = text.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    if let Some(port) = text.strip_prefix("localhost:") {
        return parse_live_address(port);
    }
    text.parse::<SocketAddr>().map_err(|_| {
        "expected HOST:PORT (an IP address or localhost, and a port from 0 to 65535, e.g. 127.0.0.1:8765) or a PORT".to_string()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Invariant: a bare port means the loopback interface, `localhost`
    /// reads as 127.0.0.1, and anything but an IP address and a port from 0
    /// to 65535 is refused.
    #[test]
    fn addresses_read_as_documented() {
        let read = |text: &str| parse_live_address(text).map(|a| a.to_string());
        assert_eq!(read("8765").unwrap(), "127.0.0.1:8765");
        assert_eq!(read(DEFAULT_LIVE_ADDRESS).unwrap(), "127.0.0.1:8765");
        assert_eq!(read("localhost:0").unwrap(), "127.0.0.1:0");
        assert_eq!(read("0.0.0.0:9000").unwrap(), "0.0.0.0:9000");
        assert_eq!(read("[::1]:80").unwrap(), "[::1]:80");
        for bad in [
            "",
            "local:host",
            "127.0.0.1:99999",
            "127.0.0.1",
            "example.com:80",
            "-1",
        ] {
            assert!(read(bad).is_err(), "{bad:?}");
        }
    }
}
