//! The role registry: every role this binary can start as a node of a graph, with its
//! arguments, config section, the services it reads and writes (as a function of its
//! arguments and config) and its run function. The runtime's launcher and config loader
//! know roles only through this table; adding a role is one entry here (and its crate).

use gesticulate_runtime::launch::{Ports, Registry, Role};
use gesticulate_runtime::services::{CAMERA, HANDS, POSE, ROBOT, SKELETON, SPEECH, UNITS};
use gesticulate_runtime::tools::{self, Service};

use gesticulate_bridge::cli::BridgeArgs;
use gesticulate_bridge::plan::Bridged;
use gesticulate_generator::cli::GenerateArgs;
use gesticulate_naoqi_sink::cli::SinkArgs;
use gesticulate_naoqi_sink::sim::SIM_POSE_CSV;
use gesticulate_publishers::cli::{CameraArgs, HandsArgs, SkeletonArgs};
use gesticulate_publishers::node::{CameraSourceKind, SkeletonSourceKind};
use gesticulate_runtime::cli::{PlayArgs, RecordArgs, StatsArgs};

use crate::retarget::RetargetArgs;

/// Config sections read by tools that are not roles.
const TOOL_SECTIONS: [&str; 4] = ["train", "dataset", "eval", "bench"];

/// Every role of `gesticulate`.
pub fn registry() -> Registry {
    let registry = Registry::new()
        .role(Role::<SkeletonArgs> {
            name: "skeleton",
            about: "Publish skeletons from a sensor backend (replay, udp, synthetic, camera-pose)",
            section: Some("skeleton"),
            ports: skeleton_ports,
            run: gesticulate_publishers::cli::skeleton,
        })
        .role(Role::<CameraArgs> {
            name: "camera",
            about: "Publish camera frames (opencv, synthetic gloves)",
            section: Some("camera"),
            ports: camera_ports,
            run: gesticulate_publishers::cli::camera,
        })
        .role(Role::<HandsArgs> {
            name: "hands",
            about: "Classify glove colours into wrist yaw",
            section: Some("hands"),
            ports: hands_ports,
            run: gesticulate_publishers::cli::hands,
        })
        .role(Role::<RetargetArgs> {
            name: "retarget",
            about: "Map skeletons onto Pepper's joints (online, or offline with --input/--output)",
            section: Some("retarget"),
            ports: retarget_ports,
            run: crate::retarget::retarget,
        })
        .role(Role::<GenerateArgs> {
            name: "generate",
            about: "Serve units of movement from an ONNX generator (or write them with --output)",
            section: Some("generate"),
            ports: generate_ports,
            run: gesticulate_generator::cli::generate,
        })
        .role(Role::<SinkArgs> {
            name: "sink",
            about: "Turn speech requests and poses into robot commands",
            section: Some("sink"),
            ports: sink_ports,
            run: sink,
        })
        .role(Role::<BridgeArgs> {
            name: "bridge",
            about: "Carry services to and from other hosts over Zenoh",
            section: Some("bridge"),
            ports: bridge_ports,
            run: gesticulate_bridge::cli::bridge,
        })
        .role(Role::<RecordArgs> {
            name: "record",
            about: "Record services to MCAP",
            section: None,
            ports: record_ports,
            run: gesticulate_runtime::cli::record,
        })
        .role(Role::<PlayArgs> {
            name: "play",
            about: "Publish an MCAP recording again",
            section: None,
            ports: play_ports,
            run: gesticulate_runtime::cli::play,
        })
        .role(Role::<StatsArgs> {
            name: "stats",
            about: "Rate and latency of a service",
            section: None,
            ports: stats_ports,
            run: gesticulate_runtime::cli::stats,
        });
    TOOL_SECTIONS
        .into_iter()
        .fold(registry, |r, section| r.tool_section(section))
}

fn skeleton_ports(args: &SkeletonArgs) -> anyhow::Result<Ports> {
    let plan = gesticulate_publishers::cli::skeleton_plan(args)?;
    let ports = Ports::new().writes(SKELETON.name);
    Ok(match plan.source {
        // The markerless source reads frames and gives glove-free wrist yaws as well.
        SkeletonSourceKind::CameraPose => ports.reads(CAMERA).writes(HANDS.name),
        // A recording's hand joints (Kinect v2's HandTip and Thumb) become hands too.
        SkeletonSourceKind::Replay => ports.writes(HANDS.name),
        SkeletonSourceKind::Udp | SkeletonSourceKind::Synthetic => ports,
    })
}

