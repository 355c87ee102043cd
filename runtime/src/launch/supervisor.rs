//! The supervisor: starts a graph's nodes as child processes (the same binary, one role
//! each), prefixes their log lines with the node's name, restarts the ones that die as
//! their policy says, and stops them all cleanly.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use super::file::{LaunchError, NodeSpec, RestartPolicy};
use super::graph::{Graph, GraphNode};

/// The delay before the `restarts`-th restart (0-based): doubles from `backoff`, capped.
pub fn backoff_delay(spec: &NodeSpec, restarts: u32) -> Duration {
    let ms = spec
        .backoff_ms
        .saturating_mul(1u64 << restarts.min(20))
        .min(spec.max_backoff_ms.max(spec.backoff_ms));
    Duration::from_millis(ms)
}

/// Whether a node that exited with `status` is restarted under `policy`.
pub fn should_restart(policy: RestartPolicy, status: &ExitStatus) -> bool {
    match policy {
        RestartPolicy::Never => false,
        RestartPolicy::Always => true,
        RestartPolicy::OnFailure => !status.success(),
    }
}

/// A node's restart budget: at most `max` restarts within any `window`. A node that ran
/// healthy for a whole window has its budget back, however long the graph has run (a
/// budget for life would stop restarting a node that fails once an hour).
#[derive(Debug, Clone)]
pub struct RestartBudget {
    max: u32,
    window: Duration,
    /// When each restart of the window happened, oldest first.
    recent: VecDeque<Instant>,
}

impl RestartBudget {
    pub fn new(max: u32, window: Duration) -> Self {
        Self {
            max,
            window,
            recent: VecDeque::new(),
        }
    }

    fn forget_before(&mut self, now: Instant) {
        while self
            .recent
            .front()
            .is_some_and(|t| now.saturating_duration_since(*t) >= self.window)
        {
            self.recent.pop_front();
        }
    }

    /// Whether a restart at `now` is within the budget.
    pub fn allows(&mut self, now: Instant) -> bool {
        self.forget_before(now);
        (self.recent.len() as u32) < self.max
    }

    /// Counts a restart made at `now`.
    pub fn spend(&mut self, now: Instant) {
        self.forget_before(now);
        self.recent.push_back(now);
    }

    /// Restarts within the window that ends at `now`.
    pub fn used(&mut self, now: Instant) -> u32 {
        self.forget_before(now);
        self.recent.len() as u32
    }
}

/// Environment variable each node is started with: how many times it was restarted
/// before (0 on its first start), so a node can tell a restart from a fresh start (the
/// recorder continues the run's recording in a new segment instead of starting it over).
pub const RESTARTS_ENV: &str = "GESTICULATE_RESTARTS";

/// A node that has run long enough is considered healthy again: its back-off starts over.
const HEALTHY_AFTER: Duration = Duration::from_secs(10);

enum NodeState {
    Running { child: Child, since: Instant },
    Waiting { until: Instant },
    Done,
}

struct SupervisedNode {
    node: GraphNode,
    state: NodeState,
    budget: RestartBudget,
    /// Restarts since the node last ran healthy (for the back-off).
    consecutive: u32,
    /// Restarts since the graph started (for [`RESTARTS_ENV`]).
    restarts: u32,
    died_at: Option<Instant>,
}

/// Something the supervisor did, for logs, tests and the benchmark.
#[derive(Debug, Clone, PartialEq)]
pub enum SupervisorEvent {
    Started {
        node: String,
        pid: u32,
    },
    Exited {
        node: String,
        status: String,
    },
    /// A node that died is running again, `after` its death.
    Restarted {
        node: String,
        pid: u32,
        after: Duration,
    },
    /// Out of restarts within its window (or failed with `restart = "never"`).
    GaveUp {
        node: String,
        restarts: u32,
        window: Duration,
    },
}

/// Runs a graph's nodes as child processes and keeps them running.
pub struct Supervisor {
    exe: PathBuf,
    nodes: Vec<SupervisedNode>,
    /// Asked between two starts: a graph of hundreds of nodes must still stop at once on
    /// SIGTERM while it is starting them.
    stopping: Box<dyn Fn() -> bool + Send>,
    /// Kept for its drop: the nodes' config files live as long as the supervisor.
    _graph: Graph,
    /// Every event so far (also logged).
    pub events: Vec<SupervisorEvent>,
}

impl Supervisor {
    /// Prepares the graph: `exe` is the binary to start nodes from. Nothing starts until
    /// [`Supervisor::poll`].
    pub fn new(mut graph: Graph, exe: PathBuf) -> Self {
        // What a crashed earlier run left behind goes now, before any node starts, rather
        // than while siblings are being created.
        if let Ok(config) = crate::bus::iceoryx_config() {
            let cleaned = crate::bus::cleanup_stale_resources(&config);
            if cleaned > 0 {
                tracing::info!("cleaned the resources of {cleaned} dead node(s)");
            }
        }
        let now = Instant::now();
        let nodes = std::mem::take(&mut graph.nodes)
            .into_iter()
            .map(|node| SupervisedNode {
                budget: RestartBudget::new(
                    node.spec.max_restarts,
                    Duration::from_secs_f64(node.spec.restart_window_s),
                ),
                node,
                state: NodeState::Waiting { until: now },
                consecutive: 0,
                restarts: 0,
                died_at: None,
            })
            .collect();
        Self {
            exe,
            nodes,
            stopping: Box::new(|| false),
            _graph: graph,
            events: Vec::new(),
        }
    }

