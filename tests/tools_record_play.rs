//! Record then play reproduces the same payloads, headers aside, in order: real
//! processes (`gesticulate play` as the publisher, `gesticulate record` as the recorder)
//! on a graph of their own.

mod support;

use std::path::Path;

use gesticulate_runtime::json::{without_header, JsonMessage};
use gesticulate_runtime::mcap_io::{read_channels, read_messages, McapWriter, RecordedMessage};
use gesticulate_runtime::msg::{Hands, Header, Pose, RobotCommand, RobotEventKind, Skeleton};
use gesticulate_runtime::services;
use gesticulate_runtime::skeleton::SkeletonJoint;
use serde_json::Value;
use support::{assert_one_line_error, gesticulate, Recorder};

fn play(prefix: &str, input: &Path) {
    let out = gesticulate(prefix, &["play", "--input", input.to_str().unwrap()])
        .output()
        .expect("run gesticulate play");
    assert!(
        out.status.success(),
        "play failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn header(i: u64) -> Header {
    Header {
        seq: i,
        capture_ns: 1_000 + i,
        publish_ns: 2_000 + i,
    }
}

/// A small recording of four services, 10 ms apart, every payload different.
fn write_source(path: &Path) -> usize {
    let mut w = McapWriter::create(path).unwrap();
    let mut n = 0;
    for i in 0..12u64 {
        let f = i as f32;
        let log = |k: u64| 1_000_000_000 + (4 * i + k) * 10_000_000;
        let mut skeleton = Skeleton::untracked();
        skeleton.header = header(i);
        skeleton.tracked = (i % 3 != 0) as u8;
        skeleton.source_time = f * 0.04;
        skeleton.set_joint(
            SkeletonJoint::RightHand,
            Some([2.0, -0.3 + 0.01 * f, 1.2]),
            0.9,
        );
        w.write_message(services::SKELETON.name, &skeleton, log(0))
            .unwrap();
        let mut hands = Hands {
            header: header(i),
            ..Default::default()
        };
        hands.hands[1].wrist_yaw = -0.1 * f;
        hands.hands[1].confidence = 0.5;
        hands.hands[1].pixel_count = 100 + i as u32;
        w.write_message(services::HANDS.name, &hands, log(1))
            .unwrap();
        let mut pose = Pose {
            header: header(i),
            joints: gesticulate_runtime::pepper::REST_POSE,
        };
        pose.joints[2] += 0.01 * f;
        pose.joints[5] = f32::NAN;
        w.write_message(services::POSE.name, &pose, log(2)).unwrap();
        let robot = RobotCommand {
            header: header(i),
            send_ns: 3_000 + i,
            utterance_id: i / 4,
            joints: pose.joints,
            clamped: i as u32 % 2,
            kind: if i == 11 {
                RobotEventKind::UtteranceDone as u8
            } else {
                RobotEventKind::Command as u8
            },
            status: 0,
            _pad: [0; 2],
        };
        w.write_message(services::ROBOT.name, &robot, log(3))
            .unwrap();
        n += 4;
    }
    assert_eq!(w.finish().unwrap(), n as u64);
    n
}

/// (channel, payload) in the order the messages were published.
fn payloads(messages: &[RecordedMessage]) -> Vec<(String, Value)> {
    let mut sorted: Vec<&RecordedMessage> = messages.iter().collect();
    sorted.sort_by_key(|m| m.publish_time);
    sorted
        .into_iter()
        .map(|m| (m.channel.clone(), without_header(m.json.clone())))
        .collect()
}

fn capture_ns(m: &RecordedMessage) -> u64 {
    m.json["header"]["capture_ns"].as_u64().unwrap()
}

#[test]
fn record_then_play_reproduces_the_payloads_in_order() {
    let (prefix, _graph) = support::graph("gtrp");
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("source.mcap");
    let first = dir.path().join("first.mcap");
    let second = dir.path().join("second.mcap");
    let n = write_source(&source);
    let source_messages = read_messages(&source).unwrap();

    // A publisher (play of the source) and a recorder, in separate processes.
    let recorder = Recorder::start(&prefix, &first, &[]);
    play(&prefix, &source);
    let said = recorder.stop();
    assert!(
        said.iter()
            .any(|l| l.contains(&format!("recorded {n} messages"))),
        "{said:?}"
    );
    let first_messages = read_messages(&first).unwrap();
    assert_eq!(payloads(&first_messages), payloads(&source_messages));

    // Then play that recording while another recorder records.
    let recorder = Recorder::start(&prefix, &second, &[]);
    play(&prefix, &first);
    recorder.stop();
    let second_messages = read_messages(&second).unwrap();
    assert_eq!(payloads(&second_messages), payloads(&first_messages));

    // Each message was published with a fresh capture time, after the first recording.
    let first_end = first_messages.iter().map(|m| m.log_time).max().unwrap();
    assert!(second_messages.iter().all(|m| capture_ns(m) > first_end));
    assert!(first_messages.iter().all(|m| capture_ns(m) > 1_000_000));
    // Log time is receipt time, publish time the header's.
    for m in &second_messages {
        assert_eq!(
            m.publish_time,
            m.json["header"]["publish_ns"].as_u64().unwrap()
        );
        assert!(m.log_time >= m.publish_time);
    }
    // Every message decodes back to its type; NaN came back as NaN.
    for m in &second_messages {
        if m.channel == services::POSE.name {
            assert!(Pose::from_json(&m.json).unwrap().joints[5].is_nan());
        }
    }

    // The file is finished: its summary lists one channel a service with its schema.
    let channels = read_channels(&second).unwrap();
    let expected: Vec<(String, String, u64)> = [
        (services::HANDS.name, "gesticulate.Hands"),
        (services::POSE.name, "gesticulate.Pose"),
        (services::ROBOT.name, "gesticulate.RobotCommand"),
        (services::SKELETON.name, "gesticulate.Skeleton"),
    ]
    .into_iter()
    .map(|(c, s)| (c.to_string(), s.to_string(), (n / 4) as u64))
    .collect();
    assert_eq!(channels, expected);
}

#[test]
fn play_of_a_missing_bad_or_empty_file_is_a_one_line_error() {
    let (prefix, _graph) = support::graph("gtrb");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, "not an mcap file").unwrap();
    let empty = dir.path().join("empty.mcap");
    McapWriter::create(&empty).unwrap().finish().unwrap();
    let missing = dir.path().join("missing.mcap");
    for (path, says) in [
        (&missing, "cannot open"),
        (&bad, "as MCAP"),
        (&empty, "holds no messages"),
    ] {
        let name = path.file_name().unwrap().to_str().unwrap();
        assert_one_line_error(
            &prefix,
            &["play", "--input", path.to_str().unwrap()],
            &[name, says],
        );
    }
    assert_one_line_error(
        &prefix,
        &[
            "record",
            "--output",
            dir.path().join("no/such/dir.mcap").to_str().unwrap(),
        ],
        &["cannot create", "dir.mcap"],
    );
}