fn camera_ports(args: &CameraArgs) -> anyhow::Result<Ports> {
    let plan = gesticulate_publishers::cli::camera_plan(args)?;
    let ports = Ports::new().writes(CAMERA);
    Ok(match plan.source {
        // It draws the gloves at the skeleton's hands.
        CameraSourceKind::Synthetic => ports.reads(SKELETON.name),
        CameraSourceKind::Opencv => ports,
    })
}

fn hands_ports(args: &HandsArgs) -> anyhow::Result<Ports> {
    Ok(if args.calibrate {
        Ports::new()
    } else {
        // The skeleton's hand pixels say where to look in the frame.
        Ports::new()
            .reads(CAMERA)
            .reads(SKELETON.name)
            .writes(HANDS.name)
    })
}

fn retarget_ports(args: &RetargetArgs) -> anyhow::Result<Ports> {
    Ok(if args.input.is_some() {
        Ports::new()
    } else {
        // Without gloves or landmarks the wrists keep their default yaw.
        Ports::new()
            .reads(SKELETON.name)
            .reads_if_present(HANDS.name)
            .writes(POSE.name)
    })
}

fn generate_ports(args: &GenerateArgs) -> anyhow::Result<Ports> {
    Ok(if args.output.is_some() {
        Ports::new()
    } else {
        Ports::new().writes(UNITS)
    })
}

fn sink_ports(args: &SinkArgs) -> anyhow::Result<Ports> {
    let config = gesticulate_naoqi_sink::cli::sink_config(args)?;
    let robot: gesticulate_naoqi_sink::backend::RobotUrl = config.robot.parse()?;
    let mut ports = Ports::new()
        .reads(UNITS)
        // `say` asks from outside the graph, and `say --wait` and the demo read the
        // robot's utterance events.
        .writes_for_outside(SPEECH)
        .writes_for_outside(ROBOT.name);
    if config.imitate {
        ports = ports.reads(POSE.name);
    }
    if matches!(robot, gesticulate_naoqi_sink::backend::RobotUrl::Sim { .. }) {
        // The sim writes the person beside the robot when there is one (for its video).
        ports = ports.reads_if_present(SKELETON.name);
    }
    Ok(ports)
}

/// The sink; with the sim, its video drawn from the files the sim wrote once the sink
/// stops (unless `--no-video` / `sim_video = false`). A video that cannot be drawn is
/// a warning, not the sink's failure: `gesticulate video DIR` draws it again.
fn sink(args: SinkArgs) -> anyhow::Result<()> {
    use gesticulate_naoqi_sink::backend::RobotUrl;
    let config = gesticulate_naoqi_sink::cli::sink_config(&args)?;
    let url: RobotUrl = config.robot.parse()?;
    let video_of = match &url {
        RobotUrl::Sim { dir } if config.sim_video => Some(dir.clone()),
        _ => None,
    };
    let ran = gesticulate_naoqi_sink::node::run(config, &url);
    if let Some(dir) = video_of.filter(|dir| dir.join(SIM_POSE_CSV).exists()) {
        tracing::info!("drawing the sim's video from {}", dir.display());
        match crate::video::sim::draw_sim_video(&dir) {
            Ok(v) => tracing::info!(frames = v.frames, "sim video: {}", v.path.display()),
            Err(e) => tracing::warn!(
                "no sim video: {e:#}; `gesticulate video {}` draws it again",
                dir.display()
            ),
        }
    }
    ran
}

fn bridge_ports(args: &BridgeArgs) -> anyhow::Result<Ports> {
    let (plan, _) = gesticulate_bridge::cli::plan_and_config(args)?;
    // It reads what it exports (a client of the speech and units servers it exports) and
    // writes what it imports; imported speech and robot events are for `say` outside too.
    let ports = plan
        .exports
        .iter()
        .fold(Ports::new(), |p, s| p.sends_to_hosts(s.name()));
    Ok(plan.imports.iter().fold(ports, |p, &s| {
        p.brings_from_hosts(s.name(), matches!(s, Bridged::Speech | Bridged::Robot))
    }))
}

