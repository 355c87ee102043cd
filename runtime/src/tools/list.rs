//! `list`: the graph's services and nodes.

use super::print_line;
use crate::bus::{self};

/// Arguments of `gesticulate list`.
#[derive(Debug, Clone, clap::Args)]
pub struct ListArgs {}

/// Runs `gesticulate list`: the services of this graph, and its nodes alive or dead.
pub fn list(args: ListArgs) -> anyhow::Result<()> {
    let ListArgs {} = args;
    let mut lines = vec!["services:".to_string()];
    lines.extend(bus::list_services()?.into_iter().map(|s| format!("  {s}")));
    lines.push("nodes:".to_string());
    let mut nodes = bus::list_nodes()?;
    nodes.sort_by(|a, b| (&a.name, a.pid).cmp(&(&b.name, b.pid)));
    lines.extend(nodes.into_iter().map(|n| {
        format!(
            "  {:<16} pid {:<8} {}",
            if n.name.is_empty() { "?" } else { &n.name },
            n.pid,
            if n.alive { "alive" } else { "dead" }
        )
    }));
    for line in lines {
        if !print_line(&line) {
            break;
        }
    }
    Ok(())
}
