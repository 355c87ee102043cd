//! A check of an MCAP file's framing, run before the `mcap` crate reads it.
//!
//! `mcap` 0.26 trusts the lengths it reads: a record or chunk whose length field says
//! u64::MAX, 2^63, 2^40 or 2^32 makes its linear reader panic ("range start index out of
//! range", "capacity overflow"), allocate a terabyte and abort, or grow to gigabytes
//! before failing (docs/upstream/mcap-linear-reader-panic.md). So every length of the
//! file is checked here against what is left of the file, the record or the chunk that
//! holds it, before a byte is handed to the crate: the records' framing (opcode u8, length
//! u64), and inside each record of a known opcode its length-prefixed fields (strings,
//! byte arrays, maps), and inside each chunk its records the same way. Pure: bytes in, the
//! first offending byte offset out.

/// MCAP's magic number, at the start and at the end of a file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Opcode of a Footer record.
const FOOTER: u8 = 0x02;
/// Opcode of a Chunk record.
const CHUNK: u8 = 0x06;

/// A break in an MCAP file's framing, and where.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("at byte {offset}: {problem}")]
pub struct FramingError {
    /// Byte offset in the file of the field (or record) at fault.
    pub offset: u64,
    pub problem: FramingProblem,
}

/// What is wrong at a [`FramingError`]'s offset.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FramingProblem {
    #[error("no MCAP magic number")]
    NoMagic,
    #[error("the file ends inside a record's opcode and length ({left} bytes left, 9 needed)")]
    TruncatedHeader { left: u64 },
    #[error("record (opcode {opcode:#04x}) declares {length} bytes, only {left} are left in the {within}")]
    RecordLength {
        opcode: u8,
        length: u64,
        left: u64,
        within: &'static str,
    },
    #[error("field `{field}` of a record (opcode {opcode:#04x}) declares {length} bytes, only {left} are left in the record")]
    FieldLength {
        opcode: u8,
        field: &'static str,
        length: u64,
        left: u64,
    },
    #[error("record (opcode {opcode:#04x}) is {length} bytes, too short for its field `{field}`")]
    ShortRecord {
        opcode: u8,
        field: &'static str,
        length: u64,
    },
    #[error(
        "chunk says it holds {uncompressed} bytes uncompressed but its records are {records} bytes"
    )]
    ChunkSize { uncompressed: u64, records: u64 },
    #[error("the footer's {field} ({value}) points past the footer (at byte {footer})")]
    FooterOffset {
        field: &'static str,
        value: u64,
        footer: u64,
    },
    #[error("the file ends without a footer record")]
    NoFooter,
}

