//! Command-line entry point of the benchmarks.

use std::path::PathBuf;

use anyhow::{bail, Context};

use crate::harness::{run_hop, run_peer, PeerArgs, PeerProgram, Pinning};
use crate::link::{Transport, Wake};
use crate::plan::{hops, Profile};
use crate::report::{fill_ratios, table, Hop, Machine, Percentiles, Report, RunInfo, Split};

/// How the hop latency is measured, as the report states it.
pub const METHOD: &str =
    "one-way: the sender fills the whole payload, then writes CLOCK_MONOTONIC into it \
    and sends; the receiver reads the clock once it holds the whole message. A 24-byte \
    acknowledgement paces the sender: one message in flight, no queue.";

/// Arguments of `gesticulate bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Config file (TOML, one section a role).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Short run (under two minutes on a 2-core VM): fewer messages a hop.
    #[arg(long, conflicts_with = "tiny")]
    pub quick: bool,
    /// A few messages of two sizes: checks that the harness runs, measures nothing.
    #[arg(long)]
    pub tiny: bool,
    /// Write the report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write an SVG plot of p50/p99 latency against payload size to FILE.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Pin the sender and receiver processes: `--pin` alone is CPUs 0,1; `--pin 0,0` puts
    /// both on one CPU.
    #[arg(long, value_name = "SENDER,RECEIVER", num_args = 0..=1, default_missing_value = "0,1", value_delimiter = ',')]
    pub pin: Option<Vec<usize>>,
    /// Recorded messages a hop, overriding the profile's counts.
    #[arg(long)]
    pub iterations: Option<u64>,
    /// Measure only this transport (repeatable).
    #[arg(long = "transport", value_enum)]
    pub transports: Vec<Transport>,
    /// Measure only this wake mode (repeatable).
    #[arg(long = "wake", value_enum)]
    pub wakes: Vec<Wake>,
    /// Skip the compute micro-benchmarks (retarget, hands, generator, sink, stop).
    #[arg(long)]
    pub no_compute: bool,
    /// Skip the launched graph (end to end and per hop in `launch/bench.toml`'s graph).
    #[arg(long)]
    pub no_graph: bool,

    // The peer process of a hop: the bench re-executes itself with these.
    #[arg(long, hide = true, value_enum)]
    pub peer: Option<Transport>,
    #[arg(long, hide = true, value_enum, default_value = "event")]
    pub peer_wake: Wake,
    #[arg(long, hide = true, default_value_t = 0)]
    pub peer_bytes: usize,
    #[arg(long, hide = true, default_value_t = 0)]
    pub peer_count: u64,
    #[arg(long, hide = true, default_value = "")]
    pub peer_endpoint: String,
    #[arg(long, hide = true)]
    pub peer_cpu: Option<usize>,
}

