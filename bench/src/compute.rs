//! Compute micro-benchmarks: the work each node does per message, timed call by call on
//! this host with the real implementations (the retargeter, OpenCV's hand classifier,
//! the tract-onnx generator, the sink's time-slicer and safety filter). Inputs are synthetic but shaped
//! like the real ones: a person two metres in front of the sensor waving both arms, a
//! 640x480 frame, the shipped model.

use std::hint::black_box;

use anyhow::Context;
use gesticulate_naoqi_sink::beats::{plan_beats, BeatSettings};
use gesticulate_naoqi_sink::safety::{filter_trajectory, filter_trajectory_holding};
use gesticulate_naoqi_sink::self_collision;
use gesticulate_naoqi_sink::slicing::{choose_units, time_slice, SliceSettings};
use gesticulate_naoqi_sink::timing::units_needed;
use gesticulate_naoqi_sink::voice::{retime, VoiceMap};
use gesticulate_publishers::glove::{classify_hands, BgrView, GloveConfig};
use gesticulate_retargeter::{RetargetConfig, Retargeter};
use gesticulate_runtime::pepper::REST_POSE;
use gesticulate_runtime::{Intrinsics, Skeleton, SkeletonJoint, Unit, MAX_UNITS_PER_REQUEST};
use hdrhistogram::Histogram;

use crate::os::monotonic_ns;
use crate::plan::Profile;
use crate::report::{Compute, Percentiles};

const FRAME_WIDTH: u32 = 640;
const FRAME_HEIGHT: u32 = 480;
/// Speech length of the sink's benchmark utterance, seconds.
const UTTERANCE_S: f32 = 5.0;
/// Speech length of the utterance the safety filter is timed on, seconds.
const FILTERED_UTTERANCE_S: f32 = 10.0;
/// Candidates the sink asks for per slot (its default).
const CANDIDATES_PER_SLOT: usize = 4;

/// Calls timed per benchmark: `(warmup, recorded)`; `heavy` ones (a 256-unit request)
/// get a tenth.
fn calls(profile: Profile, heavy: bool) -> (u64, u64) {
    let recorded = match profile {
        Profile::Full => 10_000,
        Profile::Quick => 2_000,
        Profile::Tiny => 5,
    };
    let recorded = if heavy {
        (recorded / 10).max(3)
    } else {
        recorded
    };
    (recorded / 10, recorded)
}

/// Times `call` one call at a time.
fn time_calls(
    (warmup, recorded): (u64, u64),
    mut call: impl FnMut(u64) -> anyhow::Result<()>,
) -> anyhow::Result<Percentiles> {
    let mut histogram = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3)
        .expect("1..100 s at 3 significant digits is a valid histogram");
    for i in 0..warmup + recorded {
        let start = monotonic_ns();
        call(i)?;
        let took = monotonic_ns() - start;
        if i >= warmup {
            histogram.saturating_record(took.max(1));
        }
    }
    Ok(Percentiles::of(&histogram))
}

/// A person facing the sensor 2 m away (sensor 1 m above the floor), arms swinging with
/// `phase`; hands carry their image pixel, as a camera-pose source gives them.
pub fn waving_person(phase: f32, intrinsics: &Intrinsics) -> Skeleton {
    use SkeletonJoint::*;
    let swing = 0.15 * phase.sin();
    let joints: [(SkeletonJoint, [f32; 3]); 15] = [
        (Head, [2.0, 0.0, 0.65]),
        (Neck, [2.0, 0.0, 0.45]),
        (Torso, [2.0, 0.0, 0.15]),
        (LeftShoulder, [2.0, -0.18, 0.42]),
        (LeftElbow, [1.95, -0.25, 0.17]),
        (LeftHand, [1.8, -0.22, 0.0 + swing]),
        (RightShoulder, [2.0, 0.18, 0.42]),
        (RightElbow, [1.95, 0.25, 0.17]),
        (RightHand, [1.8, 0.22, 0.0 - swing]),
        (LeftHip, [2.0, -0.1, -0.05]),
        (LeftKnee, [2.0, -0.1, -0.5]),
        (LeftFoot, [2.0, -0.1, -0.92]),
        (RightHip, [2.0, 0.1, -0.05]),
        (RightKnee, [2.0, 0.1, -0.5]),
        (RightFoot, [2.0, 0.1, -0.92]),
    ];
    let mut skeleton = Skeleton::untracked();
    skeleton.tracked = 1;
    for (joint, position) in joints {
        skeleton.set_joint(joint, Some(position), 1.0);
        if let Some(pixel) = intrinsics.project(position) {
            skeleton.pixel[joint.index()] = pixel;
        }
    }
    skeleton
}

