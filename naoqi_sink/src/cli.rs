//! The sink's command line (its flags and `[sink]` section; the binary's sink role runs
//! [`crate::node::run`] with them), `say` and `stop`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context};

use crate::config::SinkConfig;
use crate::duration::EstimatorKind;

/// Arguments of `gesticulate sink`.
#[derive(Debug, Clone, clap::Args)]
pub struct SinkArgs {
    /// Config file (TOML, one section a role; this role reads `[sink]`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Robot: `sim`, `sim:DIR`, `log:FILE.csv`, `tcp://HOST:9559`, `tcps://[USER@]HOST:9503`.
    #[arg(long)]
    pub robot: Option<String>,
    /// Connect and read the robot's pose, log what would be sent, never move it.
    #[arg(long)]
    pub dry_run: bool,
    /// Fraction of each joint's max velocity the robot may use, (0, 1].
    #[arg(long)]
    pub speed_cap: Option<f32>,
    /// Duration estimator: `wav`, `espeak` or `rate`.
    #[arg(long)]
    pub estimator: Option<String>,
    /// Do not stream `gesticulate/pose` to the robot between utterances.
    #[arg(long)]
    pub no_imitate: bool,
    /// Seed of the units of the first utterance.
    #[arg(long)]
    pub seed: Option<u64>,
    /// No video of the sim when the sink stops (its CSVs are written all the same).
    #[arg(long)]
    pub no_video: bool,
    /// File with the robot's password for `tcps` (else `GESTICULATE_ROBOT_PASSWORD`).
    #[arg(long)]
    pub password_file: Option<PathBuf>,
    /// Robots whose TLS certificate is trusted, recorded at first use (default
    /// `$XDG_CONFIG_HOME/gesticulate/known_robots`).
    #[arg(long, value_name = "FILE")]
    pub known_robots: Option<PathBuf>,
    /// Accept only this certificate from the `tcps` robot, `sha256:HEX` (see `gesticulate
    /// robot-fingerprint`); known_robots is then not used.
    #[arg(long, value_name = "sha256:HEX")]
    pub robot_fingerprint: Option<String>,
}

fn parse_estimator(s: &str) -> anyhow::Result<EstimatorKind> {
    Ok(match s {
        "wav" => EstimatorKind::Wav,
        "espeak" => EstimatorKind::Espeak,
        "rate" => EstimatorKind::Rate,
        other => bail!("--estimator {other}: expected wav, espeak or rate"),
    })
}

/// The config of `args`: the file's `[sink]` section with the flags over it.
pub fn sink_config(args: &SinkArgs) -> anyhow::Result<SinkConfig> {
    let mut c: SinkConfig =
        gesticulate_runtime::config::load_section(args.config.as_deref(), "sink")?;
    if let Some(r) = &args.robot {
        c.robot = r.clone();
    }
    c.dry_run |= args.dry_run;
    if let Some(s) = args.speed_cap {
        c.speed_cap = s;
    }
    if let Some(e) = &args.estimator {
        c.estimator = parse_estimator(e)?;
    }
    if args.no_imitate {
        c.imitate = false;
    }
    if args.seed.is_some() {
        c.seed = args.seed;
    }
    if args.no_video {
        c.sim_video = false;
    }
    if args.password_file.is_some() {
        c.password_file = args.password_file.clone();
    }
    if args.known_robots.is_some() {
        c.known_robots = args.known_robots.clone();
    }
    if args.robot_fingerprint.is_some() {
        c.robot_fingerprint = args.robot_fingerprint.clone();
    }
    c.validate()?;
    Ok(c)
}

/// Arguments of `gesticulate robot-fingerprint`.
#[derive(Debug, Clone, clap::Args)]
pub struct RobotFingerprintArgs {
    /// The robot, `tcps://HOST:9503` (NAOqi 2.9).
    pub url: String,
    /// The known_robots file to compare with (default
    /// `$XDG_CONFIG_HOME/gesticulate/known_robots`).
    #[arg(long, value_name = "FILE")]
    pub known_robots: Option<PathBuf>,
}