    /// Makes [`Supervisor::poll`] stop starting nodes as soon as `stopping` says so.
    pub fn stop_when(mut self, stopping: impl Fn() -> bool + Send + 'static) -> Self {
        self.stopping = Box::new(stopping);
        self
    }

    /// The pid of a running node.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.nodes
            .iter()
            .find(|n| n.node.spec.name == name)
            .and_then(|n| match &n.state {
                NodeState::Running { child, .. } => Some(child.id()),
                _ => None,
            })
    }

    /// Whether every node has finished for good.
    pub fn all_done(&self) -> bool {
        self.nodes
            .iter()
            .all(|n| matches!(n.state, NodeState::Done))
    }

    /// Whether some node ended for good with a failure (gave up, or never-restart died).
    pub fn any_failed(&self) -> bool {
        self.events
            .iter()
            .any(|e| matches!(e, SupervisorEvent::GaveUp { .. }))
    }

    fn record(&mut self, event: SupervisorEvent) {
        match &event {
            SupervisorEvent::Started { node, pid } => tracing::info!("started {node} (pid {pid})"),
            SupervisorEvent::Exited { node, status } => tracing::warn!("{node} exited: {status}"),
            SupervisorEvent::Restarted { node, pid, after } => {
                tracing::info!(
                    "restarted {node} (pid {pid}) {:.0} ms after it died",
                    after.as_secs_f64() * 1e3
                )
            }
            SupervisorEvent::GaveUp {
                node,
                restarts,
                window,
            } => {
                tracing::error!(
                    "{node} failed after {restarts} restarts within {:.0} s; not restarting it again",
                    window.as_secs_f64()
                )
            }
        }
        self.events.push(event);
    }

    /// Starts what is due, reaps what exited, schedules restarts. Call it often (the
    /// `run` loop does every 20 ms); it never blocks, and stops starting nodes as soon as
    /// the supervisor is told to stop.
    pub fn poll(&mut self) -> Result<(), LaunchError> {
        for i in 0..self.nodes.len() {
            if (self.stopping)() {
                return Ok(());
            }
            let now = Instant::now();
            let mut events = Vec::new();
            let mut clean = false;
            {
                let exe = &self.exe;
                let n = &mut self.nodes[i];
                let name = n.node.spec.name.clone();
                match &mut n.state {
                    NodeState::Running { child, since } => {
                        if let Ok(Some(status)) = child.try_wait() {
                            if since.elapsed() > HEALTHY_AFTER {
                                n.consecutive = 0;
                            }
                            n.died_at = Some(now);
                            let restart = should_restart(n.node.spec.restart, &status);
                            events.push(SupervisorEvent::Exited {
                                node: name.clone(),
                                status: describe(&status),
                            });
                            if restart && n.budget.allows(now) {
                                let delay = backoff_delay(&n.node.spec, n.consecutive);
                                n.state = NodeState::Waiting { until: now + delay };
                                clean = true;
                            } else {
                                n.state = NodeState::Done;
                                // Failed for good: out of restarts, or a failure with `never`.
                                if restart
                                    || (!status.success()
                                        && n.node.spec.restart == RestartPolicy::Never)
                                {
                                    events.push(SupervisorEvent::GaveUp {
                                        node: name,
                                        restarts: n.budget.used(now),
                                        window: Duration::from_secs_f64(
                                            n.node.spec.restart_window_s,
                                        ),
                                    });
                                }
                            }
                        }
                    }
                    NodeState::Waiting { until } if *until <= now => {
                        let restarts = n.restarts + u32::from(n.died_at.is_some());
                        let child = spawn_node(exe, &n.node, restarts)?;
                        let pid = child.id();
                        n.state = NodeState::Running { child, since: now };
                        events.push(match n.died_at.take() {
                            Some(died) => {
                                n.budget.spend(now);
                                n.consecutive += 1;
                                n.restarts = restarts;
                                SupervisorEvent::Restarted {
                                    node: name,
                                    pid,
                                    after: now - died,
                                }
                            }
                            None => SupervisorEvent::Started { node: name, pid },
                        });
                    }
                    _ => {}
                }
            }
            if clean {
                // A node killed with -9 leaves its shared memory behind: clean it before
                // the replacement starts, so the restart never trips over it.
                if let Ok(config) = crate::bus::iceoryx_config() {
                    crate::bus::cleanup_stale_resources(&config);
                }
            }
            for e in events {
                self.record(e);
            }
        }
        Ok(())
    }

    /// Stops every node: SIGTERM, then SIGKILL for those still there after `grace`.
    pub fn shutdown(&mut self, grace: Duration) {
        for node in &mut self.nodes {
            if let NodeState::Running { child, .. } = &mut node.state {
                // SAFETY: kill(2) on a child's pid with a valid signal number; the child
                // is not reaped yet (we hold it), so the pid is still its own.
                unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            }
        }
        let deadline = Instant::now() + grace;
        loop {
            let mut running = 0;
            for node in &mut self.nodes {
                if let NodeState::Running { child, .. } = &mut node.state {
                    match child.try_wait() {
                        Ok(Some(_)) | Err(_) => node.state = NodeState::Done,
                        Ok(None) => running += 1,
                    }
                }
            }
            if running == 0 {
                break;
            }
            if Instant::now() >= deadline {
                for node in &mut self.nodes {
                    if let NodeState::Running { child, .. } = &mut node.state {
                        tracing::warn!(
                            "{} did not stop within {grace:?}; killing it",
                            node.node.spec.name
                        );
                        let _ = child.kill();
                        let _ = child.wait();
                        node.state = NodeState::Done;
                    }
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        for node in &mut self.nodes {
            node.state = NodeState::Done;
        }
        if let Ok(config) = crate::bus::iceoryx_config() {
            // The whole graph when the supervisor was its last user (`run`); the dead
            // nodes' resources only when another process still has a node on it (the demo).
            crate::bus::remove_graph_leftovers(&config);
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        if self
            .nodes
            .iter()
            .any(|n| matches!(n.state, NodeState::Running { .. }))
        {
            self.shutdown(Duration::from_secs(3));
        }
    }
}

fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(0), _) => "exited normally".into(),
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".into(),
    }
}