/// A 64x48 BGR frame: green on the left half, red on the right (the gloves' colours).
fn glove_frame() -> (gesticulate_runtime::msg::CameraHeader, Vec<u8>) {
    use gesticulate_runtime::msg::{CameraHeader, Intrinsics, PixelFormat};
    let (width, height) = (64u32, 48u32);
    let mut bgr = Vec::with_capacity((width * height * 3) as usize);
    for _ in 0..height {
        for x in 0..width {
            bgr.extend_from_slice(if x < width / 2 {
                &[0, 200, 0]
            } else {
                &[0, 0, 200]
            });
        }
    }
    let header = CameraHeader {
        header: Header::default(),
        width,
        height,
        stride: width * 3,
        pixel_format: PixelFormat::Bgr8 as u32,
        intrinsics: Intrinsics::from_fov(width, height, 1.2),
    };
    (header, bgr)
}

#[test]
fn camera_frames_recorded_as_jpeg_play_back_as_frames() {
    use gesticulate_runtime::json::{compressed_image_json, parse_compressed_image};
    use gesticulate_runtime::tools::{decode_jpeg, encode_jpeg};
    let (prefix, _graph) = support::graph("gtrc");
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("camera.mcap");
    let (header, bgr) = glove_frame();
    let jpeg = encode_jpeg(&header, &bgr, 95).unwrap();
    let mut w = McapWriter::create(&source).unwrap();
    let channel = w
        .add_channel(
            services::CAMERA,
            gesticulate_runtime::json::COMPRESSED_IMAGE_SCHEMA_NAME,
            &gesticulate_runtime::json::compressed_image_schema(),
        )
        .unwrap();
    let frames = 15u64;
    for i in 0..frames {
        let t = 1_000_000_000 + i * 40_000_000;
        let json = compressed_image_json(t, &jpeg, &header.intrinsics);
        w.write_json(channel, t, t, &json).unwrap();
    }
    w.finish().unwrap();

    // play decodes the JPEG and publishes BGR frames; a recorder takes them again.
    let played = dir.path().join("played.mcap");
    let recorder = Recorder::start(&prefix, &played, &["camera", "--jpeg-quality", "95"]);
    play(&prefix, &source);
    recorder.stop();
    let got: Vec<RecordedMessage> = read_messages(&played)
        .unwrap()
        .into_iter()
        .filter(|m| m.channel == services::CAMERA)
        .collect();
    // Camera frames are newest-only: a slow recorder may skip one, never most.
    assert!(
        got.len() as u64 >= frames / 2,
        "{} of {frames} frames came back",
        got.len()
    );
    for m in &got {
        let image = parse_compressed_image(&m.json).unwrap();
        assert_eq!(image.intrinsics, Some(header.intrinsics), "intrinsics kept");
        let (h, pixels) = decode_jpeg(&image.jpeg, image.intrinsics).unwrap();
        assert_eq!((h.width, h.height, h.stride), (64, 48, 64 * 3));
        let at = |x: usize, y: usize| &pixels[(y * 64 + x) * 3..(y * 64 + x) * 3 + 3];
        let (left, right) = (at(10, 24), at(54, 24));
        assert!(left[1] > 150 && left[2] < 60, "green on the left: {left:?}");
        assert!(
            right[2] > 150 && right[1] < 60,
            "red on the right: {right:?}"
        );
    }
}
