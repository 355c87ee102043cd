//! The sink keeping its beats in step with the robot's own voice, end to end: the
//! generator (the shipped model) and `gesticulate sink --robot tcp://…` as processes on
//! the bus, `gesticulate say --wait`, and the official libqi (`fake_naoqi.py`) standing in
//! for NAOqi with a voice 30 % slower than the sink's estimate, whose words fall where
//! its characters do rather than where espeak-ng puts them.
//!
//! What the robot did is read from the stand-in's record: every `angleInterpolation`
//! (when it came, its keyframes) and every `ALTextToSpeech/CurrentBookMark` its voice
//! raised. The sink's log says which syllables it planned beats on; the first trajectory
//! (the plan) has a keyframe at each, and the robot is at the beat when the trajectories
//! it carried out reach that keyframe's pose. A syllable is where the voice says it is,
//! between its word's bookmark and the next.

#[path = "../naoqi_sink/qi/tests/peer/mod.rs"]
mod peer;
mod support;

use std::process::Stdio;

use gesticulate_naoqi_sink::config::SinkConfig;
use gesticulate_naoqi_sink::duration::EstimatorKind;
use gesticulate_naoqi_sink::rhythm::TaggedText;
use peer::{floats, FakeNaoqi};
use serde_json::Value as Json;

const SENTENCE: &str =
    "Today we will talk about gestures, and how robots learn them by watching people speak.";

/// The commanded motion as the robot carried it out: each `angleInterpolation`'s
/// keyframes (absolute times on the stand-in's clock) until the next one took over.
fn executed_keyframes(interpolations: &[Json]) -> Vec<(f64, Vec<f64>)> {
    let mut keyframes = Vec::new();
    for (i, call) in interpolations.iter().enumerate() {
        let t0 = call["t"].as_f64().unwrap();
        let until = interpolations
            .get(i + 1)
            .map_or(f64::INFINITY, |next| next["t"].as_f64().unwrap());
        let per_joint: Vec<Vec<f64>> = call["args"][1]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        let times = floats(&call["args"][2][0]);
        for (k, &t) in times.iter().enumerate() {
            if t0 + t < until {
                keyframes.push((t0 + t, per_joint.iter().map(|j| j[k]).collect()));
            }
        }
    }
    keyframes
}

/// The beats the sink planned, s from the speech's start, from its log line
/// "gestures planned on the beats of the words … at_s=\"0.290 0.870 …\"".
fn planned_beats(log: &str) -> Vec<f64> {
    let line = log
        .lines()
        .find(|l| l.contains("gestures planned on the beats"))
        .expect("the sink planned on the beats");
    let at = line.split("at_s=\"").nth(1).expect("at_s in the log line");
    at.split('"')
        .next()
        .unwrap()
        .split_whitespace()
        .map(|b| b.parse().unwrap())
        .collect()
}

