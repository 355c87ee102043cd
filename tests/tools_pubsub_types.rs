//! A publisher and a subscriber of each pub/sub message type in separate processes: this
//! test process publishes through the bus API, `gesticulate echo` subscribes and prints.
//! Also: bad service names are one-line errors.

mod support;

use std::process::Stdio;
use std::time::{Duration, Instant};

use gesticulate_runtime::bus::Bus;
use gesticulate_runtime::json::JsonMessage;
use gesticulate_runtime::mcap_io::read_messages;
use gesticulate_runtime::msg::{
    CameraHeader, Hands, Header, Intrinsics, PixelFormat, Pose, RobotCommand, RobotEventKind,
    Skeleton,
};
use gesticulate_runtime::services;
use gesticulate_runtime::skeleton::SkeletonJoint;
use serde_json::Value;
use support::{lines_of, Recorder, StopOnDrop, PATIENCE};

/// Messages each echo must print.
const COUNT: usize = 5;

fn assert_one_line_error(args: &[&str], expected: &[&str]) {
    let (prefix, _graph) = support::graph("gtpserr");
    support::assert_one_line_error(&prefix, args, expected);
}

/// `gesticulate echo SERVICE --count COUNT`, its stdout lines arriving on a channel.
fn spawn_echo(prefix: &str, service: &str) -> (StopOnDrop, crossbeam_channel::Receiver<String>) {
    let count = COUNT.to_string();
    let mut child = StopOnDrop::new(
        support::gesticulate(prefix, &["echo", service, "--count", &count])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start gesticulate echo"),
    );
    let lines = lines_of(child.child().stdout.take().unwrap());
    (child, lines)
}

