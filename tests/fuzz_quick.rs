//! `gesticulate fuzz --count 1000` over every target: no input panics, aborts, hangs or
//! takes a worker past its address-space limit, and the table counts every input.

mod support;

use support::gesticulate;

#[test]
fn a_thousand_inputs_per_target_fail_nowhere() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("fuzz.json");
    let out = gesticulate(
        "fuzzq_",
        &[
            "fuzz",
            "--count",
            "1000",
            "--seed",
            "19",
            "--json",
            json.to_str().unwrap(),
        ],
    )
    .env("TMPDIR", dir.path())
    .output()
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let targets = results.as_array().unwrap();
    let names: Vec<&str> = targets
        .iter()
        .map(|t| t["target"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "skeleton-csv",
            "kinect2-csv",
            "kinect2-tsv",
            "msrc12",
            "mcap",
            "npy",
            "onnx",
            "dataset",
            "train",
            "generate",
            "robot",
            "udp"
        ]
    );
    for t in targets {
        let count = |k: &str| t[k].as_u64().unwrap();
        assert_eq!(count("inputs"), 1000, "{t}");
        assert_eq!(
            count("clean_errors") + count("accepted"),
            1000,
            "every input accepted or cleanly refused: {t}"
        );
        assert_eq!(count("panics") + count("aborts") + count("hangs"), 0, "{t}");
        assert!(count("peak_rss_kib") < 1024 * 1024, "{t}");
        // The mutations find both: refusals, and inputs still good.
        assert!(count("clean_errors") > 0, "{t}");
    }
    assert!(stdout.contains("clean errors"), "{stdout}");
}

#[test]
fn a_panic_an_abort_and_a_hang_are_counted_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("self.json");
    let out = gesticulate(
        "fuzzs_",
        &[
            "fuzz",
            "--target",
            "selftest-panic",
            "--target",
            "selftest-abort",
            "--target",
            "selftest-hang",
            "--count",
            "3",
            "--time-limit-s",
            "1",
            "--json",
            json.to_str().unwrap(),
        ],
    )
    .env("TMPDIR", dir.path())
    .output()
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "{stdout}");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for (t, kind) in results
        .as_array()
        .unwrap()
        .iter()
        .zip(["panics", "aborts", "hangs"])
    {
        assert_eq!(t["accepted"], 1, "{t}");
        assert_eq!(t[kind], 2, "{t}");
        let failures: Vec<u64> = t["failures"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["input"].as_u64().unwrap())
            .collect();
        assert_eq!(failures, [1, 2], "{t}");
    }
    assert!(
        stdout.contains("selftest-panic input 1: panic: a panic on purpose"),
        "{stdout}"
    );
}
