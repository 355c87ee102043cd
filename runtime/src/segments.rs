//! A recording that outlives its recorder: when the supervisor restarts a recorder, the new
//! process does not start the file over but continues the run's recording in a segment of
//! its own, `run.mcap`, then `run.1.mcap`, `run.2.mcap`, … Readers take a recording's
//! segments in order as one recording ([`crate::mcap_io::read_messages`]), so `play`,
//! `dataset` and the replay source see the whole run. A recorder started afresh (not a
//! restart) replaces the whole earlier recording of that name, numbered segments included,
//! so an old run's segments never join a new one.
//!
//! Each segment is an ordinary MCAP file (Foxglove and the `mcap` CLI open each); a
//! segment whose recorder was killed ends early, without its summary, and is read up to
//! its last complete chunk.

use std::path::{Path, PathBuf};

/// The path of segment `k` of the recording whose first segment is `first` (`k = 0` is
/// `first` itself): `run.mcap` -> `run.3.mcap`.
pub fn segment_path(first: &Path, k: u32) -> PathBuf {
    if k == 0 {
        return first.to_path_buf();
    }
    let (stem, ext) = split(first);
    first.with_file_name(match ext {
        Some(ext) => format!("{stem}.{k}.{ext}"),
        None => format!("{stem}.{k}"),
    })
}

/// The file name's stem and extension, as text.
fn split(first: &Path) -> (String, Option<String>) {
    let stem = first
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = first.extension().map(|e| e.to_string_lossy().into_owned());
    (stem, ext)
}

/// The segment number of `name` if it is a numbered segment of `first`.
fn segment_number(first: &Path, name: &str) -> Option<u32> {
    let (stem, ext) = split(first);
    let rest = name.strip_prefix(&stem)?.strip_prefix('.')?;
    let number = match &ext {
        Some(ext) => rest.strip_suffix(ext.as_str())?.strip_suffix('.')?,
        None => rest,
    };
    // Digits only, no sign or leading zero: `run.01.mcap` is somebody else's file.
    if number.is_empty() || number.starts_with('0') || !number.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    number.parse().ok().filter(|k| *k > 0)
}

/// The numbered segments of `first` that exist, in order (without `first`).
fn numbered(first: &Path) -> std::io::Result<Vec<(u32, PathBuf)>> {
    let dir = match first.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut out = Vec::new();
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let entry = entry?;
        if let Some(k) = entry
            .file_name()
            .to_str()
            .and_then(|name| segment_number(first, name))
        {
            out.push((k, segment_path(first, k)));
        }
    }
    out.sort();
    Ok(out)
}

/// Every segment of the recording that exists, first segment first.
pub fn segments(first: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if first.exists() {
        out.push(first.to_path_buf());
    }
    out.extend(numbered(first)?.into_iter().map(|(_, p)| p));
    Ok(out)
}

/// Where a recorder writes: `first` on a fresh start (after removing the numbered
/// segments of an earlier recording of that name), or after a restart the segment after
/// the last one there.
pub fn segment_to_write(first: &Path, restarted: bool) -> std::io::Result<PathBuf> {
    let existing = numbered(first)?;
    if !restarted {
        for (_, path) in existing {
            std::fs::remove_file(path)?;
        }
        return Ok(first.to_path_buf());
    }
    if !first.exists() && existing.is_empty() {
        return Ok(first.to_path_buf());
    }
    let last = existing.last().map(|(k, _)| *k).unwrap_or(0);
    Ok(segment_path(first, last + 1))
}

/// MCAP's magic number, at both ends of a file.
const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Record opcodes of the file's end (MCAP specification).
const OP_FOOTER: u8 = 0x02;
const OP_DATA_END: u8 = 0x0F;

/// Where the last complete top-level record of an MCAP file ends: a file whose writer
/// was killed stops inside a record, or after its last chunk without an end.
fn complete_records_end(bytes: &[u8]) -> Option<usize> {
    if bytes.len() < MCAP_MAGIC.len() || &bytes[..MCAP_MAGIC.len()] != MCAP_MAGIC {
        return None;
    }
    let mut at = MCAP_MAGIC.len();
    while let Some(header) = bytes.get(at..at + 9) {
        let len = u64::from_le_bytes(header[1..9].try_into().ok()?);
        // The mcap writer leaves an unfinished chunk's length at u64::MAX until it ends.
        match (at as u64 + 9).checked_add(len) {
            Some(end)
                if end <= bytes.len() as u64
                    && header[0] != OP_DATA_END
                    && header[0] != OP_FOOTER =>
            {
                at = end as usize
            }
            _ => break,
        }
    }
    Some(at)
}

/// The end of an MCAP file with no summary: a data-end record (its CRC 0, "not
/// computed"), a footer pointing at no summary, and the magic number.
fn mcap_end() -> Vec<u8> {
    let mut end = Vec::with_capacity(9 + 4 + 9 + 20 + 8);
    end.push(OP_DATA_END);
    end.extend_from_slice(&4u64.to_le_bytes());
    end.extend_from_slice(&0u32.to_le_bytes());
    end.push(OP_FOOTER);
    end.extend_from_slice(&20u64.to_le_bytes());
    end.extend_from_slice(&[0; 20]);
    end.extend_from_slice(MCAP_MAGIC);
    end
}

