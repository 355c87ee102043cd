//! Recordings as MCAP: one channel a service, JSON messages, a JSON Schema per channel.
//!
//! Files are chunked without compression (JSON of a few services is small, and zstd/lz4
//! would build C code) and always end with the summary and indexes, so the `mcap` CLI and
//! Foxglove open them and seek in them.
//!
//! ```no_run
//! use gesticulate_runtime::mcap_io::{read_messages, McapWriter};
//! use gesticulate_runtime::{services, Pose};
//! # fn main() -> anyhow::Result<()> {
//! let mut out = McapWriter::create("poses.mcap".as_ref())?;
//! out.write_message(services::POSE.name, &Pose::default(), 1_000)?;
//! out.finish()?;
//! for m in read_messages("poses.mcap".as_ref())? {
//!     println!("{} {} {}", m.channel, m.log_time, m.json);
//! }
//! # Ok(()) }
//! ```

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::bus::Message;
use crate::json::JsonMessage;

pub use framing::{check_framing, FramingError, FramingProblem};

mod framing;

/// What failed reading or writing a recording, and which file.
#[derive(Debug, thiserror::Error)]
pub enum McapIoError {
    #[error("cannot create `{path}`: {cause}")]
    Create {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot open `{path}`: {cause}")]
    Open {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot write `{path}`: {cause}")]
    Write {
        path: PathBuf,
        cause: mcap::McapError,
    },
    #[error("cannot read `{path}` as MCAP: {}", error_chain(cause))]
    Read {
        path: PathBuf,
        cause: mcap::McapError,
    },
    #[error("`{path}`: channel `{channel}` has message encoding `{encoding}`, not json")]
    NotJsonChannel {
        path: PathBuf,
        channel: String,
        encoding: String,
    },
    #[error("`{path}`: message {index} on `{channel}` is not valid JSON: {cause}")]
    BadJson {
        path: PathBuf,
        channel: String,
        index: usize,
        cause: serde_json::Error,
    },
    #[error("`{path}` is compressed with {compression}; gesticulate reads uncompressed MCAP (as it writes): write it again without compression")]
    Compressed { path: PathBuf, compression: String },
    #[error("`{path}` has no summary (was its recorder stopped before it closed the file?)")]
    NoSummary { path: PathBuf },
    #[error("`{path}`: no channel `{channel}` was added before writing to it")]
    UnknownChannel { path: PathBuf, channel: u16 },
    #[error("`{path}`: message {index} on `{channel}` is not a {schema}: {cause}")]
    BadMessage {
        path: PathBuf,
        channel: String,
        index: usize,
        schema: &'static str,
        cause: String,
    },
    #[error("`{path}` holds no messages on `{channel}` (it has: {has})")]
    NoChannel {
        path: PathBuf,
        channel: String,
        has: String,
    },
    /// The file's record framing is broken: checked before the `mcap` crate sees it.
    #[error("cannot read `{path}` as MCAP: at byte {}: {}", .error.offset, .error.problem)]
    Framing { path: PathBuf, error: FramingError },
    /// The `mcap` crate panicked on the file (a bug of that crate, caught at the boundary).
    #[error("`{path}`: the MCAP reader failed on this file ({message})")]
    ReaderPanic { path: PathBuf, message: String },
}

/// An error and its sources, `: `-separated: the `mcap` crate's errors keep their detail
/// (binrw's "expected 4 bytes at 0x2a") in their source, which a field does not show.
fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(e) = source {
        text.push_str(": ");
        text.push_str(&e.to_string());
        source = e.source();
    }
    text
}

/// Whether the file at `path` starts with MCAP's magic number (only that much is read).
pub fn file_is_mcap(path: &Path) -> std::io::Result<bool> {
    use std::io::Read;
    let mut start = Vec::with_capacity(mcap::MAGIC.len());
    File::open(path)?
        .take(mcap::MAGIC.len() as u64)
        .read_to_end(&mut start)?;
    Ok(start == mcap::MAGIC)
}

/// The messages of `messages` (read from `path`, which errors name) on `channel`,
/// decoded, with their receipt times (ns), in file order. A recording without the
/// channel is an error that lists the channels it has.
pub fn topic<T: JsonMessage>(
    messages: &[RecordedMessage],
    path: &Path,
    channel: &str,
) -> Result<Vec<(u64, T)>, McapIoError> {
    let mut out = Vec::new();
    for (index, m) in messages.iter().filter(|m| m.channel == channel).enumerate() {
        let message = T::from_json(&m.json).map_err(|e| McapIoError::BadMessage {
            path: path.to_path_buf(),
            channel: channel.to_string(),
            index,
            schema: T::SCHEMA_NAME,
            cause: e.to_string(),
        })?;
        out.push((m.log_time, message));
    }
    if out.is_empty() {
        let mut has: Vec<&str> = messages.iter().map(|m| m.channel.as_str()).collect();
        has.sort_unstable();
        has.dedup();
        return Err(McapIoError::NoChannel {
            path: path.to_path_buf(),
            channel: channel.to_string(),
            has: if has.is_empty() {
                "no messages".into()
            } else {
                has.join(", ")
            },
        });
    }
    Ok(out)
}

/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every channel (what Foxglove reads for JSON channels).
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// Writes a recording. Call [`McapWriter::finish`] to write the summary and learn of
/// errors; a writer dropped without it still finishes the file, silently.
pub struct McapWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<String, u16>,
    sequence: HashMap<u16, u32>,
    messages: u64,
}