/// What `gesticulate robot-fingerprint` prints: the fingerprint of the certificate the
/// robot presents (read by a handshake alone: no login, nothing recorded), then what
/// known_robots says of it.
pub fn robot_fingerprint_report(args: &RobotFingerprintArgs) -> anyhow::Result<String> {
    use crate::known_robots::{self, TrustOnFirstUse, Verdict};
    use gesticulate_qi::{presented_certificate, Endpoint};

    let endpoint = Endpoint::parse(&args.url)?;
    let presented = presented_certificate(&endpoint)?;
    let file = match &args.known_robots {
        Some(f) => f.clone(),
        None => known_robots::default_path_from_env()?,
    };
    let known = TrustOnFirstUse::new(file.clone(), &endpoint);
    let key = known_robots::key(&endpoint);
    let verdict = match known.judge(&presented)? {
        Verdict::Known => format!("the certificate {} records for {key}", file.display()),
        Verdict::New => format!(
            "not in {}: the first connection will record it (compare it with the robot's own certificate first, or pin it with --robot-fingerprint)",
            file.display()
        ),
        Verdict::Changed { recorded, line } => format!(
            "NOT the one {}:{line} records for {key} ({recorded}): a connection would be refused",
            file.display()
        ),
    };
    Ok(format!("{presented}\n{verdict}\n"))
}

/// Runs `gesticulate robot-fingerprint`.
pub fn robot_fingerprint(args: RobotFingerprintArgs) -> anyhow::Result<()> {
    print!("{}", robot_fingerprint_report(&args)?);
    Ok(())
}

/// Arguments of `gesticulate say`.
#[derive(Debug, Clone, clap::Args)]
pub struct SayArgs {
    /// What the robot is to say (UTF-8, at most 1 KiB).
    pub text: String,
    /// Config file (TOML, one section a role).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Known duration of the speech, seconds (else the sink estimates it).
    #[arg(long)]
    pub duration: Option<f32>,
    /// WAV file of the speech, for an exact duration.
    #[arg(long)]
    pub wav: Option<PathBuf>,
    /// Wait until the utterance is done.
    #[arg(long)]
    pub wait: bool,
    /// Seconds to wait for the sink to accept (and with --wait, for the utterance to end,
    /// beyond its duration).
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f32,
}

/// Runs `gesticulate say`: prints the utterance's id once the sink accepted it.
pub fn say(args: SayArgs) -> anyhow::Result<()> {
    use gesticulate_runtime::bus::Bus;
    use gesticulate_runtime::services::{self, Delivery};
    use gesticulate_runtime::{RobotEventKind, SpeechRequest, UtteranceEnd};

    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration {d}: must be a positive number of seconds");
        }
    }
    let wav = match &args.wav {
        Some(p) => Some(
            std::fs::canonicalize(p)
                .with_context(|| format!("--wav {}", p.display()))?
                .display()
                .to_string(),
        ),
        None => None,
    };
    let request = SpeechRequest::new(&args.text, args.duration, wav.as_deref())?;
    let timeout = Duration::from_secs_f32(args.timeout.max(0.1));
    let bus = Bus::new(&format!("say_{}", std::process::id()))?;
    // Subscribed before asking, so the Done event cannot be missed.
    let events = if args.wait {
        Some(bus.subscriber(&services::ROBOT, Delivery::Lossless)?)
    } else {
        None
    };
    let client = bus.speech_client()?;
    let response = client
        .request(&request, timeout)
        .context("the sink did not answer (is `gesticulate sink` running?)")?;
    if response.accepted == 0 {
        bail!("the sink refused: {}", response.reason());
    }
    println!("{}", response.id);
    tracing::info!(
        id = response.id,
        duration_s = response.duration_s,
        units = response.units,
        "accepted"
    );
    let Some(events) = events else { return Ok(()) };
    // Utterances before this one may still be playing: wait for them too.
    let deadline = std::time::Instant::now()
        + Duration::from_secs_f32(response.duration_s.max(0.0) * 2.0 + 60.0)
        + timeout;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            bail!("utterance {} did not finish in time", response.id);
        }
        if !bus.sleep(Duration::ZERO) {
            bail!("interrupted while waiting for utterance {}", response.id);
        }
        if let Some(m) = events.next_timeout(left.min(Duration::from_millis(200)))? {
            if m.utterance_id == response.id && m.kind == RobotEventKind::UtteranceDone as u8 {
                if UtteranceEnd::from_u8(m.status) == Some(UtteranceEnd::Stopped) {
                    bail!(
                        "utterance {} was stopped (`gesticulate stop`) before it finished",
                        response.id
                    );
                }
                tracing::info!(id = response.id, "done");
                return Ok(());
            }
        }
    }
}