fn spawn_node(exe: &Path, node: &GraphNode, restarts: u32) -> Result<Child, LaunchError> {
    let spec = &node.spec;
    let mut cmd = Command::new(exe);
    cmd.args(&node.argv)
        .envs(&spec.env)
        .env(RESTARTS_ENV, restarts.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().map_err(|cause| LaunchError::Spawn {
        node: spec.name.clone(),
        cause,
    })?;
    if let Some(out) = child.stdout.take() {
        forward_lines(spec.name.clone(), out, false);
    }
    if let Some(err) = child.stderr.take() {
        forward_lines(spec.name.clone(), err, true);
    }
    Ok(child)
}

/// Copies a child's output line by line, each prefixed with the node's name.
fn forward_lines(name: String, stream: impl Read + Send + 'static, to_stderr: bool) {
    std::thread::spawn(move || {
        let reader = BufReader::new(stream);
        for line in reader.lines().map_while(Result::ok) {
            if to_stderr {
                eprintln!("[{name}] {line}");
            } else {
                println!("[{name}] {line}");
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::launch::LaunchFile;

    #[test]
    fn backoff_doubles_and_caps() {
        let f = LaunchFile::parse(
            "[[node]]\nname = \"a\"\nrole = \"sink\"\n",
            Path::new("g.toml"),
            &[],
        )
        .unwrap();
        let n = &f.node[0];
        assert_eq!(backoff_delay(n, 0), Duration::from_millis(100));
        assert_eq!(backoff_delay(n, 1), Duration::from_millis(200));
        assert_eq!(backoff_delay(n, 3), Duration::from_millis(800));
        assert_eq!(backoff_delay(n, 30), Duration::from_millis(5000));
    }

    #[test]
    fn restart_policy() {
        use std::os::unix::process::ExitStatusExt;
        let ok = ExitStatus::from_raw(0);
        let failed = ExitStatus::from_raw(1 << 8);
        let killed = ExitStatus::from_raw(9);
        assert!(!should_restart(RestartPolicy::OnFailure, &ok));
        assert!(should_restart(RestartPolicy::OnFailure, &failed));
        assert!(should_restart(RestartPolicy::OnFailure, &killed));
        assert!(should_restart(RestartPolicy::Always, &ok));
        assert!(!should_restart(RestartPolicy::Never, &killed));
    }

    #[test]
    fn the_budget_is_per_window_not_for_life() {
        let t0 = Instant::now();
        let s = Duration::from_secs;
        let mut budget = RestartBudget::new(3, s(60));
        // Three restarts close together use it up...
        for t in [0, 5, 10] {
            assert!(budget.allows(t0 + s(t)));
            budget.spend(t0 + s(t));
        }
        assert!(!budget.allows(t0 + s(20)));
        assert_eq!(budget.used(t0 + s(20)), 3);
        // ...and a minute after the first it has one back, then all.
        assert!(budget.allows(t0 + s(60)));
        assert_eq!(budget.used(t0 + s(71)), 0);
        // A node that fails every 30 s restarts forever on a budget of 3 a minute.
        let mut budget = RestartBudget::new(3, s(60));
        for k in 0..100 {
            let t = t0 + s(30 * k);
            assert!(budget.allows(t), "restart {k}");
            budget.spend(t);
        }
        // A budget of 0 never restarts.
        assert!(!RestartBudget::new(0, s(60)).allows(t0));
    }
}
