//! `--robot URL`: which backend drives the robot.
//!
//! | URL | backend |
//! |---|---|
//! | `sim` | simulated Pepper writing into `./gesticulate-sim/` |
//! | `sim:DIR` | simulated Pepper writing into `DIR` |
//! | `log:FILE.csv` | the commands as a pose CSV |
//! | `tcp://HOST:PORT` | NAOqi 2.5 over qi ([`crate::naoqi`]) |
//! | `tcps://[USER@]HOST:PORT` | NAOqi 2.9 over qi with TLS and login |

use std::path::PathBuf;

use crate::naoqi::{NaoqiOptions, NaoqiRobot, RobotAccess};
use crate::persist::StateFile;
use crate::robot::{Robot, RobotError};
use crate::sim::{HumanFeed, LogRobot, SimOutputs, SimRobot};

/// Where the bare `sim` URL writes.
pub const DEFAULT_SIM_DIR: &str = "gesticulate-sim";

/// A parsed `--robot` URL.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RobotUrl {
    Sim {
        dir: PathBuf,
    },
    Log {
        file: PathBuf,
    },
    /// `tcp://` or `tcps://`, checked in full by the qi client.
    Naoqi {
        url: String,
    },
}

/// Why a `--robot` URL was not understood.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("robot URL `{url}`: {why} (expected sim, sim:DIR, log:FILE.csv, tcp://HOST:PORT or tcps://HOST:PORT)")]
pub struct BadRobotUrl {
    pub url: String,
    pub why: &'static str,
}

impl std::str::FromStr for RobotUrl {
    type Err = BadRobotUrl;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |why| BadRobotUrl {
            url: s.to_string(),
            why,
        };
        if s == "sim" {
            return Ok(RobotUrl::Sim {
                dir: PathBuf::from(DEFAULT_SIM_DIR),
            });
        }
        if let Some(dir) = s.strip_prefix("sim:") {
            if dir.is_empty() {
                return Err(bad("sim: needs a directory"));
            }
            return Ok(RobotUrl::Sim {
                dir: PathBuf::from(dir),
            });
        }
        if let Some(file) = s.strip_prefix("log:") {
            if file.is_empty() || file.ends_with('/') {
                return Err(bad("log: needs a file"));
            }
            return Ok(RobotUrl::Log {
                file: PathBuf::from(file),
            });
        }
        for scheme in ["tcp://", "tcps://"] {
            if let Some(rest) = s.strip_prefix(scheme) {
                let host_port = rest.rsplit('@').next().unwrap_or(rest);
                let Some((host, port)) = host_port.rsplit_once(':') else {
                    return Err(bad("needs HOST:PORT"));
                };
                if host.is_empty() {
                    return Err(bad("needs a host"));
                }
                if port.parse::<u16>().is_err() {
                    return Err(bad("the port is not a number in 1..65535"));
                }
                return Ok(RobotUrl::Naoqi { url: s.to_string() });
            }
        }
        Err(bad("unknown kind of robot"))
    }
}

/// A backend ready to use, and what the sink can feed it or tell about it.
pub struct OpenedRobot {
    pub robot: Box<dyn Robot>,
    /// Where the sim takes the person imitated from, to write them beside the robot.
    pub human_feed: Option<HumanFeed>,
    /// The sim's output files.
    pub sim_outputs: Option<SimOutputs>,
    /// The log backend's file.
    pub log_file: Option<PathBuf>,
}

/// Opens the backend of `url`. `dry_run` only matters to NAOqi (sim and log never move
/// a robot); `access` (the password, the robot's certificate) is for `tcps`; `state` is where NAOqi's original settings
/// are kept across the sink's restarts ([`crate::persist`]).
pub fn open_robot(
    url: &RobotUrl,
    dry_run: bool,
    access: &RobotAccess,
    state: Option<StateFile>,
) -> Result<OpenedRobot, RobotError> {
    match url {
        RobotUrl::Sim { dir } => {
            let sim = SimRobot::create(dir)?;
            Ok(OpenedRobot {
                human_feed: Some(sim.human_feed()),
                sim_outputs: Some(sim.outputs().clone()),
                log_file: None,
                robot: Box::new(sim),
            })
        }
        RobotUrl::Log { file } => {
            let log = LogRobot::create(file)?;
            Ok(OpenedRobot {
                human_feed: None,
                sim_outputs: None,
                log_file: Some(log.path().to_path_buf()),
                robot: Box::new(log),
            })
        }
        RobotUrl::Naoqi { url } => {
            let options = NaoqiOptions::new(url, access, dry_run)?;
            let mut robot = NaoqiRobot::connect(options)?;
            if let Some(state) = state {
                robot = robot.keeping_originals_in(state);
            }
            Ok(OpenedRobot {
                human_feed: None,
                sim_outputs: None,
                log_file: None,
                robot: Box::new(robot),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> Result<RobotUrl, BadRobotUrl> {
        s.parse()
    }

    #[test]
    fn urls_parse() {
        assert_eq!(
            p("sim").unwrap(),
            RobotUrl::Sim {
                dir: DEFAULT_SIM_DIR.into()
            }
        );
        assert_eq!(
            p("sim:/tmp/x").unwrap(),
            RobotUrl::Sim {
                dir: "/tmp/x".into()
            }
        );
        assert_eq!(
            p("log:a.csv").unwrap(),
            RobotUrl::Log {
                file: "a.csv".into()
            }
        );
        for u in [
            "tcp://10.0.0.2:9559",
            "tcps://nao@pepper.local:9503",
            "tcp://[::1]:9559",
        ] {
            assert_eq!(p(u).unwrap(), RobotUrl::Naoqi { url: u.into() });
        }
    }

    #[test]
    fn bad_urls_say_why() {
        for (u, why) in [
            ("sim:", "directory"),
            ("log:", "file"),
            ("tcp://pepper", "HOST:PORT"),
            ("tcp://:9559", "host"),
            ("tcps://pepper:95o3", "port"),
            ("udp://pepper:1", "unknown"),
        ] {
            let e = p(u).unwrap_err().to_string();
            assert!(e.contains(why) && e.contains(u), "{e}");
        }
    }

    #[test]
    fn sim_and_log_open_and_say_where_they_write() {
        let dir = tempfile::tempdir().unwrap();
        let sim = open_robot(
            &RobotUrl::Sim {
                dir: dir.path().join("s"),
            },
            false,
            &RobotAccess::default(),
            None,
        )
        .unwrap();
        assert!(sim.human_feed.is_some());
        assert!(sim.sim_outputs.unwrap().pose_csv.starts_with(dir.path()));
        let log = open_robot(
            &RobotUrl::Log {
                file: dir.path().join("l/cmd.csv"),
            },
            false,
            &RobotAccess::default(),
            None,
        )
        .unwrap();
        assert!(log.robot.name().starts_with("log"));
        // Nothing listens on this port: an error naming the robot, not a panic.
        let e = open_robot(
            &RobotUrl::Naoqi {
                url: "tcp://127.0.0.1:1".into(),
            },
            false,
            &RobotAccess::default(),
            None,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("127.0.0.1"), "{e}");
    }
}