/// Arguments of `gesticulate stop`.
#[derive(Debug, Clone, clap::Args)]
pub struct StopArgs {
    /// Let the robot move again after a stop (speech requests and imitation are taken
    /// again; the robot waits at rest until then).
    #[arg(long)]
    pub release: bool,
}

/// Runs `gesticulate stop`: every sink of the graph (and, through its bridges, of the
/// graphs bridged to it) holds, then goes to rest, and stays stopped until
/// `gesticulate stop --release`.
pub fn stop(args: StopArgs) -> anyhow::Result<()> {
    use gesticulate_runtime::bus::{
        list_nodes, Bus, StopCommand, StopOrigin, StopSignal, PREFIX_ENV,
    };

    let graph = match std::env::var(PREFIX_ENV) {
        Ok(prefix) => format!("graph `{prefix}`"),
        Err(_) => format!("the default graph (no {PREFIX_ENV})"),
    };
    if !list_nodes()?.iter().any(|n| n.alive) {
        bail!("no node of {graph} is running: there is no sink to stop");
    }
    let command = if args.release {
        StopCommand::Release
    } else {
        StopCommand::Stop
    };
    let bus = Bus::new(&format!("stop_{}", std::process::id()))?;
    let listeners = bus.stop_notifier()?.send(StopSignal {
        command,
        origin: StopOrigin::Local,
    })?;
    let what = if args.release { "release" } else { "stop" };
    if listeners == 0 {
        println!("{what} sent; no sink or bridge of {graph} listens, so nothing was stopped");
    } else {
        println!("{what} sent to {listeners} sink(s) and bridge(s) of {graph}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args() -> SinkArgs {
        SinkArgs {
            config: None,
            robot: None,
            dry_run: false,
            speed_cap: None,
            estimator: None,
            no_imitate: false,
            seed: None,
            no_video: false,
            password_file: None,
            known_robots: None,
            robot_fingerprint: None,
        }
    }

    #[test]
    fn flags_override_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("g.toml");
        std::fs::write(
            &file,
            "[sink]\nrobot = \"log:x.csv\"\nspeed_cap = 0.2\nestimator = \"espeak\"\n",
        )
        .unwrap();
        let mut a = args();
        a.config = Some(file);
        let c = sink_config(&a).unwrap();
        assert_eq!(
            (c.robot.as_str(), c.speed_cap, c.estimator),
            ("log:x.csv", 0.2, EstimatorKind::Espeak)
        );
        a.robot = Some("sim".into());
        a.speed_cap = Some(0.4);
        a.estimator = Some("rate".into());
        a.no_imitate = true;
        let c = sink_config(&a).unwrap();
        assert_eq!(
            (c.robot.as_str(), c.speed_cap, c.estimator, c.imitate),
            ("sim", 0.4, EstimatorKind::Rate, false)
        );
        a.speed_cap = Some(3.0);
        assert!(sink_config(&a)
            .unwrap_err()
            .to_string()
            .contains("speed_cap"));
        a.speed_cap = None;
        a.estimator = Some("guess".into());
        assert!(sink_config(&a).unwrap_err().to_string().contains("guess"));
    }
}
