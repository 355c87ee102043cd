//! Launch files: TOML, a list of nodes, each with its role, arguments, optional inline
//! config and restart policy; `${NAME}` replaced from `[vars]` or `--set`.
//!
//! ```toml
//! [vars]                      # defaults for ${...}; `--set robot=tcp://…` overrides
//! robot = "sim"
//!
//! [[node]]
//! name = "retarget"           # unique in the file; prefixes its log lines
//! role = "retarget"           # a role of the binary's registry
//! args = ["--method", "geometric"]
//! restart = "on-failure"      # never | on-failure | always
//! max_restarts = 5            # within restart_window_s (default 60 s)
//! [node.config]               # optional: the role's config section, inline
//! ```
//!
//! Parsing knows no role: whether a role exists, and what its node reads and writes, is
//! the registry's business ([`super::Graph`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// What was wrong with a launch file, a `--set`, or the graph it describes.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("cannot read launch file {path}: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: node `{node}` has unknown role `{role}` (roles: {roles})")]
    UnknownRole {
        path: PathBuf,
        node: String,
        role: String,
        roles: String,
    },
    #[error("{path}: node `{node}` has a [node.config] table, but role `{role}` reads no config")]
    NoConfigSection {
        path: PathBuf,
        node: String,
        role: String,
    },
    #[error("{path}: two nodes are named `{node}`")]
    DuplicateNode { path: PathBuf, node: String },
    #[error("{path}: no nodes (add a [[node]] table)")]
    NoNodes { path: PathBuf },
    #[error("{path}: node `{node}` uses ${{{var}}}, which neither [vars] nor --set gives")]
    UnsetVariable {
        path: PathBuf,
        node: String,
        var: String,
    },
    #[error("{path}: node `{node}`: {message}")]
    BadLimit {
        path: PathBuf,
        node: String,
        message: String,
    },
    #[error("--set `{0}` is not of the form NAME=VALUE")]
    BadSet(String),
    #[error("{path}: the graph does not hold together: {problems}")]
    Check { path: PathBuf, problems: String },
    #[error("cannot start node `{node}`: {cause}")]
    Spawn { node: String, cause: std::io::Error },
    #[error("cannot write the config of node `{node}` to {path}: {cause}")]
    WriteConfig {
        node: String,
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// When a node that exited is started again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    /// Restart when it exits with an error or is killed by a signal.
    #[default]
    OnFailure,
    /// Restart whenever it exits.
    Always,
}

fn default_max_restarts() -> u32 {
    5
}
fn default_restart_window_s() -> f64 {
    60.0
}
fn default_backoff_ms() -> u64 {
    100
}
fn default_max_backoff_ms() -> u64 {
    5_000
}

/// One `[[node]]` of a launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    pub name: String,
    pub role: String,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Most restarts within `restart_window_s`: a node that ran healthy for a whole
    /// window has its budget back, so a long run is not cut short by restarts far apart.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    #[serde(default = "default_restart_window_s")]
    pub restart_window_s: f64,
    /// First restart delay; it doubles with each restart up to `max_backoff_ms`.
    #[serde(default = "default_backoff_ms")]
    pub backoff_ms: u64,
    #[serde(default = "default_max_backoff_ms")]
    pub max_backoff_ms: u64,
    /// Extra environment variables of the node.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// The role's config section, inline (handed to the node as `--config`).
    #[serde(default)]
    pub config: Option<toml::Table>,
}

/// A parsed launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    #[serde(default)]
    pub vars: BTreeMap<String, String>,
    #[serde(default)]
    pub node: Vec<NodeSpec>,
    /// Where it was read from (for messages).
    #[serde(skip)]
    pub path: PathBuf,
}

