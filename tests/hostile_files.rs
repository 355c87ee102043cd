//! Hostile and corrupt files against the commands that read them: each is refused with
//! one line naming the file (and the line or byte), a non-zero exit, no panic, no abort.

mod support;

use std::path::Path;

use gesticulate_generator::onnx::export_model;
use gesticulate_generator::train::{Gan, TrainConfig};
use gesticulate_runtime::mcap_io::McapWriter;
use gesticulate_runtime::{services, Pose, UNIT_VALUES};
use prost::Message;
use support::{assert_one_line_error, gesticulate};

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A tiny trained-for-nothing generator and its export, for models to break.
fn tiny_gan() -> Gan {
    let units: Vec<f32> = (0..4 * UNIT_VALUES)
        .map(|i| (i % 50) as f32 / 50.0)
        .collect();
    Gan::new(
        TrainConfig {
            generator_hidden: vec![8],
            discriminator_hidden: vec![8],
            ..TrainConfig::default()
        },
        &units,
    )
}

#[test]
fn an_mcap_record_length_past_the_file_names_the_byte() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.mcap");
    let mut w = McapWriter::create(&path).unwrap();
    w.write_message(services::POSE.name, &Pose::default(), 1)
        .unwrap();
    w.finish().unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    // The header record's length (after the 8 magic bytes and its opcode).
    bytes[9..17].copy_from_slice(&(1u64 << 40).to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let out = dir.path().join("o.csv");
    assert_one_line_error(
        "hostile_",
        &["import", "--input", p(&path), "--output", p(&out)],
        &["huge.mcap", "at byte 8", "1099511627776"],
    );
}

#[test]
fn a_model_with_a_node_removed_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let gan = tiny_gan();
    let mut model = export_model(&gan.generator, &gan.normaliser, &[]);
    model.graph.as_mut().unwrap().node.pop();
    let path = dir.path().join("cut.onnx");
    std::fs::write(&path, model.encode_to_vec()).unwrap();
    let out = dir.path().join("u.npy");
    assert_one_line_error(
        "hostile_",
        &["generate", "--model", p(&path), "--output", p(&out)],
        &["cut.onnx", "graph output `units`"],
    );
}

#[test]
fn a_model_with_a_nan_scale_is_refused_at_load() {
    let dir = tempfile::tempdir().unwrap();
    let mut gan = tiny_gan();
    gan.normaliser.scale[3] = f32::NAN;
    let model = export_model(&gan.generator, &gan.normaliser, &[]);
    let path = dir.path().join("nan.onnx");
    std::fs::write(&path, model.encode_to_vec()).unwrap();
    let out = dir.path().join("u.npy");
    assert_one_line_error(
        "hostile_",
        &["generate", "--model", p(&path), "--output", p(&out)],
        &["nan.onnx", "NaN", "not a finite joint value"],
    );
    assert!(!out.exists(), "no units written");
}

#[test]
fn kinect_times_of_u64_max_on_half_the_lines_are_refused_by_line() {
    let dir = tempfile::tempdir().unwrap();
    let sample = include_str!("../data/laban-Ges02_balancinghands.csv");
    let lines: Vec<String> = sample
        .lines()
        .take(20)
        .enumerate()
        .map(|(i, l)| match i % 2 {
            1 => format!("18446744073709551615{}", &l[l.find(',').unwrap()..]),
            _ => l.to_string(),
        })
        .collect();
    let path = dir.path().join("times.csv");
    std::fs::write(&path, lines.join("\n")).unwrap();
    let out = dir.path().join("u.npy");
    assert_one_line_error(
        "hostile_",
        &["dataset", "--input", p(&path), "--output", p(&out)],
        &["times.csv:2:", "longer than any recording"],
    );
    // Times that go backwards, and a file of one repeated line.
    let backwards: Vec<&str> = sample
        .lines()
        .take(5)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    std::fs::write(&path, backwards.join("\n")).unwrap();
    assert_one_line_error(
        "hostile_",
        &["import", "--input", p(&path), "--output", p(&out)],
        &["times.csv:2:", "does not come after"],
    );
}

#[test]
fn units_near_f32_max_and_trailing_bytes_are_refused_by_train() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.npy");
    let data = vec![f32::MAX / 4.0; 4 * UNIT_VALUES];
    gesticulate_generator::npy::write(&path, &[4, 4, 14], &data).unwrap();
    let out = dir.path().join("m.onnx");
    assert_one_line_error(
        "hostile_",
        &[
            "train",
            "--input",
            p(&path),
            "--output",
            p(&out),
            "--epochs",
            "1",
        ],
        &["huge.npy", "unit 0", "not a joint value"],
    );
    assert!(!out.exists());
    let mut bytes = gesticulate_generator::npy::encode(&[4, 4, 14], &vec![0.1; 4 * UNIT_VALUES]);
    bytes.extend_from_slice(&[0; 100 * 1024]);
    let path = dir.path().join("trailing.npy");
    std::fs::write(&path, bytes).unwrap();
    assert_one_line_error(
        "hostile_",
        &[
            "train",
            "--input",
            p(&path),
            "--output",
            p(&out),
            "--epochs",
            "1",
        ],
        &["trailing.npy", "102400 more"],
    );
}

#[test]
fn a_missing_file_is_said_once_and_a_bom_is_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.npy");
    let out = dir.path().join("m.onnx");
    let output = gesticulate(
        "hostile_",
        &["train", "--input", p(&missing), "--output", p(&out)],
    )
    .output()
    .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert_eq!(stderr.matches("No such file").count(), 1, "{stderr}");

    let sample = include_str!("../data/laban-Ges02_balancinghands.csv");
    let text: Vec<&str> = sample.lines().take(5).collect();
    let path = dir.path().join("bom.csv");
    std::fs::write(&path, format!("\u{feff}{}\n", text.join("\n"))).unwrap();
    let csv = dir.path().join("bom-out.csv");
    let status = gesticulate(
        "hostile_",
        &["import", "--input", p(&path), "--output", p(&csv)],
    )
    .status()
    .unwrap();
    assert!(status.success());
}
