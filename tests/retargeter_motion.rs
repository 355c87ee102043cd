//! What reaches the robot from the real recordings in `../shared/data/` is the person's
//! motion: the Krajjat talk imported and retargeted with defaults, by the binary, moves
//! every arm joint at most half its URDF speed at the 99th percentile and keeps the
//! gestures (`gesticulate_retargeter::quality`'s bars); what the sensor saw of the hands
//! goes with the file, and a hands file of other frames is refused by name.

mod support;

use std::path::Path;
use std::process::Command;

use gesticulate_publishers::recording::load_recording;
use gesticulate_retargeter::{quality, retarget_frames, RetargetConfig};
use gesticulate_runtime::csv::read_pose_csv;

use support::{shared, BIN};

fn run(args: &[&std::ffi::OsStr]) -> std::process::Output {
    let out = Command::new(BIN).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "gesticulate {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn the_talk_retargeted_with_defaults_is_clean_and_keeps_its_gestures() {
    let talk = shared("data/kinect-v2/krajjat/sequence_ainhoa_trimmed.tsv");
    if !talk.exists() {
        eprintln!("no {}: skipped", talk.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let skeletons = dir.path().join("talk.csv");
    let poses = dir.path().join("poses.csv");
    run(&[
        "import".as_ref(),
        "--input".as_ref(),
        talk.as_os_str(),
        "--output".as_ref(),
        skeletons.as_os_str(),
    ]);
    // The talk has no hand joints: its hands file says so, every row unseen.
    let hands = std::fs::read_to_string(dir.path().join("talk.hands.csv")).unwrap();
    let rows: Vec<&str> = hands.lines().skip(1).collect();
    assert!(rows.len() > 1000, "{}", rows.len());
    assert!(rows
        .iter()
        .all(|r| r.split(',').nth(2) == Some("0") && r.split(',').nth(6) == Some("0")));
    run(&[
        "retarget".as_ref(),
        "--input".as_ref(),
        skeletons.as_os_str(),
        "--output".as_ref(),
        poses.as_os_str(),
    ]);

    let output: Vec<_> = read_pose_csv(&poses)
        .unwrap()
        .into_iter()
        .map(|p| (p.t, p.joints))
        .collect();
    let frames = load_recording(&skeletons, None).unwrap();
    let mut raw = RetargetConfig::default();
    raw.smoothing.enabled = false;
    let person = retarget_frames(frames.iter().map(|f| (f.t, &f.skeleton)), &[], raw);
    let report = quality::compare(&output, &person).unwrap();
    eprintln!("{report}");
    assert!(report.passes(), "{report}");
    // The report command prints the same verdict.
    let printed = run(&[
        "retarget".as_ref(),
        "--input".as_ref(),
        skeletons.as_os_str(),
        "--report".as_ref(),
    ]);
    let printed = String::from_utf8_lossy(&printed.stdout);
    assert!(printed.contains("overall: ok"), "{printed}");
    assert!(printed.contains("LElbowRoll"), "{printed}");
}

#[test]
fn a_hands_file_of_other_frames_is_an_error_naming_it() {
    let wave = shared("data/kinect-v2/laban/Ges01_wavehand.csv");
    if !wave.exists() {
        eprintln!("no {}: skipped", wave.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let skeletons = dir.path().join("wave.csv");
    run(&[
        "import".as_ref(),
        "--input".as_ref(),
        wave.as_os_str(),
        "--output".as_ref(),
        skeletons.as_os_str(),
    ]);
    let beside = dir.path().join("wave.hands.csv");
    let hands = std::fs::read_to_string(&beside).unwrap();
    // The wave's hand joints are seen in most frames.
    let seen = hands
        .lines()
        .skip(1)
        .filter(|r| r.split(',').nth(2) != Some("0"))
        .count();
    assert!(seen > 50, "{seen} frames with the left hand seen");

    // Shift every time by 0.01 s: rows that fall between the frames.
    let mut shifted = String::new();
    for (i, line) in hands.lines().enumerate() {
        if i == 0 {
            shifted.push_str(line);
        } else {
            let (t, rest) = line.split_once(',').unwrap();
            shifted.push_str(&format!("{},{rest}", t.parse::<f64>().unwrap() + 0.01));
        }
        shifted.push('\n');
    }
    let other = dir.path().join("other.hands.csv");
    std::fs::write(&other, &shifted).unwrap();
    // `retarget` of the skeletons (with `hands` as `--hands`, if any) fails; its stderr.
    let refused = |hands: Option<&Path>| {
        let mut retarget = Command::new(BIN);
        retarget
            .args(["retarget", "--input"])
            .arg(&skeletons)
            .arg("--output")
            .arg(dir.path().join("p.csv"));
        if let Some(hands) = hands {
            retarget.arg("--hands").arg(hands);
        }
        let out = retarget.output().unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let stderr = refused(Some(&other));
    assert!(
        stderr.contains("other.hands.csv:2:") && stderr.contains("matches no skeleton frame"),
        "{stderr}"
    );
    // The same file beside the skeletons (as a stale import would leave it) too.
    std::fs::write(&beside, &shifted).unwrap();
    let stderr = refused(None);
    assert!(stderr.contains("wave.hands.csv:2:"), "{stderr}");
}
