//! `gesticulate eval-speech` through the binary: one short sentence, the shipped model,
//! a row for each plan and the JSON beside the table.

use std::process::Command;

const EXE: &str = env!("CARGO_BIN_EXE_gesticulate");

fn espeak_ng_present() -> bool {
    Command::new("espeak-ng")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn one_sentence_gives_a_row_for_each_plan_and_its_json() {
    if !espeak_ng_present() {
        eprintln!("skipped: espeak-ng is not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("speech.json");
    let out = Command::new(EXE)
        .args([
            "eval-speech",
            "--text",
            "Hello, I am Pepper, and I like to talk.",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<&str> = stdout.lines().collect();
    assert!(rows[0].starts_with("sentence  plan"), "{stdout}");
    for plan in ["beats", "slicer", "slow-plan", "slow-follow"] {
        let row = rows
            .iter()
            .find(|r| r.starts_with('1') && r.split_whitespace().nth(1) == Some(plan))
            .unwrap_or_else(|| panic!("no {plan} row: {stdout}"));
        let values: Vec<f32> = row
            .split_whitespace()
            .skip(2)
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(values.len(), 8, "{row}");
        assert!(values.iter().all(|v| v.is_finite() && *v >= 0.0), "{row}");
        assert!(values[2] <= 1.0, "a score is at most 1: {row}");
    }
    let parsed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(parsed.as_array().map(Vec::len), Some(4), "{parsed}");
}