/// Runs `gesticulate bench`.
pub fn bench(
    args: BenchArgs,
    registry: &gesticulate_runtime::launch::Registry,
) -> anyhow::Result<()> {
    if let Some(transport) = args.peer {
        return run_peer(&PeerArgs {
            transport,
            wake: args.peer_wake,
            bytes: args.peer_bytes,
            count: args.peer_count,
            endpoint: args.peer_endpoint,
            cpu: args.peer_cpu,
        })
        .with_context(|| format!("bench peer ({})", transport.name()));
    }
    if let Some(config) = &args.config {
        bail!(
            "{}: `gesticulate bench` has no config settings; use its flags",
            config.display()
        );
    }
    let profile = if args.tiny {
        Profile::Tiny
    } else if args.quick {
        Profile::Quick
    } else {
        Profile::Full
    };
    let machine = Machine::this_host();
    let pinning = match args.pin.as_deref() {
        None => None,
        Some([sender, receiver]) => Some(Pinning {
            sender_cpu: *sender,
            receiver_cpu: *receiver,
        }),
        Some(other) => bail!("--pin takes two CPUs, SENDER,RECEIVER; got {other:?}"),
    };
    if let Some(p) = pinning {
        for cpu in [p.sender_cpu, p.receiver_cpu] {
            if cpu >= machine.cpus {
                bail!(
                    "--pin: CPU {cpu} does not exist; this machine has {} (0..{})",
                    machine.cpus,
                    machine.cpus
                );
            }
        }
    }
    let peer = PeerProgram::this_binary().context("finding this binary to start the peer")?;

    let plans = hops(profile, &args.transports, &args.wakes, args.iterations);
    let mut results = Vec::with_capacity(plans.len());
    for plan in &plans {
        eprintln!(
            "bench: {} {} {} B, {} messages (+{} warm-up)",
            plan.transport.name(),
            plan.wake.name(),
            plan.bytes,
            plan.iterations,
            plan.warmup
        );
        let outcome = run_hop(plan, &peer, pinning).with_context(|| {
            format!(
                "hop {} {} of {} bytes",
                plan.transport.name(),
                plan.wake.name(),
                plan.bytes
            )
        })?;
        results.push(Hop {
            transport: plan.transport,
            wake: plan.wake,
            bytes: plan.bytes,
            latency: Percentiles::of(&outcome.histogram),
            lost_wakeups: outcome.lost_wakeups,
            p50_ratio_to_iceoryx2: None,
            p99_ratio_to_iceoryx2: None,
        });
    }
    fill_ratios(&mut results);
    let compute = if args.no_compute {
        Vec::new()
    } else {
        eprintln!("bench: compute");
        let mut rows = crate::compute::run(profile).context("compute benchmarks")?;
        eprintln!("bench: stop");
        rows.push(crate::stop::run(profile).context("the stop benchmark")?);
        rows
    };

    let (mut end_to_end, mut end_to_end_max_rate, mut hops_in_graph) = (None, None, Vec::new());
    if !args.no_graph {
        let [paced, flat_out] = profile.graph_runs();
        for (plan, is_paced) in [(paced, true), (flat_out, false)] {
            eprintln!(
                "bench: graph of launch/bench.toml, source at {} Hz, {:?} of commands",
                plan.rate_hz, plan.collect
            );
            let outcome = crate::graph::run(&plan, registry)
                .with_context(|| format!("the graph with its source at {} Hz", plan.rate_hz))?;
            if is_paced {
                end_to_end = Some(outcome.end_to_end);
                hops_in_graph = outcome.hops;
            } else {
                end_to_end_max_rate = Some(outcome.end_to_end);
            }
        }
    }

    let end_to_end_split = if args.no_graph {
        None
    } else {
        let [paced, _] = profile.graph_runs();
        eprintln!(
            "bench: the same graph split in two by bridges, source at {} Hz",
            paced.rate_hz
        );
        let outcome = crate::graph::run_split(&paced, registry)
            .context("the graph split in two by bridges")?;
        Some(Split::beside(outcome.end_to_end, end_to_end.as_ref()))
    };

    let restarts = if args.no_graph {
        Vec::new()
    } else {
        eprintln!("bench: restarts of a SIGKILLed node");
        let times = if args.tiny { 1 } else { 3 };
        crate::graph::restarts(times, registry).context("the restart benchmark")?
    };

    let report = Report {
        machine,
        run: RunInfo {
            profile: profile.name().to_owned(),
            command: std::env::args().collect::<Vec<_>>().join(" "),
            method: METHOD.to_owned(),
            pinning,
        },
        hops: results,
        compute,
        end_to_end,
        end_to_end_max_rate,
        hops_in_graph,
        end_to_end_split,
        restarts,
    };
    print!("{}", table(&report));
    if let Some(path) = &args.json {
        let json = serde_json::to_string_pretty(&report).context("encoding the report")?;
        std::fs::write(path, json + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.plot {
        let title = format!(
            "gesticulate bench ({}): {} cpus, {}",
            profile.name(),
            report.machine.cpus,
            report.machine.cpu_model
        );
        std::fs::write(path, crate::plot::svg(&report.hops, &title))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
