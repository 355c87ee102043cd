//! The graph as a whole: its nodes and services (`gesticulate list`), the cleanup of dead
//! nodes, and the removal of what a graph leaves behind once its processes have ended.

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use super::{config_for, iceoryx_config, BusError, Ipc};

/// Removes the shared-memory resources of dead nodes of this graph (as after `kill -9`).
/// Returns how many dead nodes were cleaned.
pub fn cleanup_stale_resources(config: &Config) -> usize {
    clean_dead_nodes(config).cleaned
}

/// What [`clean_dead_nodes`] found.
struct NodeCensus {
    cleaned: usize,
    /// Nodes alive, or that this process may not inspect (another user's).
    others: usize,
}

fn clean_dead_nodes(config: &Config) -> NodeCensus {
    let mut census = NodeCensus {
        cleaned: 0,
        others: 0,
    };
    let _ = Node::<Ipc>::list(config, |state| {
        match state {
            NodeState::Dead(view) => {
                if view.try_remove_stale_resources().is_ok() {
                    census.cleaned += 1;
                }
            }
            // Half made or half removed (its process was killed between two of iceoryx2's
            // files): no process owns it, and iceoryx2 cannot clean it
            // ([`remove_orphan_node_files`] does, once the graph has ended).
            NodeState::Undefined(_) => {}
            _ => census.others += 1,
        }
        CallbackProgression::Continue
    });
    census
}

/// Removes what iceoryx2 keeps of a graph once its processes have ended: dead nodes'
/// resources and the graph's node counter (see [`remove_global_mgmt_segment`]). Without
/// this every demo, bench or test run on a prefix of its own leaves files behind. Dead
/// nodes are always cleaned; the counter goes only when no node of the graph is alive.
/// Returns whether the graph left nothing behind.
pub fn remove_graph_leftovers(config: &Config) -> bool {
    if clean_dead_nodes(config).others > 0 {
        return false;
    }
    let orphans = remove_orphan_node_files(config);
    remove_global_mgmt_segment(config).is_ok() && orphans.is_ok()
}

