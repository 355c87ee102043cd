//! `gesticulate dataset` on a small pose CSV: the shape of the units file, the split
//! into training and held-out units, and the sidecar.

use std::path::{Path, PathBuf};
use std::process::Command;

use gesticulate_publishers::csv::SkeletonFrame;
use gesticulate_publishers::recording::load_recording;
use gesticulate_retargeter::{RetargetConfig, Retargeter};
use gesticulate_runtime::mcap_io::McapWriter;
use gesticulate_runtime::pepper::{PepperJoint, PEPPER_JOINTS};
use gesticulate_runtime::{services, Header, Pose};

const EXE: &str = env!("CARGO_BIN_EXE_gesticulate");

#[test]
fn dataset_shape_and_split_on_a_small_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("poses.csv");
    // 10 s at 30 Hz, with 0.5 s untracked (NaN) from 2 s.
    let mut csv = gesticulate_runtime::csv::pose_csv_header();
    csv.push('\n');
    for i in 0..=300 {
        let t = i as f64 / 30.0;
        let values: Vec<String> = (0..PEPPER_JOINTS)
            .map(|j| {
                if (2.0..2.5).contains(&t) {
                    "nan".to_string()
                } else {
                    format!("{:.5}", 0.1 * (t + j as f64).sin())
                }
            })
            .collect();
        csv.push_str(&format!("{t:.5},{}\n", values.join(",")));
    }
    std::fs::write(&input, csv).unwrap();
    let output = dir.path().join("units.npy");
    let status = Command::new(EXE)
        .args(["dataset", "--input"])
        .arg(&input)
        .arg("--output")
        .arg(&output)
        .args(["--stride", "4", "--holdout-fraction", "0.2", "--mirror"])
        .status()
        .unwrap();
    assert!(status.success());

    let train = gesticulate_generator::npy::read(&output).unwrap();
    let holdout = gesticulate_generator::npy::read(&dir.path().join("units-holdout.npy")).unwrap();
    assert_eq!(&train.shape[1..], &[4, 14]);
    assert_eq!(&holdout.shape[1..], &[4, 14]);
    // Tracked stretches 0-2 s and 2.5-8 s train, 8-10 s held out, at 15 Hz, stride 4,
    // doubled by mirroring: (30 poses -> 7) + (83 -> 20) train, (31 -> 7) held out.
    assert_eq!(train.shape[0], 2 * (7 + 20));
    assert_eq!(holdout.shape[0], 2 * 7);

    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("units.json")).unwrap())
            .unwrap();
    assert_eq!(sidecar["split"], "train");
    assert_eq!(sidecar["companion"], "units-holdout.npy");
    assert_eq!(sidecar["pose_rate"], 15.0);
    assert_eq!(sidecar["stride"], 4);
    assert_eq!(sidecar["counts"]["train"], 54);
    assert_eq!(sidecar["counts"]["holdout"], 14);
    assert_eq!(sidecar["sources"][0]["segments"], 2);
    assert_eq!(sidecar["shape"][0], 54);
}

fn dataset(input: &Path, output: &Path) {
    let status = Command::new(EXE)
        .args(["dataset", "--input"])
        .arg(input)
        .arg("--output")
        .arg(output)
        .status()
        .unwrap();
    assert!(status.success(), "dataset of {}", input.display());
}

/// What `gesticulate record` writes: the recording's skeletons, and the retargeted poses
/// when `poses` is set, with capture times from the recording's.
fn write_mcap(path: &Path, frames: &[SkeletonFrame], poses: bool) {
    let mut retargeter = Retargeter::new(RetargetConfig::default());
    let mut w = McapWriter::create(path).unwrap();
    for (k, f) in frames.iter().enumerate() {
        let header = Header {
            seq: k as u64,
            capture_ns: 1_000_000_000 + (f.t * 1e9).round() as u64,
            publish_ns: 0,
        };
        let mut skeleton = f.skeleton;
        skeleton.header = header;
        w.write_message(services::SKELETON.name, &skeleton, header.capture_ns)
            .unwrap();
        if poses {
            let pose = Pose {
                header,
                joints: retargeter.retarget(&f.skeleton, None),
            };
            w.write_message(services::POSE.name, &pose, header.capture_ns)
                .unwrap();
        }
    }
    w.finish().unwrap();
}