/// The retargeter's motion filter's delay in live imitation (default settings): a person
/// waving at 1 Hz, seen at 30 Hz with 5 mm of sensor jitter on the hands; each crossing
/// of ElbowRoll's mid level (the wave swings the forearm; the upper arm holds still),
/// filtered, against the same crossing unfiltered and
/// without jitter. Recorded in the histogram as nanoseconds of delay, one a crossing.
fn filter_delay(profile: Profile, intrinsics: &Intrinsics) -> Compute {
    use gesticulate_retargeter::quality::crossing_delays;
    const RATE_HZ: f64 = 30.0;
    const WAVE_HZ: f64 = 1.0;
    let seconds = match profile {
        Profile::Full => 300,
        Profile::Quick => 60,
        Profile::Tiny => 5,
    };
    let mut live = Retargeter::new(RetargetConfig::default());
    let mut raw_config = RetargetConfig::default();
    raw_config.smoothing.enabled = false;
    let mut person = Retargeter::new(raw_config);
    let joint = gesticulate_runtime::PepperJoint::LElbowRoll.index();
    let mut jitter = 0x2545_f491_4f6c_dd1du64;
    let (mut times, mut reference, mut output) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..(seconds as f64 * RATE_HZ) as u64 {
        let t = i as f64 / RATE_HZ;
        let phase = (std::f64::consts::TAU * WAVE_HZ * t) as f32;
        let mut clean = waving_person(phase, intrinsics);
        clean.header.capture_ns = (t * 1e9) as u64 + 1;
        let mut seen = clean;
        for hand in [SkeletonJoint::LeftHand, SkeletonJoint::RightHand] {
            for axis in 0..3 {
                // xorshift: +-5 mm, the same every run.
                jitter ^= jitter << 13;
                jitter ^= jitter >> 7;
                jitter ^= jitter << 17;
                let u = (jitter >> 11) as f64 / (1u64 << 53) as f64;
                seen.position[hand.index()][axis] += (0.01 * (u - 0.5)) as f32;
            }
        }
        times.push(t);
        reference.push(person.retarget(&clean, None)[joint] as f64);
        output.push(live.retarget(&seen, None)[joint] as f64);
    }
    let mut histogram = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3)
        .expect("1..100 s at 3 significant digits is a valid histogram");
    for d in crossing_delays(&times, &reference, &output) {
        histogram.saturating_record(((d * 1e9) as u64).max(1));
    }
    Compute {
        name: format!(
            "retarget filter delay (not a call: {WAVE_HZ} Hz wave at {RATE_HZ} Hz, 5 mm jitter, one a crossing)"
        ),
        time: Percentiles::of(&histogram),
        per_second: None,
    }
}

/// Units for the time-slicer when no model is at hand: gentle sinusoids around rest.
fn synthetic_units(count: usize) -> Vec<Unit> {
    (0..count)
        .map(|u| {
            let mut unit = Unit::default();
            for (k, pose) in unit.poses.iter_mut().enumerate() {
                for (j, value) in pose.iter_mut().enumerate() {
                    *value = REST_POSE[j] + 0.2 * ((u * 4 + k) as f32 * 0.4 + j as f32).sin();
                }
            }
            unit
        })
        .collect()
}

/// Units of the training benchmark: about the shipped dataset's count (2134).
const TRAINING_UNITS: usize = 2144;

/// One epoch of `gesticulate train`'s default recipe on [`TRAINING_UNITS`] synthetic
/// units: the figure that says whether the paper's 2000 epochs fit in minutes.
fn train_epoch(profile: Profile) -> anyhow::Result<Compute> {
    use gesticulate_generator::train::{Gan, TrainConfig};
    let units = gesticulate_generator::dataset::flatten_units(&synthetic_units(TRAINING_UNITS));
    let mut gan = Gan::new(TrainConfig::default(), &units);
    let epochs = match profile {
        Profile::Full => (2, 20),
        Profile::Quick => (1, 5),
        Profile::Tiny => (0, 1),
    };
    Ok(Compute {
        name: format!(
            "train: one epoch of the default recipe, {TRAINING_UNITS} units ({} iterations)",
            gan.iterations_per_epoch()
        ),
        time: time_calls(epochs, |_| {
            black_box(gan.epoch());
            Ok(())
        })?,
        per_second: None,
    })
}