/// Removes the node files of the graph of `config` from iceoryx2's node directory
/// (`/tmp/iceoryx2/nodes`): what a node killed while it was being created or removed
/// leaves there (its details before its monitor exists, a monitor without its owner),
/// which iceoryx2's listing cannot see as dead and so never cleans. Call it only once no
/// node of the graph is alive ([`remove_graph_leftovers`]): then every such file is an
/// orphan. Returns how many files went.
fn remove_orphan_node_files(config: &Config) -> std::io::Result<usize> {
    let prefix = config.global.prefix.to_string();
    let dir = std::path::PathBuf::from(config.global.node_dir().to_string());
    let mut removed = 0;
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let entry = entry?;
        let path = entry.path();
        if entry.file_type()?.is_dir() {
            // A node's own folder, named by its id: its files carry the graph's prefix.
            let mut left = 0;
            for file in std::fs::read_dir(&path)? {
                let file = file?;
                if is_node_file(&file.file_name().to_string_lossy(), &prefix) {
                    std::fs::remove_file(file.path())?;
                    removed += 1;
                } else {
                    left += 1;
                }
            }
            if left == 0 {
                let _ = std::fs::remove_dir(&path);
            }
        } else if is_node_file(&entry.file_name().to_string_lossy(), &prefix) {
            std::fs::remove_file(&path)?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Whether `file` is one of iceoryx2's node files of the graph of `prefix`:
/// `<prefix>node.details`, or `<prefix><id or hash>.<kind>` with a node id (decimal) or a
/// service hash (hex) of at least 20 digits. The long id keeps the files of another graph
/// whose prefix merely starts with `prefix` (`gstc_` and `gstc_abc_`) from matching.
fn is_node_file(file: &str, prefix: &str) -> bool {
    let Some(rest) = file.strip_prefix(prefix) else {
        return false;
    };
    if rest == "node.details" {
        return true;
    }
    let Some((id, kind)) = rest.split_once('.') else {
        return false;
    };
    id.len() >= 20 && id.bytes().all(|b| b.is_ascii_hexdigit()) && !kind.is_empty()
}

/// Where Linux keeps POSIX shared memory, and so iceoryx2's `ipc` segments.
const SHM_DIR: &str = "/dev/shm";

/// Removes the graph's global management segment: a 16-byte node counter that iceoryx2
/// 0.10 creates in shared memory with the graph's first node and never removes itself
/// (see [`is_global_mgmt_segment`] for its name). Returns whether there was one.
///
/// Call it only once no node of the prefix is alive ([`remove_graph_leftovers`] checks).
/// Then it is safe: no process maps the counter, except for a moment a node being created
/// meanwhile, which keeps its mapping (an unlinked file lives on while mapped) or makes a
/// new counter; either way node ids stay unique, as they also carry the pid and the time.
///
/// iceoryx2 0.10 removes this segment only in its test helpers (`remove_global_mgmt_segment`
/// of its `testing` module: "no other process may use the domain"); its documented API
/// has no removal. The segment came with the robust node
/// index set (iceoryx2 #1578, #1615; its creation race is #1650). This waits on a public
/// removal in iceoryx2 (none is asked for upstream yet); until then the file is found
/// by the config's documented prefix and `global.node.global_mgmt_suffix`.
fn remove_global_mgmt_segment(config: &Config) -> std::io::Result<bool> {
    let prefix = config.global.prefix.to_string();
    let suffix = config.global.node.global_mgmt_suffix.to_string();
    let mut removed = false;
    for entry in std::fs::read_dir(SHM_DIR)? {
        let entry = entry?;
        if is_global_mgmt_segment(&entry.file_name().to_string_lossy(), &prefix, &suffix) {
            std::fs::remove_file(entry.path())?;
            removed = true;
        }
    }
    Ok(removed)
}

/// Whether `file` is the global management segment of the graph of `prefix`:
/// `<prefix><40 hex digits>_node.<major>_<minor>_<patch><suffix>`. The fixed-length hash
/// keeps a longer prefix that starts with `prefix` (another graph's) from matching.
fn is_global_mgmt_segment(file: &str, prefix: &str, suffix: &str) -> bool {
    let Some(middle) = file
        .strip_prefix(prefix)
        .and_then(|rest| rest.strip_suffix(suffix))
    else {
        return false;
    };
    let Some((hash, version)) = middle.split_once("_node.") else {
        return false;
    };
    let is_number = |part: &str| !part.is_empty() && part.bytes().all(|b| b.is_ascii_digit());
    hash.len() == 40
        && hash.bytes().all(|b| b.is_ascii_hexdigit())
        && version.split('_').count() == 3
        && version.split('_').all(is_number)
}

/// The files of the graph of `prefix` in shared memory and in iceoryx2's folder (its
/// root path, `/tmp/iceoryx2`): none once the graph's last process has cleaned up. For
/// the soak's report and the tests that check a graph left nothing behind.
pub fn graph_files(prefix: &str) -> Result<Vec<std::path::PathBuf>, BusError> {
    fn walk(dir: &std::path::Path, prefix: &str, found: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, prefix, found);
            } else if entry.file_name().to_string_lossy().starts_with(prefix) {
                found.push(path);
            }
        }
    }
    let config = config_for(prefix)?;
    let mut found = Vec::new();
    walk(std::path::Path::new(SHM_DIR), prefix, &mut found);
    walk(
        std::path::Path::new(&config.global.root_path().to_string()),
        prefix,
        &mut found,
    );
    Ok(found)
}

/// [`remove_graph_leftovers`] for a graph's prefix.
pub fn remove_prefix_leftovers(prefix: &str) -> Result<bool, BusError> {
    Ok(remove_graph_leftovers(&config_for(prefix)?))
}

/// Removes the leftovers of the graph of a prefix when dropped, for a process that made a
/// graph of its own (a test, a bench hop). Declare it before the graph's ports and child
/// processes, so that it drops after them.
pub struct LeftoversGuard(pub String);

impl Drop for LeftoversGuard {
    fn drop(&mut self) {
        let _ = remove_prefix_leftovers(&self.0);
    }
}

/// A node alive or dead, as `gesticulate list` shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeEntry {
    pub name: String,
    pub pid: u32,
    pub alive: bool,
}

