//! Fuzz targets of the recording readers: the skeleton CSV, the three Kinect importers
//! and MCAP, each through `load_recording` (the door `import`, `skeleton --backend replay`
//! and `dataset` use), on a file of its own.

use std::path::Path;

use gesticulate_publishers::csv::{write_rows, SkeletonFrame};
use gesticulate_publishers::import::KINECT2_MAPPING;
use gesticulate_publishers::recording::{load_recording, Format};
use gesticulate_runtime::mcap_io::{self, McapWriter};
use gesticulate_runtime::skeleton::SkeletonJoint;
use gesticulate_runtime::{services, Pose, Skeleton};

use super::{SeedInput, Target};

/// The project's Kinect v2 sample, of which the seeds take the first lines.
const LABAN: &str = include_str!("../../data/laban-Ges02_balancinghands.csv");

pub fn targets() -> Vec<Target> {
    vec![
        Target {
            name: "skeleton-csv",
            extension: "csv",
            seeds: |_| vec![SeedInput::text(skeleton_csv())],
            run: |path| load(path, Format::SkeletonCsv),
        },
        Target {
            name: "kinect2-csv",
            extension: "csv",
            seeds: |_| vec![SeedInput::text(kinect2_csv(4))],
            run: |path| load(path, Format::Kinect2Csv),
        },
        Target {
            name: "kinect2-tsv",
            extension: "tsv",
            seeds: |_| vec![SeedInput::text(kinect2_tsv())],
            run: |path| load(path, Format::Kinect2Tsv),
        },
        Target {
            name: "msrc12",
            extension: "txt",
            seeds: |_| vec![SeedInput::text(msrc12())],
            run: |path| load(path, Format::Msrc12),
        },
        Target {
            name: "mcap",
            extension: "mcap",
            seeds: |dir| vec![SeedInput::mcap(mcap_recording(dir))],
            run: |path| {
                mcap_io::read_messages(path)?;
                mcap_io::read_channels(path)?;
                load_recording(path, Some(Format::Mcap))?;
                Ok(())
            },
        },
    ]
}

fn load(path: &Path, format: Format) -> anyhow::Result<()> {
    load_recording(path, Some(format))?;
    Ok(())
}

fn skeleton(k: usize) -> Skeleton {
    let mut s = Skeleton::untracked();
    for j in SkeletonJoint::ALL {
        let i = j.index() as f32;
        s.set_joint(
            j,
            Some([2.0, 0.1 * i - 0.7, 1.7 - 0.05 * i + 0.01 * k as f32]),
            1.0,
        );
    }
    s.tracked = 1;
    s
}

fn skeleton_csv() -> Vec<u8> {
    let frames: Vec<SkeletonFrame> = (0..4)
        .map(|k| SkeletonFrame {
            t: k as f64 / 30.0,
            skeleton: skeleton(k),
        })
        .collect();
    let mut out = Vec::new();
    write_rows(&mut out, "seed", &frames).expect("writes to memory");
    out
}

/// The first `lines` lines of the project's Kinect v2 sample.
pub fn kinect2_csv(lines: usize) -> Vec<u8> {
    let mut out: String = LABAN.lines().take(lines).collect::<Vec<_>>().join("\n");
    out.push('\n');
    out.into_bytes()
}

fn kinect2_tsv() -> Vec<u8> {
    let mut header = vec!["Timestamp".to_string()];
    for j in KINECT2_MAPPING {
        for a in ["X", "Y", "Z"] {
            header.push(format!("{j}_{a}"));
        }
    }
    let mut text = format!("Date\t2024-01-01\n{}\n", header.join("\t"));
    for k in 0..4 {
        let row: Vec<String> = std::iter::once(format!("{}", k as f64 / 30.0))
            .chain((1..header.len()).map(|i| format!("{:.3}", 0.5 + i as f64 * 0.01)))
            .collect();
        text.push_str(&row.join("\t"));
        text.push('\n');
    }
    text.into_bytes()
}

fn msrc12() -> Vec<u8> {
    let mut text = String::new();
    for k in 0..4 {
        text.push_str(&format!("{}", k * 33_333));
        for j in 0..20 {
            text.push_str(&format!(" {:.3} {:.3} 2.1 1", 0.01 * j as f64, 0.3));
        }
        text.push('\n');
    }
    text.into_bytes()
}

/// A small MCAP recording as `gesticulate record` writes it: skeletons and poses.
pub fn mcap_recording(dir: &Path) -> Vec<u8> {
    let path = dir.join("seed.mcap");
    let mut w = McapWriter::create(&path).expect("creates the seed");
    for k in 0..3u64 {
        let mut s = skeleton(k as usize);
        s.header.capture_ns = 1_000_000_000 + k * 33_000_000;
        w.write_message(services::SKELETON.name, &s, 2_000_000_000 + k)
            .expect("writes the seed");
        w.write_message(services::POSE.name, &Pose::default(), 2_000_000_000 + k)
            .expect("writes the seed");
    }
    w.finish().expect("finishes the seed");
    std::fs::read(&path).expect("reads the seed back")
}

/// Offsets of the u64 length fields of an MCAP file's records, top level and in chunks
/// (what the framing check reads), for the mutations that set them huge.
pub fn mcap_length_fields(bytes: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    for (start, end) in record_lengths(bytes, 8, bytes.len(), &mut out) {
        record_lengths(bytes, start, end, &mut out);
    }
    out
}

/// Pushes the length fields of the records in `bytes[start..end]`; returns the ranges of
/// the chunks' records.
fn record_lengths(
    bytes: &[u8],
    start: usize,
    end: usize,
    out: &mut Vec<usize>,
) -> Vec<(usize, usize)> {
    let u64_at = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
    let mut chunks = Vec::new();
    let mut at = start;
    while at + 9 <= end {
        out.push(at + 1);
        let content = at + 9;
        let Some(next) = usize::try_from(u64_at(at + 1))
            .ok()
            .and_then(|l| content.checked_add(l))
            .filter(|&n| n <= end)
        else {
            break;
        };
        // A chunk: 16 bytes of times, its uncompressed size, crc, compression string,
        // then its records' u64 length and the records.
        if bytes[at] == 0x06 && content + 36 <= next {
            out.push(content + 16);
            let compression = u32::from_le_bytes(
                bytes[content + 28..content + 32]
                    .try_into()
                    .expect("4 bytes"),
            );
            let records_len_at = content + 32 + compression as usize;
            if records_len_at + 8 <= next {
                out.push(records_len_at);
                chunks.push((records_len_at + 8, next));
            }
        }
        at = next;
    }
    chunks
}