fn record_ports(args: &RecordArgs) -> anyhow::Result<Ports> {
    let services = tools::recorded_services(&args.services, args.camera)?;
    // Services named on the command line are wanted; the defaults are what is there.
    let named = !args.services.is_empty();
    Ok(services.into_iter().fold(Ports::new(), |p, s| {
        if named || (s == Service::Camera && args.camera) {
            p.reads(s.name())
        } else {
            p.reads_if_present(s.name())
        }
    }))
}

fn play_ports(args: &PlayArgs) -> anyhow::Result<Ports> {
    use gesticulate_runtime::mcap_io;
    // What it plays is what the recording holds: its summary's channels, or, in a file
    // written without one, its messages' (channels of no known service are skipped, as
    // `play` skips them).
    let channels: Vec<String> = match mcap_io::read_channels(&args.input) {
        Ok(channels) => channels.into_iter().map(|(topic, _, _)| topic).collect(),
        Err(mcap_io::McapIoError::NoSummary { .. }) => mcap_io::read_messages(&args.input)?
            .into_iter()
            .map(|m| m.channel)
            .collect(),
        Err(e) => return Err(e.into()),
    };
    Ok(channels
        .iter()
        .filter_map(|c| Service::resolve(c).ok())
        .fold(Ports::new(), |p, s| p.writes(s.name())))
}

fn stats_ports(args: &StatsArgs) -> anyhow::Result<Ports> {
    Ok(Ports::new().reads(Service::resolve(&args.service)?.name()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_role_is_listed_once_with_a_well_formed_command() {
        let r = registry();
        let names: Vec<&str> = r.roles().map(|r| r.name()).collect();
        assert_eq!(
            names,
            [
                "skeleton", "camera", "hands", "retarget", "generate", "sink", "bridge", "record",
                "play", "stats"
            ]
        );
        assert!(r.sections().contains(&"train"));
        // A role's command is its own clap command: --help works for each.
        for role in r.roles() {
            role.command().debug_assert();
        }
    }

    #[test]
    fn ports_follow_the_arguments() {
        let r = registry();
        let ports = |role: &str, args: &[&str]| {
            let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
            r.get(role).unwrap().ports(&args).unwrap()
        };
        let reads = |p: &Ports| {
            p.inputs
                .iter()
                .map(|i| i.service.clone())
                .collect::<Vec<_>>()
        };
        let writes = |p: &Ports| {
            p.outputs
                .iter()
                .map(|o| o.service.clone())
                .collect::<Vec<_>>()
        };
        let markerless = ports("skeleton", &["--source", "camera-pose"]);
        assert_eq!(reads(&markerless), [CAMERA]);
        assert_eq!(writes(&markerless), [SKELETON.name, HANDS.name]);
        assert!(reads(&ports("skeleton", &["--source", "synthetic"])).is_empty());
        assert_eq!(
            reads(&ports("camera", &["--source", "synthetic"])),
            [SKELETON.name]
        );
        assert!(reads(&ports("camera", &["--source", "opencv"])).is_empty());
        assert!(reads(&ports("sink", &["--robot", "log:x.csv"])).contains(&POSE.name.to_string()));
        assert!(
            !reads(&ports("sink", &["--robot", "log:x.csv", "--no-imitate"]))
                .contains(&POSE.name.to_string())
        );
        assert!(
            ports("retarget", &["--input", "a.csv", "--output", "b.csv"])
                .inputs
                .is_empty()
        );
        assert!(ports("generate", &["--output", "u.npy"]).outputs.is_empty());
        assert_eq!(reads(&ports("stats", &["pose"])), [POSE.name]);
        let bridge = ports(
            "bridge",
            &[
                "--export", "skeleton", "--export", "units", "--import", "pose",
            ],
        );
        assert_eq!(reads(&bridge), [SKELETON.name, UNITS]);
        assert_eq!(writes(&bridge), [POSE.name]);
        let bad = r.get("stats").unwrap().ports(&["psoe".into()]).unwrap_err();
        assert!(bad.to_string().contains("psoe"), "{bad}");
    }
}
