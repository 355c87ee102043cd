//! `gesticulate run <launch.toml>`: checks the graph, then starts and supervises it until
//! Ctrl-C/SIGTERM (or `--duration`); `--check` only prints the check.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock};
use std::time::{Duration, Instant};

use anyhow::Context;

use super::file::{parse_set, LaunchError, LaunchFile};
use super::graph::Graph;
use super::role::Registry;
use super::supervisor::{Supervisor, SupervisorEvent};

/// Set by SIGINT/SIGTERM; static so the reader is a plain `fn`.
static STOP: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// Installs SIGINT/SIGTERM handlers that set a flag; returns the flag's reader. Through
/// signal-hook, whose handler only stores to the atomic (async-signal-safe) and which
/// chains with any handler installed before.
pub fn install_stop_handler() -> std::io::Result<fn() -> bool> {
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&STOP))?;
    }
    Ok(|| STOP.load(Ordering::SeqCst))
}

/// A supervisor running on a thread of its own, for callers (the demo, the bench) that
/// drive the graph while it runs.
pub struct RunningGraph {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Vec<SupervisorEvent>>>,
}

impl RunningGraph {
    /// Checks `graph`, starts its nodes from `exe` and supervises them until
    /// [`RunningGraph::stop`].
    pub fn start(graph: Graph, exe: PathBuf) -> Result<Self, LaunchError> {
        graph.ensure_sound()?;
        let stop = Arc::new(AtomicBool::new(false));
        let asked = stop.clone();
        let mut supervisor =
            Supervisor::new(graph, exe).stop_when(move || asked.load(Ordering::SeqCst));
        supervisor.poll()?;
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            while !flag.load(Ordering::SeqCst) {
                if let Err(e) = supervisor.poll() {
                    tracing::error!("{e}");
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            supervisor.shutdown(Duration::from_secs(5));
            std::mem::take(&mut supervisor.events)
        });
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// Stops every node and returns what the supervisor did.
    pub fn stop(mut self) -> Vec<SupervisorEvent> {
        self.stop_inner()
    }

    fn stop_inner(&mut self) -> Vec<SupervisorEvent> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for RunningGraph {
    fn drop(&mut self) {
        self.stop_inner();
    }
}

/// Arguments of `gesticulate run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The launch file (TOML).
    pub launch_file: PathBuf,
    /// Replace `${NAME}` in the launch file with VALUE (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Stop the graph after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Print each node's inputs and outputs and what is missing, start nothing; exit
    /// non-zero when a node reads a service no node writes or names an unknown one.
    #[arg(long)]
    pub check: bool,
}

/// Loads the launch file of `args` against `registry`.
pub fn load_graph(args: &RunArgs, registry: &Registry) -> Result<Graph, LaunchError> {
    let sets = args
        .set
        .iter()
        .map(|s| parse_set(s))
        .collect::<Result<Vec<_>, _>>()?;
    Graph::new(LaunchFile::load(&args.launch_file, &sets)?, registry)
}

/// Runs `gesticulate run`: refuses a graph that does not hold together before starting
/// any process.
pub fn run(args: RunArgs, registry: &Registry) -> anyhow::Result<()> {
    // Installed first: a SIGTERM while hundreds of nodes are starting still stops them.
    let stopping = install_stop_handler().context("cannot install the SIGINT/SIGTERM handler")?;
    let graph = load_graph(&args, registry)?;
    if args.check {
        let check = graph.check();
        println!("{check}");
        anyhow::ensure!(
            check.is_ok(),
            "{}: {} problem(s) in the graph",
            check.path.display(),
            check.problems.len()
        );
        return Ok(());
    }
    graph.ensure_sound()?;
    let exe = std::env::current_exe()?;
    let mut supervisor = Supervisor::new(graph, exe).stop_when(stopping);
    let started = Instant::now();
    let end = args
        .duration
        .map(|d| started + Duration::from_secs_f64(d.max(0.0)));
    while !stopping() && !supervisor.all_done() && end.is_none_or(|e| Instant::now() < e) {
        supervisor.poll()?;
        std::thread::sleep(Duration::from_millis(20));
    }
    tracing::info!("stopping the graph");
    supervisor.shutdown(Duration::from_secs(5));
    if supervisor.any_failed() {
        anyhow::bail!("some nodes failed for good (see the log above)");
    }
    Ok(())
}