#[test]
fn the_beats_follow_a_libqi_voice_thirty_percent_slower_than_the_estimate() {
    let Some(python) = peer::python() else { return };
    // The sink's own timing of the sentence (its espeak-ng estimator, default voice).
    let config = SinkConfig {
        estimator: EstimatorKind::Espeak,
        ..Default::default()
    };
    let timed =
        config
            .estimators()
            .estimate_timed(&TaggedText::parse(SENTENCE).unwrap(), None, None, true);
    let rhythm = timed.rhythm.expect("espeak-ng times the words");
    let estimate_s = timed.estimate.seconds;
    let fake = FakeNaoqi::start_with(
        &python,
        "tcp://127.0.0.1:0",
        &[
            "--say-seconds",
            &estimate_s.to_string(),
            "--voice-slowdown",
            "1.3",
        ],
    );
    let (prefix, _graph) = support::graph("sinkvoice");
    let _generate = support::spawn(&prefix, &["generate"]);
    let mut sink = support::StopOnDrop::new(
        support::gesticulate(
            &prefix,
            &[
                "sink",
                "--robot",
                &fake.url,
                "--estimator",
                "espeak",
                "--no-imitate",
                "--seed",
                "5",
            ],
        )
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap(),
    );
    let lines = support::lines_of(sink.child().stderr.take().unwrap());
    let say = support::gesticulate(&prefix, &["say", "--wait", "--timeout", "60", SENTENCE])
        .output()
        .unwrap();
    drop(sink);
    let log: Vec<String> = lines.iter().collect();
    let log = log.join("\n");
    eprintln!("{log}");
    assert!(
        say.status.success(),
        "say: {}",
        String::from_utf8_lossy(&say.stderr)
    );

    // A bookmark before each word, each heard by the sink.
    let said = fake.calls_of("ALTextToSpeech", "say");
    assert_eq!(said.len(), 1);
    let text = said[0]["args"][0].as_str().unwrap();
    let words = |t: &str| TaggedText::parse(t).unwrap().plain();
    assert_eq!(words(text), words(SENTENCE), "the words as written");
    assert_eq!(text.matches("\\mrk=").count(), rhythm.words.len(), "{text}");
    let marks: Vec<f64> = fake
        .calls_of("ALMemory", "event")
        .iter()
        .filter(|e| e["args"][0] == "ALTextToSpeech/CurrentBookMark")
        .enumerate()
        .map(|(k, e)| {
            assert_eq!(e["subscribed"], true, "the sink listens: {e}");
            assert_eq!(e["args"][1].as_u64(), Some(k as u64 + 1), "in order");
            e["t"].as_f64().unwrap()
        })
        .collect();
    assert_eq!(marks.len(), rhythm.words.len());
    assert!(
        log.contains("re-anchoring the rest of the utterance"),
        "the sink followed the voice"
    );

    // Each beat's syllable where the voice says it is: between its word's bookmark and
    // the next (the voice's end after the last word), as far into the word as espeak-ng
    // has it.
    let say_t = said[0]["t"].as_f64().unwrap();
    let voice_end = said[0]["t_end"].as_f64().unwrap();
    let voice_time = |onset_s: f64| {
        let k = rhythm
            .words
            .iter()
            .position(|w| {
                w.stressed_onsets_s
                    .iter()
                    .any(|&o| (f64::from(o) - onset_s).abs() < 2e-3)
            })
            .expect("a beat is on a stressed syllable of the text");
        let (start, end) = (
            f64::from(rhythm.words[k].start_s),
            rhythm
                .words
                .get(k + 1)
                .map_or(f64::from(rhythm.duration_s), |n| f64::from(n.start_s)),
        );
        let next = marks.get(k + 1).copied().unwrap_or(voice_end);
        marks[k] + (onset_s - start) / (end - start).max(1e-3) * (next - marks[k])
    };

    // Where the robot was at each beat: the first trajectory (the plan) has a keyframe
    // at each beat; the robot is there when the trajectories it carried out reach that
    // pose (re-anchoring re-times keyframes, it never changes them).
    let interpolations = fake.calls_of("ALMotion", "angleInterpolation");
    let executed = executed_keyframes(&interpolations);
    let plan = executed_keyframes(&interpolations[..1]);
    // The plan's own clock: its keyframes from when its call came (`say` comes a moment
    // after, later still on a busy machine).
    let plan_t = interpolations[0]["t"].as_f64().unwrap();
    let beats = planned_beats(&log);
    assert!(beats.len() >= 4, "{beats:?}");
    let mut drift = 0.0f64;
    for &b in &beats {
        let (_, pose) = plan
            .iter()
            .find(|(t, _)| (t - plan_t - b).abs() < 2e-3)
            .expect("a keyframe at each beat");
        let alike = |p: &Vec<f64>| p.iter().zip(pose).all(|(x, y)| (x - y).abs() < 1e-6);
        let (at, _) = executed
            .iter()
            .find(|(_, p)| alike(p))
            .expect("the robot reached the beat's pose");
        let voice = voice_time(b);
        eprintln!(
            "beat planned at {b:.2} s: its syllable at {:.2} s by the voice, the robot there at {:.2} s",
            voice - say_t,
            at - say_t
        );
        assert!(
            (at - voice).abs() <= 0.3,
            "a beat {:+.2} s off its syllable",
            at - voice
        );
        drift = drift.max((voice - say_t - b).abs());
    }
    assert!(
        drift > 0.5,
        "the voice drifted {drift:.2} s from the estimate: the beats followed it"
    );
}