#[test]
fn an_mcap_recording_makes_the_same_units_as_its_source() {
    let dir = tempfile::tempdir().unwrap();
    let csv = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/laban-Ges02_balancinghands.csv");
    let frames = load_recording(&csv, None).unwrap();
    dataset(&csv, &dir.path().join("from-csv.npy"));
    let expected = gesticulate_generator::npy::read(&dir.path().join("from-csv.npy")).unwrap();
    assert!(expected.shape[0] > 10, "{:?}", expected.shape);

    // Skeletons only: retargeted on the way, as the CSV was.
    let skeletons = dir.path().join("skeletons.mcap");
    write_mcap(&skeletons, &frames, false);
    dataset(&skeletons, &dir.path().join("from-skeletons.npy"));
    let got = gesticulate_generator::npy::read(&dir.path().join("from-skeletons.npy")).unwrap();
    assert_eq!(got.shape, expected.shape);

    // With its poses: taken as they are.
    let with_poses = dir.path().join("poses.mcap");
    write_mcap(&with_poses, &frames, true);
    dataset(&with_poses, &dir.path().join("from-poses.npy"));
    let got = gesticulate_generator::npy::read(&dir.path().join("from-poses.npy")).unwrap();
    assert_eq!(got.shape, expected.shape);
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("from-poses.json")).unwrap())
            .unwrap();
    assert_eq!(sidecar["sources"][0]["format"], "mcap-pose");
}

/// Units of `inputs` (Kinect recordings) by `gesticulate dataset`, with its sidecar.
fn units_of(inputs: &[PathBuf], dir: &Path, name: &str) -> (Vec<f32>, serde_json::Value) {
    let output = dir.join(format!("{name}.npy"));
    let mut command = Command::new(EXE);
    command.arg("dataset");
    for input in inputs {
        command.arg("--input").arg(input);
    }
    let status = command.arg("--output").arg(&output).status().unwrap();
    assert!(status.success(), "dataset of {inputs:?}");
    let units = gesticulate_generator::npy::read(&output).unwrap();
    let sidecar =
        serde_json::from_str(&std::fs::read_to_string(output.with_extension("json")).unwrap())
            .unwrap();
    (units.data, sidecar)
}

fn joint_values(units: &[f32], joint: PepperJoint) -> Vec<f32> {
    units
        .chunks(PEPPER_JOINTS)
        .map(|pose| pose[joint.index()])
        .collect()
}

#[test]
fn laban_units_turn_their_wrists_and_the_talk_leaves_them_unobserved() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/kinect-v2");
    let talk = data.join("krajjat/sequence_ainhoa_trimmed.tsv");
    let laban: Vec<_> = std::fs::read_dir(data.join("laban"))
        .map(|d| {
            let mut v: Vec<_> = d
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "csv"))
                .collect();
            v.sort();
            v
        })
        .unwrap_or_default();
    if laban.is_empty() || !talk.exists() {
        eprintln!("no recordings at {}: skipped", data.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // The six gestures together (in one of them a hand only hangs while the other waves).
    let (units, sidecar) = units_of(&laban, dir.path(), "laban");
    assert!(!units.is_empty());
    for wrist in [PepperJoint::LWristYaw, PepperJoint::RWristYaw] {
        let observed: Vec<f64> = joint_values(&units, wrist)
            .into_iter()
            .filter(|v| !v.is_nan())
            .map(f64::from)
            .collect();
        assert!(!observed.is_empty(), "{} never observed", wrist.name());
        let mean = observed.iter().sum::<f64>() / observed.len() as f64;
        let std = (observed.iter().map(|v| (v - mean).powi(2)).sum::<f64>()
            / observed.len() as f64)
            .sqrt();
        assert!(std >= 0.1, "{} std {std}", wrist.name());
    }
    // No Kinect gives a head orientation: HeadYaw is NaN, and the sidecar says so.
    assert!(joint_values(&units, PepperJoint::HeadYaw)
        .iter()
        .all(|v| v.is_nan()));
    for k in 0..laban.len() {
        assert_eq!(
            sidecar["sources"][k]["unobserved_joints"],
            serde_json::json!(["HeadYaw"])
        );
    }
    let (units, sidecar) = units_of(std::slice::from_ref(&talk), dir.path(), "talk");
    assert!(units.len() > 100 * PEPPER_JOINTS);
    for wrist in [PepperJoint::LWristYaw, PepperJoint::RWristYaw] {
        assert!(
            joint_values(&units, wrist).iter().all(|v| v.is_nan()),
            "{}: never 0",
            wrist.name()
        );
    }
    assert_eq!(
        sidecar["sources"][0]["unobserved_joints"],
        serde_json::json!(["HeadYaw", "LWristYaw", "RWristYaw"])
    );
    // The other joints are observed: finite everywhere.
    assert!(joint_values(&units, PepperJoint::LShoulderPitch)
        .iter()
        .all(|v| v.is_finite()));

    // Training reads the unobserved joints as missing stand-ins, and says so.
    let out = Command::new(EXE)
        .args(["train", "--epochs", "1", "--input"])
        .arg(dir.path().join("talk.npy"))
        .arg("--output")
        .arg(dir.path().join("talk.onnx"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("did not observe") && stderr.contains("LWristYaw"),
        "{stderr}"
    );
}