impl LaunchFile {
    /// Reads and checks a launch file, replacing `${NAME}` with `sets` (over `[vars]`).
    pub fn load(path: &Path, sets: &[(String, String)]) -> Result<Self, LaunchError> {
        let text = std::fs::read_to_string(path).map_err(|cause| LaunchError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse(&text, path, sets)
    }

    /// [`LaunchFile::load`] over text (`path` only for messages).
    pub fn parse(text: &str, path: &Path, sets: &[(String, String)]) -> Result<Self, LaunchError> {
        let mut file: LaunchFile = toml::from_str(text).map_err(|e| LaunchError::Parse {
            path: path.to_path_buf(),
            message: crate::config::one_line(&e.to_string()),
        })?;
        file.path = path.to_path_buf();
        if file.node.is_empty() {
            return Err(LaunchError::NoNodes {
                path: path.to_path_buf(),
            });
        }
        for (k, v) in sets {
            file.vars.insert(k.clone(), v.clone());
        }
        let mut seen = std::collections::BTreeSet::new();
        for node in &mut file.node {
            if !seen.insert(node.name.clone()) {
                return Err(LaunchError::DuplicateNode {
                    path: path.to_path_buf(),
                    node: node.name.clone(),
                });
            }
            if !(node.restart_window_s.is_finite() && node.restart_window_s > 0.0) {
                return Err(LaunchError::BadLimit {
                    path: path.to_path_buf(),
                    node: node.name.clone(),
                    message: format!(
                        "restart_window_s must be a positive number of seconds, not {}",
                        node.restart_window_s
                    ),
                });
            }
            let substitute = |s: &str| {
                substitute(s, &file.vars).map_err(|var| LaunchError::UnsetVariable {
                    path: path.to_path_buf(),
                    node: node.name.clone(),
                    var,
                })
            };
            for arg in &mut node.args {
                *arg = substitute(arg)?;
            }
            for value in node.env.values_mut() {
                *value = substitute(value)?;
            }
            if let Some(config) = &mut node.config {
                substitute_table(config, &substitute)?;
            }
        }
        Ok(file)
    }
}

/// Replaces every `${NAME}` in `s`; the error is the first unset name.
fn substitute(s: &str, vars: &BTreeMap<String, String>) -> Result<String, String> {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let Some(end) = after.find('}') else {
            out.push_str(&rest[start..]);
            return Ok(out);
        };
        let name = &after[..end];
        out.push_str(vars.get(name).ok_or_else(|| name.to_string())?);
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

fn substitute_table(
    table: &mut toml::Table,
    f: &dyn Fn(&str) -> Result<String, LaunchError>,
) -> Result<(), LaunchError> {
    for (_, value) in table.iter_mut() {
        substitute_value(value, f)?;
    }
    Ok(())
}

fn substitute_value(
    value: &mut toml::Value,
    f: &dyn Fn(&str) -> Result<String, LaunchError>,
) -> Result<(), LaunchError> {
    match value {
        toml::Value::String(s) => *s = f(s)?,
        toml::Value::Array(a) => {
            for v in a {
                substitute_value(v, f)?;
            }
        }
        toml::Value::Table(t) => substitute_table(t, f)?,
        _ => {}
    }
    Ok(())
}

/// Parses `NAME=VALUE`.
pub fn parse_set(s: &str) -> Result<(String, String), LaunchError> {
    match s.split_once('=') {
        Some((k, v)) if !k.is_empty() => Ok((k.to_string(), v.to_string())),
        _ => Err(LaunchError::BadSet(s.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, sets: &[(String, String)]) -> Result<LaunchFile, LaunchError> {
        LaunchFile::parse(text, Path::new("graph.toml"), sets)
    }

    #[test]
    fn parses_nodes_and_substitutes_vars() {
        let f = parse(
            r#"
[vars]
robot = "sim"
[[node]]
name = "sink"
role = "sink"
args = ["--robot", "${robot}"]
restart = "always"
max_restarts = 2
restart_window_s = 30
[node.config]
robot = "${robot}"
"#,
            &[("robot".into(), "tcp://10.0.0.5:9559".into())],
        )
        .unwrap();
        let n = &f.node[0];
        assert_eq!(n.args, ["--robot", "tcp://10.0.0.5:9559"]);
        assert_eq!(n.restart, RestartPolicy::Always);
        assert_eq!(n.max_restarts, 2);
        assert_eq!(n.restart_window_s, 30.0);
        assert_eq!(
            n.config.as_ref().unwrap()["robot"].as_str(),
            Some("tcp://10.0.0.5:9559")
        );
        assert_eq!(f.path, Path::new("graph.toml"));
    }

    #[test]
    fn errors_name_what_is_wrong() {
        let unknown_key = parse(
            "[[node]]\nname = \"a\"\nrole = \"sink\"\nrestrat = \"never\"\n",
            &[],
        )
        .unwrap_err();
        let msg = unknown_key.to_string();
        assert!(
            msg.contains("restrat") && msg.contains("graph.toml") && !msg.contains('\n'),
            "{msg}"
        );
        let unset = parse(
            "[[node]]\nname = \"a\"\nrole = \"sink\"\nargs = [\"${robot}\"]\n",
            &[],
        )
        .unwrap_err();
        assert!(unset.to_string().contains("robot"), "{unset}");
        let dup = parse(
            "[[node]]\nname = \"a\"\nrole = \"sink\"\n[[node]]\nname = \"a\"\nrole = \"hands\"\n",
            &[],
        )
        .unwrap_err();
        assert!(dup.to_string().contains("`a`"), "{dup}");
        let window = parse(
            "[[node]]\nname = \"a\"\nrole = \"sink\"\nrestart_window_s = 0\n",
            &[],
        )
        .unwrap_err();
        assert!(window.to_string().contains("restart_window_s"), "{window}");
        assert!(matches!(parse("", &[]), Err(LaunchError::NoNodes { .. })));
        assert!(parse_set("robot").is_err());
        assert_eq!(parse_set("a=b=c").unwrap(), ("a".into(), "b=c".into()));
    }
}