impl McapWriter {
    /// Creates (or truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, McapIoError> {
        let file = File::create(path).map_err(|cause| McapIoError::Create {
            path: path.to_path_buf(),
            cause,
        })?;
        let writer = mcap::WriteOptions::new()
            .compression(None)
            .library(concat!("gesticulate ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|cause| McapIoError::Write {
                path: path.to_path_buf(),
                cause,
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channels: HashMap::new(),
            sequence: HashMap::new(),
            messages: 0,
        })
    }

    fn write_error(&self, cause: mcap::McapError) -> McapIoError {
        McapIoError::Write {
            path: self.path.clone(),
            cause,
        }
    }

    /// Adds the channel `topic` with a JSON Schema, once: later calls return its id.
    pub fn add_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &Value,
    ) -> Result<u16, McapIoError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_text = schema.to_string();
        let schema_id = self
            .writer
            .add_schema(schema_name, SCHEMA_ENCODING, schema_text.as_bytes())
            .map_err(|e| self.write_error(e))?;
        let id = self
            .writer
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(|e| self.write_error(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Adds the channel `topic` carrying `T`.
    pub fn add_topic<T: JsonMessage>(&mut self, topic: &str) -> Result<u16, McapIoError> {
        self.add_channel(topic, T::SCHEMA_NAME, &T::json_schema())
    }

    /// Writes one JSON message to a channel; `log_time` is when it was received,
    /// `publish_time` when it was published (ns).
    pub fn write_json(
        &mut self,
        channel: u16,
        log_time: u64,
        publish_time: u64,
        json: &str,
    ) -> Result<(), McapIoError> {
        let Some(seq) = self.sequence_of(channel) else {
            return Err(McapIoError::UnknownChannel {
                path: self.path.clone(),
                channel,
            });
        };
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: seq,
                    log_time,
                    publish_time,
                },
                json.as_bytes(),
            )
            .map_err(|e| self.write_error(e))?;
        self.messages += 1;
        Ok(())
    }

    fn sequence_of(&mut self, channel: u16) -> Option<u32> {
        if !self.channels.values().any(|&id| id == channel) {
            return None;
        }
        let seq = self.sequence.entry(channel).or_insert(0);
        let now = *seq;
        *seq = seq.wrapping_add(1);
        Some(now)
    }

    /// Writes a message to the channel `topic` (added on first use), published at its
    /// header's publish time and logged at `log_time`.
    pub fn write_message<T: JsonMessage + Message>(
        &mut self,
        topic: &str,
        message: &T,
        log_time: u64,
    ) -> Result<(), McapIoError> {
        let channel = self.add_topic::<T>(topic)?;
        self.write_json(
            channel,
            log_time,
            message.header().publish_ns,
            &message.to_json(),
        )
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Ends the current chunk and writes it to the file, so that a recorder killed later
    /// loses at most what came after (see [`crate::segments`]).
    pub fn flush(&mut self) -> Result<(), McapIoError> {
        self.writer.flush().map_err(|e| self.write_error(e))
    }

    /// Writes the summary and indexes and closes the file.
    pub fn finish(mut self) -> Result<u64, McapIoError> {
        self.writer.finish().map_err(|e| self.write_error(e))?;
        Ok(self.messages)
    }
}

/// One message of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    /// The channel's topic: the service name.
    pub channel: String,
    /// The channel's schema name (e.g. `gesticulate.Pose`).
    pub schema_name: String,
    /// Receipt time (ns).
    pub log_time: u64,
    /// Publish time (ns).
    pub publish_time: u64,
    pub json: Value,
}

/// Reads `path` whole and checks its framing ([`check_framing`]) before the `mcap` crate
/// sees a byte of it.
fn read_checked(path: &Path) -> Result<Vec<u8>, McapIoError> {
    let bytes = std::fs::read(path).map_err(|cause| McapIoError::Open {
        path: path.to_path_buf(),
        cause,
    })?;
    check_framing(&bytes).map_err(|error| McapIoError::Framing {
        path: path.to_path_buf(),
        error,
    })?;
    Ok(bytes)
}

