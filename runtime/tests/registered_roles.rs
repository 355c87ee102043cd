//! Roles registered by a program other than `gesticulate`, launched by the runtime's own
//! launcher: the runtime lists no role, so a test build can add its own without any
//! change to the runtime. This binary is both the launcher (no arguments) and every node
//! (`<role> <args>`, as the supervisor starts it).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gesticulate_runtime::bus::{Bus, Flow, LeftoversGuard, PREFIX_ENV};
use gesticulate_runtime::launch::{Graph, LaunchFile, Ports, Registry, Role, RunningGraph};
use gesticulate_runtime::msg::Pose;
use gesticulate_runtime::services::{self, Delivery};

/// `beacon --value V`: publishes poses whose first joint is V, every 10 ms.
#[derive(Debug, Clone, clap::Args)]
struct BeaconArgs {
    #[arg(long)]
    value: f32,
}

/// `listener`: reads skeletons (and writes nothing); it cannot work alone.
#[derive(Debug, Clone, clap::Args)]
struct ListenerArgs {}

/// `sleeper --tag T`: an iceoryx2 node that does nothing until SIGTERM.
#[derive(Debug, Clone, clap::Args)]
struct SleeperArgs {
    #[arg(long)]
    tag: String,
}

fn beacon(args: BeaconArgs) -> anyhow::Result<()> {
    let bus = Bus::new("beacon")?;
    let mut poses = bus.publisher(&services::POSE)?;
    bus.run(&[], Some(Duration::from_millis(10)), |_| {
        let mut pose = Pose::default();
        pose.joints[0] = args.value;
        poses.publish(pose)?;
        Ok(Flow::Continue)
    })?;
    Ok(())
}

fn sleeper(_: SleeperArgs) -> anyhow::Result<()> {
    let bus = Bus::new("sleeper")?;
    while bus.sleep(Duration::from_millis(50)) {}
    Ok(())
}

fn registry() -> Registry {
    Registry::new()
        .role(Role::<BeaconArgs> {
            name: "beacon",
            about: "publishes poses",
            section: None,
            ports: |_| Ok(Ports::new().writes(services::POSE.name)),
            run: beacon,
        })
        .role(Role::<ListenerArgs> {
            name: "listener",
            about: "reads skeletons",
            section: None,
            ports: |_| Ok(Ports::new().reads(services::SKELETON.name)),
            run: |_| Ok(()),
        })
        .role(Role::<SleeperArgs> {
            name: "sleeper",
            about: "an idle node",
            section: None,
            ports: |_| Ok(Ports::new()),
            run: sleeper,
        })
}

/// As a node: the role named by the first argument, run as `gesticulate` runs its roles.
fn run_role(registry: &Registry, args: &[String]) -> Option<anyhow::Result<()>> {
    let role = registry.get(args.first()?)?;
    let matches = match role.command().try_get_matches_from(args) {
        Ok(m) => m,
        Err(e) => return Some(Err(e.into())),
    };
    Some(role.run(&matches))
}

fn graph(text: &str, registry: &Registry) -> anyhow::Result<Graph> {
    let file = LaunchFile::parse(text, Path::new("test-graph.toml"), &[])?;
    Ok(Graph::new(file, registry)?)
}

/// A role registered here runs as a node of a graph and publishes on the bus.
fn a_registered_role_launches_in_a_graph(registry: &Registry) -> anyhow::Result<()> {
    let prefix = format!("gtreg{}_", std::process::id());
    let _leftovers = LeftoversGuard(prefix.clone());
    std::env::set_var(PREFIX_ENV, &prefix);
    let g = graph(
        "[[node]]\nname = \"b\"\nrole = \"beacon\"\nargs = [\"--value\", \"0.25\"]\n",
        registry,
    )?;
    anyhow::ensure!(g.check().is_ok(), "{}", g.check());
    let bus = Bus::new("registered-roles-test")?;
    let poses = bus.subscriber(&services::POSE, Delivery::Newest)?;
    let running = RunningGraph::start(g, std::env::current_exe()?)?;
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seen = None;
    while Instant::now() < deadline {
        if let Some(p) = poses.next_timeout(Duration::from_millis(100))? {
            seen = Some(p.joints[0]);
            break;
        }
    }
    let events = running.stop();
    anyhow::ensure!(
        seen == Some(0.25),
        "no pose from the beacon node (got {seen:?}); supervisor: {events:?}"
    );
    Ok(())
}

/// A registered role's needs are checked: it is refused before anything starts.
fn a_registered_role_without_its_input_is_refused(registry: &Registry) -> anyhow::Result<()> {
    let g = graph("[[node]]\nname = \"l\"\nrole = \"listener\"\n", registry)?;
    let Err(e) = RunningGraph::start(g, std::env::current_exe()?) else {
        anyhow::bail!("a listener with no skeleton source was started");
    };
    let e = e.to_string();
    anyhow::ensure!(
        e.contains("`l`") && e.contains("gesticulate/skeleton"),
        "the error does not name the node and the service: {e}"
    );
    Ok(())
}

