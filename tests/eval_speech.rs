//! `gesticulate eval-speech` through the binary: one short sentence, the shipped model,
//! a row for each plan and the JSON beside the table; and two sentences to the slower
//! voice, the second planned at the pace the first measured.

use std::process::Command;

const EXE: &str = env!("CARGO_BIN_EXE_gesticulate");

fn espeak_ng_present() -> bool {
    Command::new("espeak-ng")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Runs `eval-speech` on `texts`: its table and its JSON rows; none when espeak-ng is not
/// installed (the test is then skipped).
fn eval_speech(texts: &[&str]) -> Option<(String, Vec<serde_json::Value>)> {
    if !espeak_ng_present() {
        eprintln!("skipped: espeak-ng is not installed");
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("speech.json");
    let mut command = Command::new(EXE);
    command.arg("eval-speech");
    for text in texts {
        command.args(["--text", text]);
    }
    let out = command.arg("--json").arg(&json).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    Some((stdout, rows))
}

#[test]
fn one_sentence_gives_a_row_for_each_plan_and_its_json() {
    let Some((stdout, parsed)) = eval_speech(&["Hello, I am Pepper, and I like to talk."]) else {
        return;
    };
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
    assert_eq!(parsed.len(), 4, "{parsed:?}");
}

#[test]
fn a_second_sentence_to_the_slower_voice_is_planned_at_its_pace_and_every_beat_lands() {
    // The first sentence teaches the sink the voice's pace; the second is planned at it,
    // and its beats then need only the small corrections the bookmarks give.
    let Some((_, rows)) = eval_speech(&[
        "The robot learns to gesticulate by watching people talk.",
        "A generative network then makes new gestures for every sentence it says.",
    ]) else {
        return;
    };
    let offsets = |sentence: u64, plan: &str| -> Vec<f64> {
        let row = rows
            .iter()
            .find(|r| r["sentence"] == sentence && r["plan"] == plan)
            .unwrap_or_else(|| panic!("no {plan} row for {sentence}"));
        row["beat_offsets_s"]
            .as_array()
            .map(|a| a.iter().map(|o| o.as_f64().unwrap()).collect())
            .unwrap_or_default()
    };
    let on_plan = offsets(2, "slow-plan");
    let followed = offsets(2, "slow-follow");
    assert!(followed.len() >= 2, "{followed:?}");
    assert!(
        on_plan.iter().any(|o| o.abs() > 0.5),
        "the voice drifts from the estimate: {on_plan:?}"
    );
    assert!(followed.iter().all(|o| o.abs() <= 0.3), "{followed:?}");
}