/// Runs `read` (a use of the `mcap` crate on `path`'s bytes) and turns a panic inside it
/// into an error naming the file: the last resort behind [`check_framing`].
fn catching_panics<T>(
    path: &Path,
    read: impl FnOnce() -> Result<T, McapIoError>,
) -> Result<T, McapIoError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)).unwrap_or_else(|panic| {
        Err(McapIoError::ReaderPanic {
            path: path.to_path_buf(),
            message: panic_message(panic.as_ref()),
        })
    })
}

/// The text of a panic's payload (a `&str` or a `String`, as `panic!` makes them).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

/// Every message of a recording, in file order (the order they were received): the file
/// and, when its recorder was restarted during the run, its later segments
/// (`run.1.mcap`, `run.2.mcap`, ... see [`crate::segments`]), as one recording.
pub fn read_messages(path: &Path) -> Result<Vec<RecordedMessage>, McapIoError> {
    let segments = crate::segments::segments(path).map_err(|cause| McapIoError::Open {
        path: path.to_path_buf(),
        cause,
    })?;
    if segments.is_empty() {
        // The file's own error (it does not exist, or cannot be read).
        return read_file_messages(path);
    }
    let mut out = Vec::new();
    for segment in &segments {
        out.extend(read_file_messages(segment)?);
    }
    Ok(out)
}

/// Every message of one MCAP file.
pub fn read_file_messages(path: &Path) -> Result<Vec<RecordedMessage>, McapIoError> {
    let bytes = read_checked(path)?;
    catching_panics(path, || decode_messages(&bytes, path))
}

fn decode_messages(bytes: &[u8], path: &Path) -> Result<Vec<RecordedMessage>, McapIoError> {
    let mut out = Vec::new();
    for message in mcap::io::MessageReader::new(std::io::Cursor::new(bytes)) {
        let message = message.map_err(|cause| match cause {
            mcap::McapError::UnsupportedCompression(compression) => McapIoError::Compressed {
                path: path.to_path_buf(),
                compression,
            },
            cause => McapIoError::Read {
                path: path.to_path_buf(),
                cause,
            },
        })?;
        let channel = &message.channel;
        if channel.message_encoding != MESSAGE_ENCODING {
            return Err(McapIoError::NotJsonChannel {
                path: path.to_path_buf(),
                channel: channel.topic.clone(),
                encoding: channel.message_encoding.clone(),
            });
        }
        let data: &Cow<[u8]> = &message.data;
        let json = serde_json::from_slice(data).map_err(|cause| McapIoError::BadJson {
            path: path.to_path_buf(),
            channel: channel.topic.clone(),
            index: out.len(),
            cause,
        })?;
        out.push(RecordedMessage {
            channel: channel.topic.clone(),
            schema_name: channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            log_time: message.log_time,
            publish_time: message.publish_time,
            json,
        });
    }
    Ok(out)
}

/// The messages on `channel` (as [`topic`]) with their times in seconds from the
/// first: capture times, carried unchanged from the sensor, or receipt times where a
/// source gave none. What replay and datasets pace and resample by.
pub fn timed<T: JsonMessage + Message>(
    messages: &[RecordedMessage],
    path: &Path,
    channel: &str,
) -> Result<Vec<(f64, T)>, McapIoError> {
    let messages = topic::<T>(messages, path, channel)?;
    let time = |(received, m): &(u64, T)| match m.header().capture_ns {
        0 => *received,
        captured => captured,
    };
    let t0 = messages.first().map(time).unwrap_or(0);
    Ok(messages
        .iter()
        .map(|m| (time(m).saturating_sub(t0) as f64 / 1e9, m.1))
        .collect())
}

/// The channels of a recording with their schema names and message counts, from its
/// summary (what `mcap info` shows).
pub fn read_channels(path: &Path) -> Result<Vec<(String, String, u64)>, McapIoError> {
    let bytes = read_checked(path)?;
    catching_panics(path, || summary_channels(&bytes, path))
}