/// One field of a record's content.
#[derive(Clone, Copy)]
enum Field {
    /// A fixed-size field of this many bytes.
    Fixed(&'static str, u64),
    /// A u32 length, then that many bytes (a string, a byte array, a map or an array
    /// whose entries are not checked one by one).
    Prefixed32(&'static str),
    /// A u64 length, then that many bytes.
    Prefixed64(&'static str),
    /// A u32 byte length, then `string, string` entries, each string u32-prefixed.
    StringMap(&'static str),
}

use Field::{Fixed, Prefixed32, Prefixed64, StringMap};

/// The fields of each record the MCAP specification defines, as far as they have
/// lengths to check (a trailing field that takes the rest of the record is left out).
fn layout(opcode: u8) -> &'static [Field] {
    match opcode {
        0x01 => &[Prefixed32("profile"), Prefixed32("library")],
        0x02 => &[
            Fixed("summary_start", 8),
            Fixed("summary_offset_start", 8),
            Fixed("summary_crc", 4),
        ],
        0x03 => &[
            Fixed("id", 2),
            Prefixed32("name"),
            Prefixed32("encoding"),
            Prefixed32("data"),
        ],
        0x04 => &[
            Fixed("id", 2),
            Fixed("schema_id", 2),
            Prefixed32("topic"),
            Prefixed32("message_encoding"),
            StringMap("metadata"),
        ],
        0x05 => &[
            Fixed("channel_id", 2),
            Fixed("sequence", 4),
            Fixed("log_time", 8),
            Fixed("publish_time", 8),
        ],
        0x06 => &[
            Fixed("message_start_time", 8),
            Fixed("message_end_time", 8),
            Fixed("uncompressed_size", 8),
            Fixed("uncompressed_crc", 4),
            Prefixed32("compression"),
            Prefixed64("records"),
        ],
        0x07 => &[Fixed("channel_id", 2), Prefixed32("records")],
        0x08 => &[
            Fixed("message_start_time", 8),
            Fixed("message_end_time", 8),
            Fixed("chunk_start_offset", 8),
            Fixed("chunk_length", 8),
            Prefixed32("message_index_offsets"),
            Fixed("message_index_length", 8),
            Prefixed32("compression"),
            Fixed("compressed_size", 8),
            Fixed("uncompressed_size", 8),
        ],
        0x09 => &[
            Fixed("log_time", 8),
            Fixed("create_time", 8),
            Prefixed32("name"),
            Prefixed32("media_type"),
            Prefixed64("data"),
            Fixed("crc", 4),
        ],
        0x0A => &[
            Fixed("offset", 8),
            Fixed("length", 8),
            Fixed("log_time", 8),
            Fixed("create_time", 8),
            Fixed("data_size", 8),
            Prefixed32("name"),
            Prefixed32("media_type"),
        ],
        0x0B => &[
            Fixed("message_count", 8),
            Fixed("schema_count", 2),
            Fixed("channel_count", 4),
            Fixed("attachment_count", 4),
            Fixed("metadata_count", 4),
            Fixed("chunk_count", 4),
            Fixed("message_start_time", 8),
            Fixed("message_end_time", 8),
            Prefixed32("channel_message_counts"),
        ],
        0x0C => &[Prefixed32("name"), StringMap("metadata")],
        0x0D => &[Fixed("offset", 8), Fixed("length", 8), Prefixed32("name")],
        0x0E => &[
            Fixed("group_opcode", 1),
            Fixed("group_start", 8),
            Fixed("group_length", 8),
        ],
        0x0F => &[Fixed("data_section_crc", 4)],
        _ => &[],
    }
}

fn u32_at(bytes: &[u8], at: usize) -> u64 {
    u64::from(u32::from_le_bytes(
        bytes[at..at + 4].try_into().expect("4 bytes"),
    ))
}

fn u64_at(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"))
}

/// Checks the fields of one record's `content` (which starts at file offset `base`);
/// returns the byte ranges (in `content`) of each field, for the callers that look into
/// them (chunks, footers).
fn check_fields(
    opcode: u8,
    content: &[u8],
    base: u64,
) -> Result<Vec<std::ops::Range<usize>>, FramingError> {
    let mut at = 0usize;
    let mut ranges = Vec::new();
    let error = |at: usize, problem| FramingError {
        offset: base + at as u64,
        problem,
    };
    for &field in layout(opcode) {
        let left = (content.len() - at) as u64;
        let (name, prefix) = match field {
            Fixed(name, size) => {
                if size > left {
                    return Err(error(
                        at,
                        FramingProblem::ShortRecord {
                            opcode,
                            field: name,
                            length: content.len() as u64,
                        },
                    ));
                }
                ranges.push(at..at + size as usize);
                at += size as usize;
                continue;
            }
            Prefixed32(name) | StringMap(name) => (name, 4),
            Prefixed64(name) => (name, 8),
        };
        if prefix > left {
            return Err(error(
                at,
                FramingProblem::ShortRecord {
                    opcode,
                    field: name,
                    length: content.len() as u64,
                },
            ));
        }
        let length = match prefix {
            4 => u32_at(content, at),
            _ => u64_at(content, at),
        };
        let left = left - prefix;
        if length > left {
            return Err(error(
                at,
                FramingProblem::FieldLength {
                    opcode,
                    field: name,
                    length,
                    left,
                },
            ));
        }
        let start = at + prefix as usize;
        let end = start + length as usize;
        if let StringMap(_) = field {
            check_string_map(opcode, name, &content[start..end], base + start as u64)?;
        }
        ranges.push(start..end);
        at = end;
    }
    Ok(ranges)
}

/// Checks the `key, value` strings of a map's bytes.
fn check_string_map(
    opcode: u8,
    field: &'static str,
    map: &[u8],
    base: u64,
) -> Result<(), FramingError> {
    let mut at = 0usize;
    while at < map.len() {
        let left = (map.len() - at) as u64;
        let length = if left >= 4 { u32_at(map, at) } else { u64::MAX };
        if length > left.saturating_sub(4) {
            return Err(FramingError {
                offset: base + at as u64,
                problem: FramingProblem::FieldLength {
                    opcode,
                    field,
                    length,
                    left: left.saturating_sub(4),
                },
            });
        }
        at += 4 + length as usize;
    }
    Ok(())
}

/// Walks the records of `bytes` (which start at file offset `base`), checking each
/// record's length against what is left in `within` and each record's fields; calls
/// `each` with every record's opcode, content and content offset.
fn walk_records(
    bytes: &[u8],
    base: u64,
    within: &'static str,
    mut each: impl FnMut(u8, &[u8], u64) -> Result<bool, FramingError>,
) -> Result<usize, FramingError> {
    let mut at = 0usize;
    while at < bytes.len() {
        let left = (bytes.len() - at) as u64;
        if left < 9 {
            return Err(FramingError {
                offset: base + at as u64,
                problem: FramingProblem::TruncatedHeader { left },
            });
        }
        let opcode = bytes[at];
        let length = u64_at(bytes, at + 1);
        if length > left - 9 {
            return Err(FramingError {
                offset: base + at as u64,
                problem: FramingProblem::RecordLength {
                    opcode,
                    length,
                    left: left - 9,
                    within,
                },
            });
        }
        let start = at + 9;
        let content = &bytes[start..start + length as usize];
        at = start + length as usize;
        if !each(opcode, content, base + start as u64)? {
            break;
        }
    }
    Ok(at)
}

/// Checks the framing of a whole MCAP file: the magic number, every record's length
/// against the rest of the file, every known record's fields, every chunk's records
/// against the chunk, and the footer's offsets. `Ok` means every length the `mcap`
/// crate will trust is within the bytes it will be given.
pub fn check_framing(bytes: &[u8]) -> Result<(), FramingError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(FramingError {
            offset: 0,
            problem: FramingProblem::NoMagic,
        });
    }
    let body = &bytes[MAGIC.len()..];
    let base = MAGIC.len() as u64;
    let mut footer_seen = false;
    walk_records(body, base, "file", |opcode, content, offset| {
        let fields = check_fields(opcode, content, offset)?;
        match opcode {
            CHUNK => check_chunk(content, offset, &fields)?,
            FOOTER => {
                footer_seen = true;
                let footer_record = offset - 9;
                for (field, range) in ["summary_start", "summary_offset_start"]
                    .into_iter()
                    .zip(&fields)
                {
                    let value = u64_at(content, range.start);
                    if value > footer_record {
                        return Err(FramingError {
                            offset: offset + range.start as u64,
                            problem: FramingProblem::FooterOffset {
                                field,
                                value,
                                footer: footer_record,
                            },
                        });
                    }
                }
                // What follows the footer is the end magic, which the crate checks.
                return Ok(false);
            }
            _ => {}
        }
        Ok(true)
    })?;
    if !footer_seen {
        return Err(FramingError {
            offset: bytes.len() as u64,
            problem: FramingProblem::NoFooter,
        });
    }
    Ok(())
}

/// Checks a chunk's records against its declared sizes (an uncompressed chunk's records
/// are walked like the file's; a compressed one is refused later, by name).
fn check_chunk(
    content: &[u8],
    offset: u64,
    fields: &[std::ops::Range<usize>],
) -> Result<(), FramingError> {
    let uncompressed = u64_at(content, fields[2].start);
    let compression = &content[fields[4].clone()];
    let records = fields[5].clone();
    if !compression.is_empty() {
        return Ok(());
    }
    let length = records.len() as u64;
    if uncompressed != length {
        return Err(FramingError {
            offset: offset + fields[2].start as u64,
            problem: FramingProblem::ChunkSize {
                uncompressed,
                records: length,
            },
        });
    }
    let base = offset + records.start as u64;
    walk_records(&content[records], base, "chunk", |opcode, inner, at| {
        check_fields(opcode, inner, at)?;
        Ok(true)
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record: opcode, u64 length, content.
    fn record(opcode: u8, content: &[u8]) -> Vec<u8> {
        let mut out = vec![opcode];
        out.extend_from_slice(&(content.len() as u64).to_le_bytes());
        out.extend_from_slice(content);
        out
    }

    fn string(s: &str) -> Vec<u8> {
        let mut out = (s.len() as u32).to_le_bytes().to_vec();
        out.extend_from_slice(s.as_bytes());
        out
    }

    fn footer() -> Vec<u8> {
        record(FOOTER, &[0; 20])
    }

    fn file(records: &[Vec<u8>]) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        for r in records {
            out.extend_from_slice(r);
        }
        out.extend_from_slice(MAGIC);
        out
    }

    fn header() -> Vec<u8> {
        record(0x01, &[string(""), string("test")].concat())
    }

    fn chunk(inner: &[u8]) -> Vec<u8> {
        let mut c = Vec::new();
        c.extend_from_slice(&[0; 16]);
        c.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        c.extend_from_slice(&[0; 4]);
        c.extend_from_slice(&string(""));
        c.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        c.extend_from_slice(inner);
        record(CHUNK, &c)
    }

    #[test]
    fn a_well_framed_file_passes() {
        let message = record(0x05, &[0; 22 + 2]);
        assert_eq!(
            check_framing(&file(&[header(), chunk(&message), footer()])),
            Ok(())
        );
    }

    #[test]
    fn huge_lengths_at_the_top_level_or_in_a_chunk_name_their_offset() {
        for huge in [u64::MAX, 1 << 63, 1 << 40, 1 << 32] {
            // Top level: the header record's length.
            let mut bytes = file(&[header(), footer()]);
            bytes[9..17].copy_from_slice(&huge.to_le_bytes());
            let e = check_framing(&bytes).unwrap_err();
            assert_eq!(e.offset, 8, "{e}");
            assert!(
                matches!(e.problem, FramingProblem::RecordLength { length, within: "file", .. } if length == huge),
                "{e}"
            );
            // In a chunk: the first inner record's length.
            let message = record(0x05, &[0; 24]);
            let good = file(&[header(), chunk(&message), footer()]);
            let chunk_at = 8 + header().len();
            let inner_at = chunk_at + 9 + 16 + 8 + 4 + 4 + 8;
            let mut bytes = good.clone();
            bytes[inner_at + 1..inner_at + 9].copy_from_slice(&huge.to_le_bytes());
            let e = check_framing(&bytes).unwrap_err();
            assert_eq!(e.offset, inner_at as u64, "{e}");
            assert!(
                matches!(
                    e.problem,
                    FramingProblem::RecordLength {
                        within: "chunk",
                        ..
                    }
                ),
                "{e}"
            );
            // The chunk's own records length.
            let mut bytes = good.clone();
            let records_len_at = inner_at - 8;
            bytes[records_len_at..inner_at].copy_from_slice(&huge.to_le_bytes());
            let e = check_framing(&bytes).unwrap_err();
            assert_eq!(e.offset, records_len_at as u64, "{e}");
            // Its uncompressed size.
            let mut bytes = good;
            let size_at = chunk_at + 9 + 16;
            bytes[size_at..size_at + 8].copy_from_slice(&huge.to_le_bytes());
            let e = check_framing(&bytes).unwrap_err();
            assert!(matches!(e.problem, FramingProblem::ChunkSize { .. }), "{e}");
        }
    }

    #[test]
    fn field_lengths_and_footer_offsets_are_checked() {
        let mut bytes = file(&[header(), footer()]);
        // The header's profile string length.
        bytes[17..21].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = check_framing(&bytes).unwrap_err();
        assert_eq!(e.offset, 17);
        assert!(matches!(
            e.problem,
            FramingProblem::FieldLength {
                field: "profile",
                ..
            }
        ));
        let mut bytes = file(&[header(), footer()]);
        let footer_at = 8 + header().len();
        bytes[footer_at + 9..footer_at + 17].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = check_framing(&bytes).unwrap_err();
        assert!(
            matches!(e.problem, FramingProblem::FooterOffset { .. }),
            "{e}"
        );
        let bytes = file(&[header()]);
        assert!(check_framing(&bytes).is_err());
        assert_eq!(
            check_framing(b"not mcap").unwrap_err().problem,
            FramingProblem::NoMagic
        );
    }

    proptest::proptest! {
        #[test]
        fn any_bytes_after_the_magic_never_panic(tail in proptest::collection::vec(proptest::num::u8::ANY, 0..300)) {
            let mut bytes = MAGIC.to_vec();
            bytes.extend_from_slice(&tail);
            let _ = check_framing(&bytes);
        }
    }
}