/// The nodes of this graph.
pub fn list_nodes() -> Result<Vec<NodeEntry>, BusError> {
    let config = iceoryx_config()?;
    let mut out = Vec::new();
    let _ = Node::<Ipc>::list(&config, |state| {
        let (alive, details) = match &state {
            NodeState::Alive(v) => (true, v.details()),
            NodeState::Dead(v) => (false, v.details()),
            _ => return CallbackProgression::Continue,
        };
        out.push(NodeEntry {
            name: details
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default(),
            pid: details
                .as_ref()
                .map(|d| d.process_id().value() as u32)
                .unwrap_or(0),
            alive,
        });
        CallbackProgression::Continue
    });
    Ok(out)
}

/// The names of the services that exist in this graph.
pub fn list_services() -> Result<Vec<String>, BusError> {
    let config = iceoryx_config()?;
    let mut out = Vec::new();
    let _ = Ipc::list(&config, |details| {
        out.push(format!(
            "{} ({})",
            details.static_details.name(),
            pattern_name(details.static_details.messaging_pattern())
        ));
        CallbackProgression::Continue
    });
    out.sort();
    out.dedup();
    Ok(out)
}

fn pattern_name(
    p: &iceoryx2::service::static_config::messaging_pattern::MessagingPattern,
) -> &'static str {
    use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as P;
    match p {
        P::PublishSubscribe(_) => "pub/sub",
        P::Event(_) => "event",
        P::RequestResponse(_) => "request/response",
        _ => "other",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HASH: &str = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";

    #[test]
    fn node_files_of_a_prefix_are_recognised_by_their_names() {
        let p = "gtbig1_";
        for file in [
            "gtbig1_node.details",
            "gtbig1_1109194563616681491293783721418.node_monitor",
            "gtbig1_13944156900059116018168710038988.node_monitor_owner_lock",
            "gtbig1_1822247764358055892891874629027.port_tag",
            "gtbig1_063c471bcb6dddeda12a56e154d3c19b51474950.service_tag",
        ] {
            assert!(is_node_file(file, p), "{file}");
        }
        for file in [
            "gtbig1_abc_node.details",
            "gtbig1_abc_1109194563616681491293783721418.node_monitor",
            "other_node.details",
            "gtbig1_123.port_tag",
            "gtbig1_1109194563616681491293783721418",
        ] {
            assert!(!is_node_file(file, p), "{file}");
        }
    }

    #[test]
    fn the_global_segment_of_a_prefix_is_recognised_by_its_name() {
        let file = format!("gstc_{HASH}_node.0_10_0.global_mgmt");
        assert!(is_global_mgmt_segment(&file, "gstc_", ".global_mgmt"));
        let later = format!("gstc_{HASH}_node.0_11_2.global_mgmt");
        assert!(is_global_mgmt_segment(&later, "gstc_", ".global_mgmt"));
    }

    #[test]
    fn another_graphs_segment_or_another_file_is_not() {
        // A longer prefix that starts with this one: another graph.
        let other = format!("gstc_x_{HASH}_node.0_10_0.global_mgmt");
        assert!(!is_global_mgmt_segment(&other, "gstc_", ".global_mgmt"));
        for file in [
            format!("gstc_{HASH}_node.0_10_0.details"),
            format!("gstc_{HASH}_node.0_10.global_mgmt"),
            format!("gstc_{}_node.0_10_0.global_mgmt", &HASH[1..]),
            "gstc_node.0_10_0.global_mgmt".to_string(),
            format!("iox2_{HASH}_node.0_10_0.global_mgmt"),
        ] {
            assert!(
                !is_global_mgmt_segment(&file, "gstc_", ".global_mgmt"),
                "{file}"
            );
        }
    }

    fn shm_files(prefix: &str) -> Vec<String> {
        std::fs::read_dir(SHM_DIR)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|name| name.starts_with(prefix))
            .collect()
    }

    #[test]
    fn a_graph_whose_nodes_ended_leaves_nothing_in_shared_memory() {
        let prefix = format!("gtadm{}_", std::process::id());
        let bus = super::super::Bus::on_graph(&prefix, "admin_test").unwrap();
        assert!(!shm_files(&prefix).is_empty(), "a node makes the counter");
        // A node alive: the counter stays.
        assert!(!remove_prefix_leftovers(&prefix).unwrap());
        assert!(!shm_files(&prefix).is_empty());
        drop(bus);
        assert!(remove_prefix_leftovers(&prefix).unwrap());
        assert_eq!(shm_files(&prefix), Vec::<String>::new());
    }
}