/// Runs every compute benchmark whose inputs exist; says on stderr what it skipped.
pub fn run(profile: Profile) -> anyhow::Result<Vec<Compute>> {
    let mut results = Vec::new();
    let intrinsics = Intrinsics::from_fov(FRAME_WIDTH, FRAME_HEIGHT, 1.2);

    let mut retargeter = Retargeter::new(RetargetConfig::default());
    let skeletons: Vec<Skeleton> = (0..64)
        .map(|i| waving_person(i as f32 * 0.1, &intrinsics))
        .collect();
    results.push(Compute {
        name: "retarget one skeleton".into(),
        time: time_calls(calls(profile, false), |i| {
            black_box(retargeter.retarget(&skeletons[i as usize % skeletons.len()], None));
            Ok(())
        })?,
        per_second: None,
    });

    results.push(filter_delay(profile, &intrinsics));
    results.push(train_epoch(profile)?);

    // A mid-grey frame: the classifier's work (window cut, HSV, two thresholds, counts)
    // does not depend on the colours in it.
    let frame = vec![128u8; (FRAME_WIDTH * FRAME_HEIGHT * 3) as usize];
    let image = BgrView {
        data: &frame,
        width: FRAME_WIDTH,
        height: FRAME_HEIGHT,
        stride: FRAME_WIDTH * 3,
    };
    let hands_config = GloveConfig::default();
    results.push(Compute {
        name: format!("classify both hands, {FRAME_WIDTH}x{FRAME_HEIGHT} frame"),
        time: time_calls(calls(profile, false), |i| {
            let skeleton = &skeletons[i as usize % skeletons.len()];
            black_box(classify_hands(
                &image,
                &intrinsics,
                skeleton,
                &hands_config,
            )?);
            Ok(())
        })?,
        per_second: None,
    });

    // The markerless source: BlazePose lite (shipped) and full (in ../shared/models when
    // present), crop + model + skeleton on a 640x480 frame. No person in a grey frame, so
    // every call starts from the centred crop: the model's cost is the same either way.
    let pose_models = [
        (
            "lite",
            std::path::PathBuf::from(gesticulate_publishers::camera_pose::DEFAULT_MODEL),
        ),
        (
            "full",
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../shared/models/pose_landmark_full.onnx"),
        ),
    ];
    for (name, model) in pose_models {
        let config = gesticulate_publishers::camera_pose::CameraPoseConfig {
            model: model.clone(),
            ..Default::default()
        };
        let mut tracker = match gesticulate_publishers::camera_pose::PoseTracker::new(&config) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("bench: camera-pose {name} skipped: {e}");
                continue;
            }
        };
        let view = gesticulate_publishers::camera_pose::BgrView {
            data: &frame,
            width: FRAME_WIDTH,
            height: FRAME_HEIGHT,
            stride: FRAME_WIDTH * 3,
        };
        let frames = match profile {
            Profile::Full => (5, 50),
            Profile::Quick => (2, 10),
            Profile::Tiny => (0, 1),
        };
        results.push(Compute {
            name: format!("camera-pose ({name} model), one {FRAME_WIDTH}x{FRAME_HEIGHT} frame"),
            time: time_calls(frames, |_| {
                black_box(tracker.process(&view, &intrinsics)?);
                Ok(())
            })?,
            per_second: None,
        });
    }

    let settings = SliceSettings::default();
    let needed = units_needed(UTTERANCE_S, settings.pose_rate_hz) as usize;
    let model_path = gesticulate_generator::default_model_path();
    let candidates = match gesticulate_generator::Generator::load(&model_path) {
        Ok(mut generator) => {
            for count in [1, needed * CANDIDATES_PER_SLOT, MAX_UNITS_PER_REQUEST] {
                let mut out = vec![Unit::default(); count];
                let time = time_calls(calls(profile, count > 64), |seed| {
                    generator.generate_into(seed, &mut out)?;
                    black_box(&out);
                    Ok(())
                })
                .with_context(|| format!("generating with {}", model_path.display()))?;
                results.push(Compute {
                    name: format!("generate units, {count} a request"),
                    per_second: (time.p50_ns > 0).then(|| count as f64 * 1e9 / time.p50_ns as f64),
                    time,
                });
            }
            generator.generate(needed * CANDIDATES_PER_SLOT, 7)?
        }
        Err(e) => {
            eprintln!("bench: generator skipped: {e}");
            synthetic_units(needed * CANDIDATES_PER_SLOT)
        }
    };

    results.push(Compute {
        name: format!(
            "sink: slice a {UTTERANCE_S} s utterance ({needed} of {} units)",
            candidates.len()
        ),
        time: time_calls(calls(profile, false), |_| {
            let units = choose_units(&candidates, needed, &REST_POSE);
            let trajectory = time_slice(&REST_POSE, &units, &settings).trajectory;
            black_box(filter_trajectory(
                &REST_POSE,
                &trajectory,
                settings.speed_cap,
            ));
            Ok(())
        })?,
        per_second: None,
    });
    // The same utterance planned on its beats as the sink plans it (naoqi_sink/src/beats.rs),
    // beside the row above: units chosen for the continuation and checked against the body,
    // warped into phrases onto stressed syllables a few tenths of a second apart, held, and
    // filtered with the holds.
    let syllables: Vec<f32> = (1..)
        .map(|k| 0.35 * k as f32)
        .take_while(|&t| t < UTTERANCE_S - 0.3)
        .collect();
    let beat_settings = BeatSettings::default();
    results.push(Compute {
        name: format!(
            "sink: plan a {UTTERANCE_S} s utterance on {} stressed syllables ({} units)",
            syllables.len(),
            candidates.len()
        ),
        time: time_calls(calls(profile, false), |_| {
            let plan = plan_beats(
                &REST_POSE,
                &candidates,
                &syllables,
                &[],
                UTTERANCE_S,
                &settings,
                &beat_settings,
            );
            black_box(filter_trajectory_holding(
                &REST_POSE,
                &plan.sliced.trajectory,
                &plan.sliced.holds,
                settings.speed_cap,
            ));
            Ok(())
        })?,
        per_second: None,
    });

    // The safety filter's self-collision check: one pose (every checked pair of parts),
    // over the poses of a sliced utterance; and the whole filter (limits, speed, the
    // motion between keyframes checked for collision) on a 10 s utterance.
    let long = choose_units(
        &candidates,
        units_needed(FILTERED_UTTERANCE_S, settings.pose_rate_hz) as usize,
        &REST_POSE,
    );
    let long = time_slice(&REST_POSE, &long, &settings).trajectory;
    results.push(Compute {
        name: "sink: self-collision check, one pose".to_string(),
        time: time_calls(calls(profile, false), |i| {
            let pose = &long.poses[i as usize % long.poses.len()];
            black_box(self_collision::gaps(black_box(pose)));
            Ok(())
        })?,
        per_second: None,
    });
    results.push(Compute {
        name: format!(
            "sink: safety filter of a {FILTERED_UTTERANCE_S} s sliced utterance ({} keyframes)",
            long.poses.len()
        ),
        time: time_calls(calls(profile, true), |_| {
            black_box(filter_trajectory(&REST_POSE, &long, settings.speed_cap));
            Ok(())
        })?,
        per_second: None,
    });
    // A re-anchor on the robot's voice (naoqi_sink/src/voice.rs), at its worst: early in
    // the same utterance, the voice found 30 % slower, the whole rest re-timed and
    // filtered again from where the robot is. It runs inside the sink's 20 ms cycle.
    let planned = filter_trajectory(&REST_POSE, &long, settings.speed_cap).trajectory;
    let (robot_s, voice_s) = (0.5, 0.6);
    let voice = VoiceMap::line(robot_s, voice_s, 1.3);
    let here = gesticulate_naoqi_sink::follow::trajectory_at(&REST_POSE, &planned, robot_s);
    results.push(Compute {
        name: format!(
            "sink: re-anchor the rest of a {FILTERED_UTTERANCE_S} s utterance on the voice"
        ),
        time: time_calls(calls(profile, true), |_| {
            let join = VoiceMap::joining(robot_s, voice_s, 1.0, &voice);
            let (rest, _) = retime(&planned, &join, robot_s, voice_s);
            black_box(filter_trajectory(&here, &rest, settings.speed_cap));
            Ok(())
        })?,
        per_second: None,
    });
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_waving_person_has_both_hands_in_the_frame() {
        let intrinsics = Intrinsics::from_fov(FRAME_WIDTH, FRAME_HEIGHT, 1.2);
        let skeleton = waving_person(0.3, &intrinsics);
        for hand in [SkeletonJoint::LeftHand, SkeletonJoint::RightHand] {
            assert!(skeleton.joint(hand).is_some());
            let [u, v] = skeleton.pixel[hand.index()];
            assert!((0.0..FRAME_WIDTH as f32).contains(&u), "{hand:?} u {u}");
            assert!((0.0..FRAME_HEIGHT as f32).contains(&v), "{hand:?} v {v}");
        }
        // The person's left is at negative y, so on the image's right half.
        assert!(skeleton.pixel[SkeletonJoint::LeftHand.index()][0] > FRAME_WIDTH as f32 / 2.0);
    }

    #[test]
    fn synthetic_units_stay_finite() {
        let units = synthetic_units(3);
        assert_eq!(units.len(), 3);
        assert!(units
            .iter()
            .flat_map(|u| u.poses.iter().flatten())
            .all(|v| v.is_finite()));
    }

    #[test]
    fn timing_counts_only_the_recorded_calls() {
        let mut calls_made = 0;
        let p = time_calls((2, 5), |_| {
            calls_made += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(calls_made, 7);
        assert_eq!(p.n, 5);
    }
}