/// Publishes message `i` (i = 0, 1, …) every 20 ms until echo has printed COUNT lines and
/// exited (messages sent before its subscriber connected are lost, as on any bus), then
/// returns the lines as JSON.
fn echo_while_publishing(prefix: &str, service: &str, mut publish: impl FnMut(u64)) -> Vec<Value> {
    let (mut child, lines) = spawn_echo(prefix, service);
    let deadline = Instant::now() + PATIENCE;
    let mut got = Vec::new();
    let mut i = 0;
    loop {
        got.extend(lines.try_iter());
        if let Some(status) = child.child().try_wait().unwrap() {
            assert!(status.success(), "echo {service} failed: {status}");
            break;
        }
        assert!(
            Instant::now() < deadline,
            "echo {service} printed only {got:?}"
        );
        publish(i);
        i += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    // The reader thread ends at EOF: collect what is left.
    got.extend(lines.iter());
    assert_eq!(got.len(), COUNT, "{got:?}");
    got.iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

/// The values of `key` in successive echoed messages are successive integers: nothing
/// lost, nothing reordered.
fn assert_consecutive(values: &[u64]) {
    assert_eq!(values.len(), COUNT);
    for w in values.windows(2) {
        assert_eq!(w[1], w[0] + 1, "{values:?}");
    }
}

fn header(capture_ns: u64) -> Header {
    Header {
        seq: 0,
        capture_ns,
        publish_ns: 0,
    }
}

#[test]
fn skeleton_reaches_echo_in_another_process() {
    let (prefix, _graph) = support::graph("gtpss");
    let bus = Bus::on_graph(&prefix, "test_skeleton").unwrap();
    let mut publisher = bus.publisher(&services::SKELETON).unwrap();
    let got = echo_while_publishing(&prefix, "gesticulate/skeleton", |i| {
        let mut s = Skeleton::untracked();
        s.header = header(1_000 + i);
        s.tracked = 1;
        s.set_joint(SkeletonJoint::LeftElbow, Some([2.0, 0.25, i as f32]), 1.0);
        publisher.publish(s).unwrap();
    });
    let z: Vec<u64> = got
        .iter()
        .map(|v| v["joints"]["left_elbow"]["position"][2].as_f64().unwrap() as u64)
        .collect();
    assert_consecutive(&z);
    for v in &got {
        let s = Skeleton::from_json(v).unwrap();
        // The capture time travels unchanged; the head was never tracked.
        assert_eq!(
            s.header.capture_ns,
            1_000 + s.position[SkeletonJoint::LeftElbow.index()][2] as u64
        );
        assert!(s.joint(SkeletonJoint::Head).is_none());
        assert_eq!(v["joints"]["head"]["position"][0], Value::Null);
    }
}

#[test]
fn hands_reach_echo_in_another_process() {
    let (prefix, _graph) = support::graph("gtpsh");
    let bus = Bus::on_graph(&prefix, "test_hands").unwrap();
    let mut publisher = bus.publisher(&services::HANDS).unwrap();
    let got = echo_while_publishing(&prefix, "hands", |i| {
        let mut h = Hands {
            header: header(7),
            ..Default::default()
        };
        h.hands[0].pixel_count = i as u32;
        h.hands[0].confidence = 0.75;
        publisher.publish(h).unwrap();
    });
    let counts: Vec<u64> = got
        .iter()
        .map(|v| v["left"]["pixel_count"].as_u64().unwrap())
        .collect();
    assert_consecutive(&counts);
    assert!(got
        .iter()
        .all(|v| Hands::from_json(v).unwrap().hands[0].confidence == 0.75));
}

#[test]
fn poses_reach_echo_in_another_process() {
    let (prefix, _graph) = support::graph("gtpsp");
    let bus = Bus::on_graph(&prefix, "test_pose").unwrap();
    let mut publisher = bus.publisher(&services::POSE).unwrap();
    let got = echo_while_publishing(&prefix, "gesticulate/pose", |i| {
        let mut p = Pose {
            header: header(9),
            joints: gesticulate_runtime::pepper::REST_POSE,
        };
        p.joints[0] = i as f32;
        publisher.publish(p).unwrap();
    });
    let yaws: Vec<u64> = got
        .iter()
        .map(|v| v["joints"]["HeadYaw"].as_f64().unwrap() as u64)
        .collect();
    assert_consecutive(&yaws);
    for v in &got {
        assert_eq!(
            Pose::from_json(v).unwrap().joints[1..],
            gesticulate_runtime::pepper::REST_POSE[1..]
        );
    }
}

#[test]
fn robot_commands_reach_echo_in_another_process() {
    let (prefix, _graph) = support::graph("gtpsr");
    let bus = Bus::on_graph(&prefix, "test_robot").unwrap();
    let mut publisher = bus.publisher(&services::ROBOT).unwrap();
    let got = echo_while_publishing(&prefix, "robot", |i| {
        publisher
            .publish(RobotCommand {
                header: header(11),
                send_ns: 12,
                utterance_id: i,
                joints: gesticulate_runtime::pepper::REST_POSE,
                clamped: 0,
                kind: RobotEventKind::UtteranceStarted as u8,
                status: 0,
                _pad: [0; 2],
            })
            .unwrap();
    });
    let ids: Vec<u64> = got
        .iter()
        .map(|v| v["utterance_id"].as_u64().unwrap())
        .collect();
    assert_consecutive(&ids);
    assert!(got.iter().all(|v| v["kind"] == "utterance_started"));
}

const WIDTH: u32 = 64;
const HEIGHT: u32 = 48;

/// Publishes frame `i`: grey level `i`, captured at `100 + i`.
fn publish_frame(frames: &mut gesticulate_runtime::bus::FramePublisher, i: u64) {
    let h = CameraHeader {
        header: header(100 + i),
        width: WIDTH,
        height: HEIGHT,
        stride: WIDTH * 3,
        pixel_format: PixelFormat::Bgr8 as u32,
        intrinsics: Intrinsics::from_fov(WIDTH, HEIGHT, 1.0),
    };
    frames
        .publish(h, |bytes| {
            bytes.fill(i as u8);
            Ok(())
        })
        .unwrap();
}

/// Both camera readers in one test (one graph, one frame publisher): echo prints the
/// header, the recorder writes JPEG in Foxglove's CompressedImage form.
#[test]
fn camera_frames_reach_echo_as_their_header_and_the_recorder_as_jpeg() {
    let (prefix, _graph) = support::graph("gtpsc");
    let dir = tempfile::tempdir().unwrap();
    let output = dir.path().join("camera.mcap");
    let recorder = Recorder::start(&prefix, &output, &["--camera", "camera"]);
    let bus = Bus::on_graph(&prefix, "test_camera").unwrap();
    let mut frames = bus.frame_publisher((WIDTH * HEIGHT * 3) as usize).unwrap();
    // Camera frames are newest-only: a slow reader may skip some, so echo's lines are
    // increasing, not necessarily consecutive.
    let got = echo_while_publishing(&prefix, "camera", |i| publish_frame(&mut frames, i));
    recorder.stop();
    let images = read_messages(&output).unwrap();
    // At least the newest frame is still buffered when the recorder stops.
    assert!(!images.is_empty());
    let mut last = 0;
    for m in &images {
        assert_eq!(m.channel, services::CAMERA);
        assert_eq!(m.schema_name, "foxglove.CompressedImage");
        assert_eq!(m.json["format"], "jpeg");
        assert_eq!(m.json["frame_id"], "camera");
        assert!(
            m.json["data"].as_str().unwrap().starts_with("/9j/"),
            "JPEG magic"
        );
        // Stamped with the capture time: 100 + i ns.
        assert_eq!(m.json["timestamp"]["sec"], 0);
        let nsec = m.json["timestamp"]["nsec"].as_u64().unwrap();
        assert!(nsec >= 100 && nsec > last, "{nsec} after {last}");
        last = nsec;
    }
    let captures: Vec<u64> = got
        .iter()
        .map(|v| CameraHeader::from_json(v).unwrap().header.capture_ns)
        .collect();
    assert!(captures.windows(2).all(|w| w[1] > w[0]), "{captures:?}");
    for v in &got {
        assert_eq!(v["width"], 64);
        assert_eq!(v["pixel_format"], "bgr8");
        assert!(v.get("data").is_none(), "echo prints the header only");
    }
}

#[test]
fn echo_of_an_unknown_service_lists_the_known_ones() {
    assert_one_line_error(
        &["echo", "gesticulate/nope"],
        &[
            "unknown service `gesticulate/nope`",
            "gesticulate/skeleton",
            "gesticulate/robot",
        ],
    );
    assert_one_line_error(&["echo", "gesticulate/units"], &["request/response"]);
    assert_one_line_error(&["stats", "nope", "--duration", "1"], &["unknown service"]);
}

#[test]
fn a_service_name_too_long_is_a_one_line_error() {
    let long = format!("gesticulate/{}", "x".repeat(400));
    assert_one_line_error(&["echo", &long], &["invalid service name", "longer than"]);
    assert_one_line_error(
        &["record", "--output", "/dev/null", &long],
        &["longer than"],
    );
}