fn summary_channels(bytes: &[u8], path: &Path) -> Result<Vec<(String, String, u64)>, McapIoError> {
    let read_error = |cause| McapIoError::Read {
        path: path.to_path_buf(),
        cause,
    };
    let summary = mcap::read::Summary::read(bytes)
        .map_err(read_error)?
        .ok_or_else(|| McapIoError::NoSummary {
            path: path.to_path_buf(),
        })?;
    let counts = summary
        .stats
        .as_ref()
        .map(|s| s.channel_message_counts.clone())
        .unwrap_or_default();
    let mut out: Vec<(String, String, u64)> = summary
        .channels
        .values()
        .map(|c| {
            (
                c.topic.clone(),
                c.schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                counts.get(&c.id).copied().unwrap_or(0),
            )
        })
        .collect();
    out.sort();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, Pose, Skeleton};
    use crate::services;

    #[test]
    fn written_messages_read_back_in_order_with_times_and_channels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let mut w = McapWriter::create(&path).unwrap();
        let mut pose = Pose {
            header: Header {
                seq: 0,
                capture_ns: 10,
                publish_ns: 20,
            },
            joints: crate::pepper::REST_POSE,
        };
        w.write_message(services::POSE.name, &pose, 30).unwrap();
        w.write_message(services::SKELETON.name, &Skeleton::untracked(), 40)
            .unwrap();
        pose.joints[0] = 0.5;
        pose.header.publish_ns = 45;
        w.write_message(services::POSE.name, &pose, 50).unwrap();
        assert_eq!(w.finish().unwrap(), 3);

        let got = read_messages(&path).unwrap();
        let order: Vec<(&str, u64, u64)> = got
            .iter()
            .map(|m| (m.channel.as_str(), m.log_time, m.publish_time))
            .collect();
        assert_eq!(
            order,
            [
                ("gesticulate/pose", 30, 20),
                ("gesticulate/skeleton", 40, 0),
                ("gesticulate/pose", 50, 45)
            ]
        );
        assert_eq!(got[0].schema_name, "gesticulate.Pose");
        assert_eq!(Pose::from_json(&got[2].json).unwrap().joints[0], 0.5);

        assert!(file_is_mcap(&path).unwrap());
        let poses = topic::<Pose>(&got, &path, services::POSE.name).unwrap();
        assert_eq!(poses.len(), 2);
        assert_eq!((poses[1].0, poses[1].1.joints[0]), (50, 0.5));
        let e = topic::<Pose>(&got, &path, "gesticulate/hands")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("r.mcap") && e.contains("gesticulate/pose, gesticulate/skeleton"),
            "{e}"
        );
        // A channel holding another type names the message.
        let e = topic::<Pose>(&got, &path, services::SKELETON.name)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("message 0") && e.contains("gesticulate.Pose"),
            "{e}"
        );

        let channels = read_channels(&path).unwrap();
        assert_eq!(
            channels,
            [
                ("gesticulate/pose".into(), "gesticulate.Pose".into(), 2),
                (
                    "gesticulate/skeleton".into(),
                    "gesticulate.Skeleton".into(),
                    1
                )
            ]
        );
    }

    #[test]
    fn writing_to_an_unknown_channel_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = McapWriter::create(&dir.path().join("x.mcap")).unwrap();
        assert!(matches!(
            w.write_json(9, 0, 0, "{}"),
            Err(McapIoError::UnknownChannel { channel: 9, .. })
        ));
    }

    #[test]
    fn a_file_that_is_not_mcap_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("not.mcap");
        std::fs::write(&path, b"hello, not mcap").unwrap();
        let e = read_messages(&path).unwrap_err().to_string();
        assert!(e.contains("not.mcap"), "{e}");
        let e = read_channels(&path).unwrap_err().to_string();
        assert!(e.contains("not.mcap") && e.contains("at byte 0"), "{e}");
        let e = read_messages(&dir.path().join("missing.mcap"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.mcap"), "{e}");
    }

    #[test]
    fn a_record_length_past_the_end_is_an_error_naming_file_and_offset() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let mut w = McapWriter::create(&path).unwrap();
        w.write_message(services::POSE.name, &Pose::default(), 1)
            .unwrap();
        w.finish().unwrap();
        let good = std::fs::read(&path).unwrap();
        // Every record's length field (top level and in the chunk) in turn, set huge.
        let chunk_at = 8 + 9 + u64::from_le_bytes(good[9..17].try_into().unwrap()) as usize;
        assert_eq!(good[chunk_at], 0x06, "a chunk follows the header");
        let inner_at = chunk_at + 9 + 16 + 8 + 4 + 4 + 8;
        for at in [9, chunk_at + 1, inner_at + 1] {
            for huge in [u64::MAX, 1 << 63, 1 << 40, 1 << 32] {
                let mut bytes = good.clone();
                bytes[at..at + 8].copy_from_slice(&huge.to_le_bytes());
                std::fs::write(&path, &bytes).unwrap();
                let e = read_messages(&path).unwrap_err().to_string();
                assert!(
                    e.contains("r.mcap") && e.contains(&format!("at byte {}", at - 1)),
                    "{e}"
                );
                assert!(read_channels(&path).is_err());
            }
        }
    }

    #[test]
    fn a_panic_of_the_reader_is_an_error_naming_the_file() {
        let e = catching_panics(Path::new("p.mcap"), || -> Result<(), McapIoError> {
            panic!("range start index 7 out of range")
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("p.mcap") && e.contains("out of range"), "{e}");
    }
}
