//! `gesticulate retarget` offline and `gesticulate hands --calibrate`, run as the binary.

mod support;

use std::process::Command;

use support::{shared, BIN};

#[test]
fn retarget_offline_writes_a_pose_csv_and_is_seeded() {
    let input = shared("data/kinect-v2/laban/Ges01_wavehand.csv");
    if !input.exists() {
        eprintln!("no {}: skipped", input.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let status = Command::new(BIN)
            .args(["retarget", "--input"])
            .arg(&input)
            .arg("--output")
            .arg(&out)
            .args(extra)
            .status()
            .unwrap();
        assert!(status.success(), "{name}");
        std::fs::read_to_string(out).unwrap()
    };
    let a = run("a.csv", &["--seed", "3"]);
    let b = run("b.csv", &["--seed", "3"]);
    let c = run("c.csv", &["--seed", "4", "--method", "paper"]);
    assert_eq!(a, b, "same seed, same file");
    assert_ne!(a, c);
    let mut lines = a.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("t,HeadYaw,HeadPitch,LShoulderPitch"),
        "{header}"
    );
    let rows: Vec<&str> = lines.collect();
    assert!(rows.len() > 100, "{} rows", rows.len());
    for r in &rows {
        assert_eq!(r.split(',').count(), 15);
        assert!(!r.to_lowercase().contains("nan"), "{r}");
    }
}

#[test]
fn retarget_mirror_moves_the_robots_left_with_the_persons_right() {
    use gesticulate_runtime::pepper::{mirror_pose, PepperJoint, PEPPER_JOINTS};
    let input = shared("data/kinect-v2/laban/Ges01_wavehand.csv");
    if !input.exists() {
        eprintln!("no {}: skipped", input.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let status = Command::new(BIN)
            .args(["retarget", "--input"])
            .arg(&input)
            .arg("--output")
            .arg(&out)
            .args(extra)
            .status()
            .unwrap();
        assert!(status.success(), "{name}");
        let text = std::fs::read_to_string(out).unwrap();
        text.lines()
            .skip(1)
            .map(|l| {
                let v: Vec<f32> = l.split(',').skip(1).map(|c| c.parse().unwrap()).collect();
                <[f32; PEPPER_JOINTS]>::try_from(v).unwrap()
            })
            .collect::<Vec<_>>()
    };
    let same = run("same.csv", &[]);
    let mirrored = run("mirror.csv", &["--mirror"]);
    assert_eq!(same.len(), mirrored.len());
    let mut differs = false;
    for (a, b) in same.iter().zip(&mirrored) {
        let want = mirror_pose(a);
        for j in PepperJoint::ALL {
            // The finger opening is a random draw per hand, not mirrored.
            if matches!(j, PepperJoint::LHand | PepperJoint::RHand) {
                continue;
            }
            assert!(
                (b[j.index()] - want[j.index()]).abs() < 2e-3,
                "{}: {} vs {}",
                j.name(),
                b[j.index()],
                want[j.index()]
            );
        }
        differs |=
            (a[PepperJoint::LShoulderPitch.index()] - b[PepperJoint::LShoulderPitch.index()]).abs()
                > 0.2;
    }
    assert!(differs, "the waving arm moves the other side of the robot");
}

#[test]
fn retarget_config_errors_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[retarget]\narm_methd = \"paper\"\n").unwrap();
    let input = dir.path().join("in.csv");
    std::fs::write(&input, "").unwrap();
    let out = Command::new(BIN)
        .args(["retarget", "--config"])
        .arg(&cfg)
        .arg("--input")
        .arg(&input)
        .arg("--output")
        .arg(dir.path().join("o.csv"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("arm_methd"), "{err}");
}

#[test]
fn hands_calibrate_writes_the_masks() {
    let input = shared("data/images/camera.png");
    if !input.exists() {
        eprintln!("no {}: skipped", input.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("masks.png");
    let o = Command::new(BIN)
        .args(["hands", "--calibrate", "--input"])
        .arg(&input)
        .arg("--output")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("palm (green)"));
    assert!(std::fs::metadata(&out).unwrap().len() > 1000);
    let missing = Command::new(BIN)
        .args([
            "hands",
            "--calibrate",
            "--input",
            "/nonexistent.png",
            "--output",
        ])
        .arg(dir.path().join("x.png"))
        .output()
        .unwrap();
    assert!(!missing.status.success());
}