/// `run` on a graph of 500 nodes stops on SIGTERM while it is still starting them, and
/// leaves no node behind.
fn sigterm_while_starting_stops_the_graph(_: &Registry) -> anyhow::Result<()> {
    let tag = format!("t{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("gtreg-launch-{tag}"));
    std::fs::create_dir_all(&dir)?;
    let launch = dir.join("big.toml");
    let text: String = (0..500)
        .map(|i| {
            format!(
                "[[node]]\nname = \"n{i}\"\nrole = \"sleeper\"\nargs = [\"--tag\", \"{tag}\"]\nrestart = \"never\"\n"
            )
        })
        .collect();
    std::fs::write(&launch, text)?;
    let prefix = format!("gtbig{}_", std::process::id());
    let _leftovers = LeftoversGuard(prefix.clone());
    let mut launcher = Command::new(std::env::current_exe()?)
        .arg("--launch")
        .arg(&launch)
        .env(PREFIX_ENV, &prefix)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()?;
    // The supervisor logs each start.
    let log = launcher.stderr.take().expect("piped");
    let started = std::thread::spawn(move || {
        use std::io::BufRead;
        std::io::BufReader::new(log)
            .lines()
            .map_while(Result::ok)
            .filter(|l| l.contains("started n"))
            .count()
    });
    // Once a few nodes run, ask it to stop.
    let deadline = Instant::now() + Duration::from_secs(60);
    while sleepers(&tag) < 5 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: kill(2) with a valid signal on our own, not yet reaped, child.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGTERM) };
    let asked = Instant::now();
    let status = loop {
        if let Some(s) = launcher.try_wait()? {
            break s;
        }
        if asked.elapsed() > Duration::from_secs(60) {
            let _ = launcher.kill();
            anyhow::bail!("`run` did not stop within a minute of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let _ = std::fs::remove_dir_all(&dir);
    let started = started.join().unwrap_or(0);
    anyhow::ensure!(
        started < 500,
        "all {started} nodes were started after SIGTERM arrived"
    );
    let left = sleepers(&tag);
    anyhow::ensure!(left == 0, "{left} nodes outlived the graph");
    anyhow::ensure!(status.code().is_some(), "`run` died of a signal: {status}");
    // Nodes killed while iceoryx2 was creating them left nothing behind either.
    let files = gesticulate_runtime::bus::graph_files(&prefix)?;
    anyhow::ensure!(files.is_empty(), "the graph left {files:?}");
    Ok(())
}

/// Processes whose command line carries `tag`.
fn sleepers(tag: &str) -> usize {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return 0;
    };
    dir.filter_map(Result::ok)
        .filter(|e| {
            std::fs::read(e.path().join("cmdline"))
                .map(|c| c.split(|b| *b == 0).any(|arg| arg == tag.as_bytes()))
                .unwrap_or(false)
        })
        .filter(|e| {
            // A zombie (exited, not yet reaped by its launcher) is no longer a node.
            std::fs::read_to_string(e.path().join("stat"))
                .map(|s| {
                    !s.rsplit(')')
                        .next()
                        .unwrap_or("")
                        .trim_start()
                        .starts_with('Z')
                })
                .unwrap_or(false)
        })
        .count()
}

/// One test of this harness-free binary.
type TestFn = fn(&Registry) -> anyhow::Result<()>;

fn main() -> std::process::ExitCode {
    let registry = registry();
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(result) = run_role(&registry, &args) {
        return match result {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e:#}");
                std::process::ExitCode::FAILURE
            }
        };
    }
    if args.first().map(String::as_str) == Some("--launch") {
        // As `gesticulate run` does, with this binary's registry.
        gesticulate_runtime::log::init();
        let run = gesticulate_runtime::launch::RunArgs {
            launch_file: args[1].clone().into(),
            set: Vec::new(),
            duration: None,
            check: false,
        };
        return match gesticulate_runtime::launch::run(run, &registry) {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(_) => std::process::ExitCode::FAILURE,
        };
    }
    let tests: [(&str, TestFn); 3] = [
        (
            "a_registered_role_launches_in_a_graph",
            a_registered_role_launches_in_a_graph,
        ),
        (
            "a_registered_role_without_its_input_is_refused",
            a_registered_role_without_its_input_is_refused,
        ),
        (
            "sigterm_while_starting_stops_the_graph",
            sigterm_while_starting_stops_the_graph,
        ),
    ];
    let filter = args.iter().find(|a| !a.starts_with('-'));
    let mut failed = 0;
    let mut passed = 0;
    for (name, test) in tests {
        if filter.is_some_and(|f| !name.contains(f.as_str())) {
            continue;
        }
        match test(&registry) {
            Ok(()) => {
                passed += 1;
                println!("test {name} ... ok");
            }
            Err(e) => {
                failed += 1;
                println!("test {name} ... FAILED: {e:#}");
            }
        }
    }
    println!("{passed} passed, {failed} failed");
    if failed == 0 {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::FAILURE
    }
}
