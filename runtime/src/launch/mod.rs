//! Graphs of nodes: launch files, the roles the binary registers, the check that a graph
//! holds together, and the supervisor that runs it.
//!
//! | file | job |
//! |---|---|
//! | [`file`] | launch-file syntax, `${vars}`, restart policies |
//! | [`role`] | [`Role`], [`Ports`] and the [`Registry`] the binary hands in |
//! | [`graph`] | a launch file resolved against the registry, and its check |
//! | [`supervisor`] | child processes, restarts within a budget per window, shutdown |
//! | [`run`] | `gesticulate run`, and a graph supervised on a thread of its own |

pub mod file;
pub mod graph;
pub mod role;
pub mod run;
pub mod supervisor;

pub use file::{parse_set, LaunchError, LaunchFile, NodeSpec, RestartPolicy};
pub use graph::{Graph, GraphCheck, GraphNode, Problem};
pub use role::{Input, Need, Output, Ports, Registry, Role, RoleError, RoleSpec};
pub use run::{install_stop_handler, load_graph, run, RunArgs, RunningGraph};
pub use supervisor::{
    backoff_delay, should_restart, RestartBudget, Supervisor, SupervisorEvent, RESTARTS_ENV,
};