/// Closes a segment that its recorder could not close (it was killed): cuts it after its
/// last complete record and gives it the end of an MCAP file, so that every segment of a
/// recording stays a file any MCAP reader opens (without a summary: readers scan it).
/// Returns the bytes cut, or `None` when the segment was closed already.
pub fn close_killed_segment(path: &Path) -> Result<Option<u64>, crate::mcap_io::McapIoError> {
    use crate::mcap_io::McapIoError;
    let bytes = std::fs::read(path).map_err(|cause| McapIoError::Open {
        path: path.to_path_buf(),
        cause,
    })?;
    if crate::mcap_io::check_framing(&bytes).is_ok() {
        return Ok(None);
    }
    let Some(keep) = complete_records_end(&bytes) else {
        // Not even an MCAP start: nothing of it can be kept as a recording.
        return Err(McapIoError::Framing {
            path: path.to_path_buf(),
            error: crate::mcap_io::check_framing(&bytes).unwrap_err(),
        });
    };
    let mut closed = bytes[..keep].to_vec();
    closed.extend_from_slice(&mcap_end());
    crate::mcap_io::check_framing(&closed).map_err(|error| McapIoError::Framing {
        path: path.to_path_buf(),
        error,
    })?;
    // Written beside it and renamed over it: a crash here leaves the old bytes, not half.
    let tmp = path.with_extension("closing");
    std::fs::write(&tmp, &closed)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|cause| McapIoError::Create {
            path: path.to_path_buf(),
            cause,
        })?;
    Ok(Some((bytes.len() - keep) as u64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_are_numbered_before_the_extension() {
        let first = Path::new("/rec/run.mcap");
        assert_eq!(segment_path(first, 0), first);
        assert_eq!(segment_path(first, 3), Path::new("/rec/run.3.mcap"));
        assert_eq!(segment_path(Path::new("talk"), 2), Path::new("talk.2"));
        assert_eq!(segment_number(first, "run.12.mcap"), Some(12));
        for other in [
            "run.mcap",
            "run.0.mcap",
            "run.01.mcap",
            "run.x.mcap",
            "run.-1.mcap",
            "runs.1.mcap",
            "run.1.csv",
        ] {
            assert_eq!(segment_number(first, other), None, "{other}");
        }
    }

    #[test]
    fn a_restart_continues_and_a_fresh_start_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let first = dir.path().join("run.mcap");
        // Nothing there yet: even a restarted recorder writes the first segment.
        assert_eq!(segment_to_write(&first, true).unwrap(), first);
        std::fs::write(&first, b"0").unwrap();
        let second = segment_to_write(&first, true).unwrap();
        assert_eq!(second, dir.path().join("run.1.mcap"));
        std::fs::write(&second, b"1").unwrap();
        let third = segment_to_write(&first, true).unwrap();
        assert_eq!(third, dir.path().join("run.2.mcap"));
        std::fs::write(&third, b"2").unwrap();
        std::fs::write(dir.path().join("run.10.mcap"), b"10").unwrap();
        std::fs::write(dir.path().join("other.1.mcap"), b"x").unwrap();
        let all = segments(&first).unwrap();
        let names: Vec<String> = all
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            ["run.mcap", "run.1.mcap", "run.2.mcap", "run.10.mcap"]
        );
        // A fresh recording of the same name drops the old run's numbered segments only.
        assert_eq!(segment_to_write(&first, false).unwrap(), first);
        assert_eq!(segments(&first).unwrap(), vec![first.clone()]);
        assert!(dir.path().join("other.1.mcap").exists());
    }

    #[test]
    fn a_killed_segment_is_closed_and_read_up_to_its_last_chunk() {
        use crate::mcap_io::{check_framing, read_file_messages, read_messages, McapWriter};
        let dir = tempfile::tempdir().unwrap();
        let first = dir.path().join("run.mcap");
        let write = |path: &Path, from: u64, n: u64, finish: bool| {
            let mut w = McapWriter::create(path).unwrap();
            for seq in from..from + n {
                let mut pose = crate::msg::Pose::default();
                pose.header.seq = seq;
                w.write_message("gesticulate/pose", &pose, seq + 1).unwrap();
                if seq == from + n / 2 {
                    // What a killed recorder flushed last: the rest is lost with it.
                    w.flush().unwrap();
                }
            }
            if finish {
                w.finish().unwrap();
            } else {
                // Killed: the writer never finishes; what it buffered is gone.
                std::mem::forget(w);
            }
        };
        write(&first, 0, 10, false);
        let bytes = std::fs::read(&first).unwrap();
        assert!(check_framing(&bytes).is_err(), "a killed file has no end");
        let cut = close_killed_segment(&first).unwrap();
        assert!(cut.is_some());
        assert_eq!(close_killed_segment(&first).unwrap(), None, "closed once");
        let kept = read_file_messages(&first).unwrap();
        assert_eq!(kept.len(), 6, "the messages up to the flush");
        // The next segment, written whole, reads on after it as one recording.
        write(&segment_path(&first, 1), 100, 5, true);
        let all = read_messages(&first).unwrap();
        assert_eq!(all.len(), 11);
        assert_eq!(all[6].json["header"]["seq"], 100);
        // Garbage is not made into a recording.
        let junk = dir.path().join("junk.mcap");
        std::fs::write(&junk, b"not an mcap").unwrap();
        assert!(close_killed_segment(&junk).is_err());
    }
}
