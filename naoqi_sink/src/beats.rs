//! Beats on the words: an utterance planned as gesture phrases whose strokes end on
//! stressed syllables, and the measures that tell whether they do.
//!
//! **Planning** ([`plan_beats`]). People beat once or twice a second, on the stressed
//! syllable of a content word, not on every one: from the stressed-syllable onsets given,
//! beats are taken earliest first, at least [`BeatSettings::min_spacing_s`] apart, each
//! with time before it for a stroke. Each beat ends a phrase: the units that fill the time
//! since the previous phrase's hold, all time-warped by one factor in
//! [`WARP_MIN`]..=[`WARP_MAX`] so that the last pose of the last unit (the stroke's end)
//! is a keyframe exactly at the beat. A short hold follows (the same pose again
//! [`BeatSettings::hold_s`] later), so the hands' speed falls to zero there: a real
//! minimum, the kinematic beat. A phrase starts from where the previous one held and
//! cross-fades into its units (the preparation), sized like the slicer's fades; inside it,
//! joins are blended as the slicer blends them. Units are chosen as the slicer chooses
//! them, nearest the pose before, and also for the least change of velocity: a unit
//! turning back at a join makes a speed minimum there, a beat off the words. Pauses of [`BeatSettings::pause_hold_s`]
//! or more are held through (the next phrase starts when the voice does again); from
//! [`BeatSettings::pause_rest_s`] the hands go to rest in them, as after an utterance. The
//! utterance ends at [`REST_POSE`] exactly when the voice does. With no beat to be had
//! (no candidates, or none leaving time for a stroke), the slicer's row of units instead.
//!
//! The keyframes are not evenly spaced (a warped unit's poses are 0.67 to 1.5 pose
//! periods apart, a hold is one keyframe later). Nothing downstream assumes they are:
//! the safety filter limits each step by its own time step, `angleInterpolation` takes
//! the times as they are, the sim and log backends interpolate between keyframes
//! ([`crate::follow::trajectory_at`]), and the sink's extension and trimming read times by
//! index. So the warped keyframes are sent as they are, not resampled: the beat stays a
//! keyframe.
//!
//! **Measuring** ([`beat_figures`]). AIST++'s beat alignment score (Li et al., "AI
//! Choreographer", 2021, and its `calculate_beat_scores.py`): the mean, over the motion's
//! kinematic beats, of `exp(-d² / 2σ²)` with `d` the distance to the nearest speech beat.
//! Kinematic beats are local minima of the hands' speed (through Pepper's arm chain, as
//! AIST++ takes the speed of the body's points, not of its joint angles), on the
//! trajectory resampled at a uniform rate: a value strictly below every other within a window each
//! side (AIST++'s `argrelextrema(…, np.less, order)`), where a run of equal values (a hold)
//! counts as one minimum at its start, the moment the hands stop. (A strict comparison
//! alone finds no minimum in an exact hold at all.)

use gesticulate_runtime::pepper::chain::arm_points;
use gesticulate_runtime::pepper::{ArmAngles, PepperJoint, Side, REST_POSE};
use gesticulate_runtime::{Unit, UNIT_POSES};

use crate::follow::trajectory_at;
use crate::robot::Trajectory;
use crate::safety::{JointPose, MIN_STEP_S};
use crate::self_collision;
use crate::slicing::{
    blend_junction, choose_units, choose_units_by, fade_poses, finite_poses, jump_time, lerp_pose,
    rest_trajectory, smoothstep, time_slice, SliceSettings, Sliced,
};
use crate::timing::{unit_duration_s, units_needed};

/// Fastest a unit may be played: 0.67 of its own duration.
pub const WARP_MIN: f32 = 0.67;
/// Slowest a unit may be played: 1.5 times its own duration.
pub const WARP_MAX: f32 = 1.5;

/// Settings of the beat planner (`[sink.beat]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeatSettings {
    /// Shortest time between two beats, s: at most two a second.
    pub min_spacing_s: f32,
    /// The hold after each stroke, s.
    pub hold_s: f32,
    /// Shortest preparation and stroke before a beat, s (never below one unit at
    /// [`WARP_MIN`]).
    pub min_stroke_s: f32,
    /// Pauses this long or longer are held through, s.
    pub pause_hold_s: f32,
    /// Pauses this long or longer go to rest when the move there fits in them, s.
    pub pause_rest_s: f32,
}

impl Default for BeatSettings {
    fn default() -> Self {
        Self {
            min_spacing_s: 0.5,
            // More than two periods of the 15 Hz pose rate, so the hold is seen at it.
            hold_s: 0.15,
            min_stroke_s: 0.25,
            pause_hold_s: 0.4,
            pause_rest_s: 1.5,
        }
    }
}

/// An utterance planned on its beats.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BeatPlan {
    /// The trajectory (still to go through
    /// [`crate::safety::filter_trajectory_holding`], with its holds) and
    /// where its move to rest begins.
    pub sliced: Sliced,
    /// Where the strokes end, s from the start: a subset of the candidates, in order.
    /// Empty when the plan fell back to [`time_slice`].
    pub beats: Vec<f32>,
    /// Each unit's time warp, in the order played (1: its own duration).
    pub warps: Vec<f32>,
}

/// A stretch of the voice with no words, s from the start.
type Pause = (f32, f32);

/// One phrase: its units fill `from_s ..= beat_s`, warped by `warp`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Phrase {
    from_s: f32,
    beat_s: f32,
    units: usize,
    warp: f32,
}

/// Plans the utterance starting from `start` and lasting `duration_s` (when the voice
/// ends) as gesture phrases whose strokes end on beats taken from `beat_candidates`
/// (onsets of the stressed syllables of content words, s), holding through `pauses`
/// (start, end in s). `candidates` are units as [`choose_units`] takes them, several a
/// slot. See the module doc. Pure.
pub fn plan_beats(
    start: &JointPose,
    candidates: &[Unit],
    beat_candidates: &[f32],
    pauses: &[(f32, f32)],
    duration_s: f32,
    slice: &SliceSettings,
    settings: &BeatSettings,
) -> BeatPlan {
    let rate = slice.pose_rate_hz;
    let usable = duration_s.is_finite() && duration_s > 0.0 && rate.is_finite() && rate > 0.0;
    if usable && !candidates.is_empty() {
        let long_pauses = long_pauses(pauses, duration_s, settings.pause_hold_s);
        let unit_s = unit_duration_s(rate) as f32;
        let mut beats = choose_beats(beat_candidates, &long_pauses, duration_s, unit_s, settings);
        // Each failure drops a beat, so this ends; the next try has longer phrases.
        while !beats.is_empty() {
            match build(
                start,
                candidates,
                &beats,
                &long_pauses,
                duration_s,
                slice,
                settings,
            ) {
                Ok(plan) => return plan,
                Err(TooShort { beat }) => {
                    beats.remove(beat);
                }
            }
        }
    }
    let units = choose_units(candidates, units_needed(duration_s, rate) as usize, start);
    BeatPlan {
        sliced: time_slice(start, &units, slice),
        beats: Vec::new(),
        warps: vec![1.0; units.len()],
    }
}

/// The pauses held through: at least `shortest` long, inside the utterance, in order.
fn long_pauses(pauses: &[(f32, f32)], duration_s: f32, shortest: f32) -> Vec<Pause> {
    let mut out: Vec<Pause> = pauses
        .iter()
        .filter(|(s, e)| s.is_finite() && e.is_finite())
        .map(|&(s, e)| (s.max(0.0), e.min(duration_s)))
        .filter(|(s, e)| e - s >= shortest)
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// When the hands are free to prepare the stroke that ends on `beat`: after the previous
/// beat's hold (the start for the first), and after the last long pause that ends before
/// it (the hands hold through pauses).
fn phrase_start(previous: Option<f32>, beat: f32, long_pauses: &[Pause], hold_s: f32) -> f32 {
    let mut from = previous.map_or(0.0, |b| b + hold_s);
    for &(_, end) in long_pauses {
        if end <= beat && end > from {
            from = end;
        }
    }
    from
}

/// Beats from the candidates, earliest first: inside the voice, not in a pause, at least
/// the minimum spacing after the previous one, with time for a stroke before it.
fn choose_beats(
    beat_candidates: &[f32],
    long_pauses: &[Pause],
    duration_s: f32,
    unit_s: f32,
    settings: &BeatSettings,
) -> Vec<f32> {
    let shortest = settings.min_stroke_s.max(WARP_MIN * unit_s);
    let mut sorted: Vec<f32> = beat_candidates
        .iter()
        .copied()
        .filter(|t| t.is_finite() && *t > 0.0 && *t < duration_s)
        .collect();
    sorted.sort_by(f32::total_cmp);
    let mut beats: Vec<f32> = Vec::new();
    for beat in sorted {
        let in_pause = long_pauses.iter().any(|&(s, e)| beat > s && beat < e);
        let previous = beats.last().copied();
        let spaced = previous.is_none_or(|b| beat - b >= settings.min_spacing_s);
        let from = phrase_start(previous, beat, long_pauses, settings.hold_s);
        if !in_pause && spaced && beat - from >= shortest {
            beats.push(beat);
        }
    }
    beats
}

/// How many units fill `window_s`, and their warp: as few as the warp bounds allow, since
/// each join inside a phrase may turn the motion and so make a speed minimum off the beat
/// (measured: fewer joins scored a little better than units nearest their own duration).
fn phrase_units(window_s: f32, unit_s: f32) -> (usize, f32) {
    let fewest = (window_s / (WARP_MAX * unit_s)).ceil().max(1.0) as usize;
    (fewest, window_s / (fewest as f32 * unit_s))
}

/// The cost of playing `unit` after the poses `played`: the time the slowest joint needs
/// to close the gap to its first pose ([`jump_time`], as [`choose_units`]), plus the same
/// for the change of its first step from the last one played. A unit that turns back
/// where the one before went on makes a speed minimum at the join: a kinematic beat
/// off the words.
fn continuation_cost(played: &[JointPose; 2], unit: &Unit) -> f32 {
    let step = |a: &JointPose, b: &JointPose| -> JointPose { std::array::from_fn(|i| b[i] - a[i]) };
    jump_time(&played[1], &unit.poses[0])
        + jump_time(
            &step(&played[0], &played[1]),
            &step(&unit.poses[0], &unit.poses[1]),
        )
        + BODY_COST_S * poses_in_the_body(unit) as f32
}

/// What each pose of a unit that reaches into Pepper's body adds to its cost, s: about a
/// full-range jump of the slowest joint, so a clear unit is taken over one in the body
/// unless it would jump much further. The model learned from people, whose arms cross in
/// front of a chest where Pepper has its tablet; the safety filter turns such poses aside,
/// and a stroke turned aside is not the gesture planned, nor on its beat.
const BODY_COST_S: f32 = 0.5;

/// How many of `unit`'s poses the safety filter would turn aside: closer to the body than
/// its margin ([`self_collision::MARGIN_M`]).
fn poses_in_the_body(unit: &Unit) -> usize {
    unit.poses
        .iter()
        .filter(|p| self_collision::clearance(p) < self_collision::MARGIN_M)
        .count()
}

/// The phrase ending on beat `beat` (an index) leaves no time for its preparation or for
/// the move to rest after it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TooShort {
    beat: usize,
}

/// Keyframes being laid down, with the pose the hands hold after the last, and which
/// keyframes are holds.
struct Keyframes {
    times: Vec<f32>,
    poses: Vec<JointPose>,
    held: JointPose,
    holds: Vec<usize>,
}

impl Keyframes {
    fn last_s(&self) -> f32 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// The held pose again at `t_s` (nothing when that is no later than the filter's
    /// shortest step: the hands are still there anyway), marked as a hold.
    fn hold_until(&mut self, t_s: f32) {
        if t_s - self.last_s() >= MIN_STEP_S {
            self.holds.push(self.times.len());
            self.times.push(t_s);
            self.poses.push(self.held);
        }
    }

    /// Appends `trajectory`, its times counted from `from_s`.
    fn append(&mut self, from_s: f32, trajectory: &Trajectory) {
        for (t, pose) in trajectory.times.iter().zip(&trajectory.poses) {
            self.times.push(from_s + t);
            self.poses.push(*pose);
        }
        if let Some(last) = trajectory.poses.last() {
            self.held = *last;
        }
    }

    /// Goes to rest in the first long pause between the last keyframe and `until_s` that
    /// is long enough and the move fits in; returns the index of the move's first
    /// keyframe.
    fn rest_in_pauses(
        &mut self,
        long_pauses: &[Pause],
        until_s: f32,
        slice: &SliceSettings,
        settings: &BeatSettings,
    ) -> Option<usize> {
        if self.held == REST_POSE {
            return None;
        }
        for &(s, e) in long_pauses {
            let from = s.max(self.last_s());
            if e > until_s || e - s < settings.pause_rest_s {
                continue;
            }
            let to_rest = rest_trajectory(&self.held, slice.speed_cap, slice.pose_rate_hz);
            if from + to_rest.duration() <= e {
                self.hold_until(from);
                let first = self.times.len();
                self.append(from, &to_rest);
                return Some(first);
            }
        }
        None
    }
}

/// The plan on `beats`, or which beat to drop.
fn build(
    start: &JointPose,
    candidates: &[Unit],
    beats: &[f32],
    long_pauses: &[Pause],
    duration_s: f32,
    slice: &SliceSettings,
    settings: &BeatSettings,
) -> Result<BeatPlan, TooShort> {
    let rate = slice.pose_rate_hz;
    let unit_s = unit_duration_s(rate) as f32;
    let phrases: Vec<Phrase> = beats
        .iter()
        .enumerate()
        .map(|(i, &beat_s)| {
            let previous = i.checked_sub(1).map(|p| beats[p]);
            let from_s = phrase_start(previous, beat_s, long_pauses, settings.hold_s);
            let (units, warp) = phrase_units(beat_s - from_s, unit_s);
            Phrase {
                from_s,
                beat_s,
                units,
                warp,
            }
        })
        .collect();
    let total: usize = phrases.iter().map(|p| p.units).sum();
    // One chain over all phrases: each unit starts near where the one before ended, and
    // a phrase starts near the pose held before it.
    let chosen = choose_units_by(candidates, total, start, continuation_cost);
    let width = slice.blend_poses.min(UNIT_POSES / 2);
    let dt = 1.0 / rate;
    let mut kf = Keyframes {
        times: Vec::with_capacity(total * UNIT_POSES + 2 * phrases.len() + 16),
        poses: Vec::with_capacity(total * UNIT_POSES + 2 * phrases.len() + 16),
        held: *start,
        holds: Vec::new(),
    };
    let mut warps = Vec::with_capacity(total);
    let mut used = 0;
    for (i, phrase) in phrases.iter().enumerate() {
        kf.rest_in_pauses(long_pauses, phrase.from_s, slice, settings);
        kf.hold_until(phrase.from_s);
        let mut poses = finite_poses(&kf.held, &chosen[used..used + phrase.units]);
        used += phrase.units;
        for j in (UNIT_POSES..poses.len()).step_by(UNIT_POSES) {
            blend_junction(&mut poses, j, width);
        }
        // The preparation: from the held pose into the phrase, sized for the speed cap at
        // the warped spacing of its keyframes; it must fit in the phrase.
        let warped = SliceSettings {
            pose_rate_hz: rate / phrase.warp,
            ..*slice
        };
        let fade = fade_poses(&kf.held, &poses[0], &warped);
        if fade > poses.len() {
            return Err(TooShort { beat: i });
        }
        for (k, pose) in poses.iter_mut().enumerate().take(fade) {
            *pose = lerp_pose(&kf.held, pose, smoothstep((k + 1) as f32 / fade as f32));
        }
        let n = poses.len();
        for (k, pose) in poses.into_iter().enumerate() {
            let t = if k + 1 == n {
                phrase.beat_s
            } else {
                phrase.from_s + (k + 1) as f32 * dt * phrase.warp
            };
            kf.times.push(t);
            kf.poses.push(pose);
            kf.held = pose;
        }
        warps.extend(std::iter::repeat_n(phrase.warp, phrase.units));
        kf.hold_until(phrase.beat_s + settings.hold_s);
    }
    // The end: at rest with the voice, after the last hold (in a long pause after it
    // where there is one).
    let rested = kf.rest_in_pauses(long_pauses, duration_s, slice, settings);
    let mut gestures_end = rested;
    if kf.held == REST_POSE {
        kf.hold_until(duration_s);
    } else {
        let to_rest = rest_trajectory(&kf.held, slice.speed_cap, rate);
        let from = duration_s - to_rest.duration();
        if from < kf.last_s() {
            return Err(TooShort {
                beat: beats.len() - 1,
            });
        }
        kf.hold_until(from);
        gestures_end = Some(kf.times.len());
        kf.append(from, &to_rest);
    }
    if let Some(last) = kf.times.last_mut() {
        *last = duration_s;
    }
    if let Some(last) = kf.poses.last_mut() {
        *last = REST_POSE;
    }
    let gesture_poses = gestures_end.unwrap_or(kf.times.len());
    // The last keyframe is the end at rest, wherever the robot got to before it.
    let n = kf.times.len();
    kf.holds.retain(|&k| k + 1 < n);
    Ok(BeatPlan {
        sliced: Sliced {
            trajectory: Trajectory {
                times: kf.times,
                poses: kf.poses,
            },
            gesture_poses,
            holds: kf.holds,
        },
        beats: beats.to_vec(),
        warps,
    })
}

// -------------------------------------------------------------------------------------
// Measures.

/// Settings of the measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasureSettings {
    /// Rate the trajectory is resampled at to find its kinematic beats, Hz (ALMotion's
    /// 20 ms cycle, the sim's).
    pub beat_rate_hz: f32,
    /// A kinematic beat is below every speed within this much either side, s (AIST++'s
    /// `order` of 10 frames at 60 fps).
    pub beat_window_s: f32,
    /// The score's tolerance σ, s.
    pub sigma_s: f32,
    /// Rate the joint speed and jerk are measured at, Hz (the pose rate: jerk of a
    /// trajectory followed linearly between keyframes grows with the square of the rate
    /// it is sampled at, so only figures at one rate compare).
    pub figures_rate_hz: f32,
}

impl Default for MeasureSettings {
    fn default() -> Self {
        Self {
            beat_rate_hz: 50.0,
            beat_window_s: 1.0 / 6.0,
            sigma_s: 0.1,
            figures_rate_hz: crate::timing::DEFAULT_POSE_RATE_HZ,
        }
    }
}

/// What [`beat_figures`] measures of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeatFigures {
    /// AIST++'s beat alignment score with the speech beats, 0 ..= 1.
    pub score: f32,
    /// Kinematic beats found.
    pub motion_beats: usize,
    /// Kinematic beats a second of trajectory.
    pub beats_per_s: f32,
    /// 99th percentile of the joints' speeds (all but the hands), rad/s.
    pub p99_speed: f32,
    /// 99th percentile of the joints' absolute jerk (third difference x rate³), rad/s³.
    pub p99_jerk: f32,
}

/// `trajectory`, followed from `start` as ALMotion follows it (linear between
/// keyframes), sampled at `rate_hz` from 0 to its end.
pub fn resample(start: &JointPose, trajectory: &Trajectory, rate_hz: f32) -> Vec<JointPose> {
    let rate = f64::from(rate_hz.max(1.0));
    let samples = (f64::from(trajectory.duration()) * rate).floor().max(0.0) as usize + 1;
    (0..samples)
        .map(|k| trajectory_at(start, trajectory, k as f64 / rate))
        .collect()
}

/// Where Pepper's two hands are at `pose` (torso frame, m), through its own arm chain.
fn hands(pose: &JointPose) -> [nalgebra::Point3<f64>; 2] {
    [Side::Left, Side::Right].map(|side| arm_points(&ArmAngles::from_pose(pose, side), side).hand)
}

/// How fast Pepper's hands move between consecutive `samples` taken at `rate_hz` (value
/// `k` between samples `k` and `k + 1`): the norm of the two hands' velocities through
/// the arm chain, m/s. The hands, not the joints, because they are what a person watching
/// follows: a shoulder and an elbow turning at once can keep the joints' speed up while
/// the hand all but stops, and a joint at constant speed swings the hand faster or
/// slower as the arm is straight or bent.
pub fn hands_speed(samples: &[JointPose], rate_hz: f32) -> Vec<f32> {
    let at: Vec<[nalgebra::Point3<f64>; 2]> = samples.iter().map(hands).collect();
    at.windows(2)
        .map(|w| {
            let moved = (w[1][0] - w[0][0]).norm_squared() + (w[1][1] - w[0][1]).norm_squared();
            moved.sqrt() as f32 * rate_hz
        })
        .collect()
}

/// Indices of the local minima of `values`: a run of equal values (to 1e-4, relative
/// above 1, so a constant speed's rounding makes no minima) strictly below every other value within `window` either side, with at least
/// one on each side; reported at the run's start.
pub fn local_minima(values: &[f32], window: usize) -> Vec<usize> {
    let window = window.max(1);
    let same = |a: f32, b: f32| (a - b).abs() <= 1e-4 * a.abs().max(1.0);
    let mut out = Vec::new();
    let mut a = 0;
    while a < values.len() {
        let v = values[a];
        let mut c = a;
        while c + 1 < values.len() && same(values[c + 1], v) {
            c += 1;
        }
        let before = &values[a.saturating_sub(window)..a];
        let after = &values[(c + 1).min(values.len())..(c + 1 + window).min(values.len())];
        let below = |x: &f32| *x > v && !same(*x, v);
        if !before.is_empty()
            && !after.is_empty()
            && before.iter().all(below)
            && after.iter().all(below)
        {
            out.push(a);
        }
        a = c + 1;
    }
    out
}

/// The kinematic beats of `trajectory` followed from `start`, s: local minima of the
/// hands' speed ([`hands_speed`], [`local_minima`]) on the trajectory resampled at
/// `settings.beat_rate_hz`, each at the middle of its speed sample's interval.
pub fn kinematic_beats(
    start: &JointPose,
    trajectory: &Trajectory,
    settings: &MeasureSettings,
) -> Vec<f32> {
    let rate = settings.beat_rate_hz.max(1.0);
    let speed = hands_speed(&resample(start, trajectory, rate), rate);
    let window = (settings.beat_window_s * rate).round().max(1.0) as usize;
    local_minima(&speed, window)
        .into_iter()
        .map(|k| (k as f32 + 0.5) / rate)
        .collect()
}

/// AIST++'s beat alignment score: the mean over `motion_beats` of
/// `exp(-d² / (2 sigma²))`, `d` the distance to the nearest of `speech_beats`. 0 without
/// motion beats (as AIST++) or without speech beats.
pub fn beat_align_score(motion_beats: &[f32], speech_beats: &[f32], sigma_s: f32) -> f32 {
    if motion_beats.is_empty() || speech_beats.is_empty() {
        return 0.0;
    }
    let two_var = 2.0 * sigma_s * sigma_s;
    let total: f32 = motion_beats
        .iter()
        .map(|m| {
            let d = speech_beats
                .iter()
                .map(|s| (m - s).abs())
                .fold(f32::INFINITY, f32::min);
            (-d * d / two_var).exp()
        })
        .sum();
    total / motion_beats.len() as f32
}

/// Beats a second over `duration_s` (0 for no duration).
pub fn beats_per_second(beats: &[f32], duration_s: f32) -> f32 {
    if duration_s > 0.0 {
        beats.len() as f32 / duration_s
    } else {
        0.0
    }
}

/// `beats` moved by `offset_s`, wrapping round `0 .. duration_s`, in order: speech with
/// its rhythm kept but its timing against the motion lost.
pub fn shifted_beats(beats: &[f32], offset_s: f32, duration_s: f32) -> Vec<f32> {
    let mut out: Vec<f32> = beats
        .iter()
        .map(|t| (t + offset_s).rem_euclid(duration_s.max(f32::MIN_POSITIVE)))
        .collect();
    out.sort_by(f32::total_cmp);
    out
}

/// `beats` with the intervals between them (the first from 0) played in `order` (a
/// permutation of their indices; indices out of range are skipped): speech with the
/// same intervals in another rhythm.
pub fn permuted_intervals(beats: &[f32], order: &[usize]) -> Vec<f32> {
    let intervals: Vec<f32> = beats
        .iter()
        .scan(0.0, |prev, &t| {
            let d = t - *prev;
            *prev = t;
            Some(d)
        })
        .collect();
    order
        .iter()
        .filter_map(|&i| intervals.get(i))
        .scan(0.0, |t, d| {
            *t += d;
            Some(*t)
        })
        .collect()
}

/// Linear-interpolated percentile `q` (0 ..= 1) of sorted values; NaN for none.
fn percentile(sorted: &[f32], q: f32) -> f32 {
    if sorted.is_empty() {
        return f32::NAN;
    }
    let at = q * (sorted.len() - 1) as f32;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f32)
}

/// The 99th percentiles of the joints' speed and absolute jerk (all joints but the
/// hands, whose opening is no motion of the arm) over `trajectory` followed from
/// `start`, sampled at `rate_hz`.
pub fn speed_and_jerk_p99(start: &JointPose, trajectory: &Trajectory, rate_hz: f32) -> (f32, f32) {
    let rate = rate_hz.max(1.0);
    let samples = resample(start, trajectory, rate);
    let moving: Vec<usize> = PepperJoint::ALL
        .iter()
        .filter(|j| !matches!(j, PepperJoint::LHand | PepperJoint::RHand))
        .map(|j| j.index())
        .collect();
    let mut speeds: Vec<f32> = samples
        .windows(2)
        .flat_map(|w| {
            moving
                .iter()
                .map(move |&i| (w[1][i] - w[0][i]).abs() * rate)
        })
        .collect();
    let mut jerks: Vec<f32> = samples
        .windows(4)
        .flat_map(|w| {
            moving
                .iter()
                .map(move |&i| (w[3][i] - 3.0 * w[2][i] + 3.0 * w[1][i] - w[0][i]).abs())
        })
        .map(|third| third * rate * rate * rate)
        .collect();
    speeds.sort_by(f32::total_cmp);
    jerks.sort_by(f32::total_cmp);
    (percentile(&speeds, 0.99), percentile(&jerks, 0.99))
}

/// The beat alignment of `trajectory` (followed from `start`) with `speech_beats`, its
/// kinematic beats a second, and its p99 joint speed and jerk.
pub fn beat_figures(
    start: &JointPose,
    trajectory: &Trajectory,
    speech_beats: &[f32],
    settings: &MeasureSettings,
) -> BeatFigures {
    let motion = kinematic_beats(start, trajectory, settings);
    let (p99_speed, p99_jerk) = speed_and_jerk_p99(start, trajectory, settings.figures_rate_hz);
    BeatFigures {
        score: beat_align_score(&motion, speech_beats, settings.sigma_s),
        motion_beats: motion.len(),
        beats_per_s: beats_per_second(&motion, trajectory.duration()),
        p99_speed,
        p99_jerk,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::{filter_trajectory, filter_trajectory_holding};
    use gesticulate_runtime::pepper::mirror_pose;
    use gesticulate_runtime::PEPPER_JOINTS;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const RATE: f32 = 15.0;

    /// Seeded test data: the same on every machine.
    fn seeded(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    /// The centre of the synthetic gestures: both forearms raised in front of the body,
    /// the hands apart.
    fn gesture_centre() -> JointPose {
        use PepperJoint::*;
        let mut left = REST_POSE;
        for (j, v) in [
            (LShoulderPitch, 0.9),
            (LShoulderRoll, 0.35),
            (LElbowYaw, -1.2),
            (LElbowRoll, -0.9),
        ] {
            left[j.index()] = v;
        }
        let right = mirror_pose(&left);
        std::array::from_fn(|i| {
            if i < RShoulderPitch.index() {
                left[i]
            } else {
                right[i]
            }
        })
    }

    /// `count` units cut at random times from one smooth motion per joint (two sinusoids
    /// of 0.4 to 1.2 Hz and 0.05 to 0.12 rad about [`gesture_centre`]): snippets of one
    /// gesturing, as the generator's units are of recorded ones.
    fn gesture_units(count: usize, seed: u64) -> Vec<Unit> {
        let mut rng = seeded(seed);
        let centre = gesture_centre();
        let waves: Vec<[(f32, f32, f32); 2]> = (0..PEPPER_JOINTS)
            .map(|_| {
                std::array::from_fn(|_| {
                    (
                        rng.random_range(0.05..0.12),
                        rng.random_range(0.4..1.2),
                        rng.random_range(0.0..std::f32::consts::TAU),
                    )
                })
            })
            .collect();
        (0..count)
            .map(|_| {
                let t0 = rng.random_range(0.0..100.0);
                let mut unit = Unit::default();
                for (k, pose) in unit.poses.iter_mut().enumerate() {
                    let t = t0 + k as f32 / RATE;
                    for (i, v) in pose.iter_mut().enumerate() {
                        let moves = !matches!(i, 0 | 1 | 7 | 13);
                        let wave: f32 = waves[i]
                            .iter()
                            .map(|(a, f, ph)| a * (std::f32::consts::TAU * f * t + ph).sin())
                            .sum();
                        *v = centre[i] + if moves { wave } else { 0.0 };
                    }
                }
                unit
            })
            .collect()
    }

    /// Onsets of stressed syllables from 0.3 s to 0.3 s before the end, `min` to `max`
    /// apart, none inside `pause`.
    fn syllables(duration: f32, min: f32, max: f32, pause: Option<Pause>, seed: u64) -> Vec<f32> {
        let mut rng = seeded(seed);
        let mut out = Vec::new();
        let mut t = 0.3;
        while t < duration - 0.3 {
            if pause.is_none_or(|(s, e)| t < s || t > e) {
                out.push(t);
            }
            t += rng.random_range(min..max);
        }
        out
    }

    /// `unit` with the left hand pressed into the belly all through it, the rest of the
    /// gesture as it was: a unit the safety filter must turn aside.
    fn into_the_body(unit: &mut Unit) {
        use PepperJoint::*;
        for pose in unit.poses.iter_mut() {
            pose[LShoulderRoll.index()] = 0.00873;
            pose[LElbowYaw.index()] = -0.4;
            pose[LElbowRoll.index()] = -1.56;
        }
    }

    /// What the sink asks the generator for: 4 candidates a slot.
    fn candidates_for(duration: f32, seed: u64) -> Vec<Unit> {
        gesture_units(units_needed(duration, RATE) as usize * 4, seed)
    }

    fn plan(units: &[Unit], beats: &[f32], pauses: &[Pause], duration: f32) -> BeatPlan {
        plan_beats(
            &REST_POSE,
            units,
            beats,
            pauses,
            duration,
            &SliceSettings::default(),
            &BeatSettings::default(),
        )
    }

    /// How far the nearest of `times` is from `t`, s.
    fn nearest_s(times: &[f32], t: f32) -> f32 {
        times
            .iter()
            .map(|m| (m - t).abs())
            .fold(f32::INFINITY, f32::min)
    }

    fn filtered(plan: &BeatPlan) -> Trajectory {
        let s = &plan.sliced;
        filter_trajectory_holding(&REST_POSE, &s.trajectory, &s.holds, 0.5).trajectory
    }

    #[test]
    fn beats_land_on_the_stressed_syllables_given() {
        for seed in 1..=6 {
            let duration = 6.0 + seed as f32;
            let speech = syllables(duration, 0.3, 0.7, None, seed);
            let p = plan(&candidates_for(duration, seed), &speech, &[], duration);
            assert!(p.beats.len() >= 4, "{:?}", p.beats);
            // Planned beats are stressed syllables given.
            assert!(p.beats.iter().all(|b| speech.contains(b)), "{:?}", p.beats);
            let motion = kinematic_beats(&REST_POSE, &filtered(&p), &MeasureSettings::default());
            for b in &p.beats {
                let nearest = nearest_s(&motion, *b);
                assert!(
                    nearest <= 1.0 / RATE,
                    "seed {seed}: beat {b} has its nearest speed minimum {nearest} s away; {motion:?}"
                );
            }
        }
    }

    #[test]
    fn a_beat_the_filter_turns_aside_still_stops_on_the_beat() {
        // The left forearm turned in and bent across the body: the units reach into the
        // tablet, so the self-collision check turns strokes aside and the beats' poses are
        // not reached. Held still where the stroke ended, the hands stop on the beat all
        // the same; gone on toward the pose not reached, they would slide through it.
        let settings = MeasureSettings::default();
        let (mut turned_aside, mut slid) = (0, 0);
        for seed in 1..=4 {
            let duration = 6.0;
            let mut units = candidates_for(duration, seed);
            units.iter_mut().for_each(into_the_body);
            let speech = syllables(duration, 0.3, 0.7, None, seed);
            let p = plan(&units, &speech, &[], duration);
            let s = &p.sliced;
            let held = filter_trajectory_holding(&REST_POSE, &s.trajectory, &s.holds, 0.5);
            let unheld = filter_trajectory(&REST_POSE, &s.trajectory, 0.5);
            assert!(
                held.avoided_collisions > 0,
                "seed {seed}: nothing to turn aside"
            );
            let motion = kinematic_beats(&REST_POSE, &held.trajectory, &settings);
            for b in &p.beats {
                let k = s.trajectory.times.iter().position(|t| t == b).unwrap();
                assert!(
                    s.holds.contains(&(k + 1)),
                    "seed {seed}: the beat at {b} is held"
                );
                if held.trajectory.poses[k] == s.trajectory.poses[k] {
                    continue;
                }
                turned_aside += 1;
                assert_eq!(held.trajectory.poses[k + 1], held.trajectory.poses[k]);
                slid += usize::from(unheld.trajectory.poses[k + 1] != unheld.trajectory.poses[k]);
                let nearest = nearest_s(&motion, *b);
                assert!(
                    nearest <= 1.0 / RATE,
                    "seed {seed}: beat {b}, minimum {nearest} s off"
                );
            }
        }
        assert!(turned_aside >= 3, "{turned_aside} beats turned aside");
        assert!(
            slid >= 1,
            "without the holds, {slid} of {turned_aside} slide on"
        );
    }

    #[test]
    fn units_reaching_into_the_body_are_passed_over_for_clear_ones() {
        // Three candidates of each four have the left hand pressed into the belly, as the
        // model's units often reach into Pepper's body, and the robot starts with its hand
        // there: those units are the nearest to go on with, so only what the body costs
        // makes the plan take the fourth. It does, so the filter turns no stroke aside and
        // every beat's pose is the one planned.
        for seed in 1..=4 {
            let duration = 6.0;
            let mut units = candidates_for(duration, seed);
            for (k, unit) in units.iter_mut().enumerate() {
                if k % 4 != 3 {
                    into_the_body(unit);
                }
            }
            let in_the_body = units.iter().filter(|u| poses_in_the_body(u) > 0).count();
            assert_eq!(in_the_body, units.len() - units.len() / 4, "seed {seed}");
            let start = units[0].poses[0];
            let speech = syllables(duration, 0.3, 0.7, None, seed);
            let p = plan_beats(
                &start,
                &units,
                &speech,
                &[],
                duration,
                &SliceSettings::default(),
                &BeatSettings::default(),
            );
            assert!(p.beats.len() >= 3, "seed {seed}: {} beats", p.beats.len());
            let s = &p.sliced;
            let held = filter_trajectory_holding(&start, &s.trajectory, &s.holds, 0.5);
            assert_eq!(held.avoided_collisions, 0, "seed {seed}");
            for b in &p.beats {
                let k = s.trajectory.times.iter().position(|t| t == b).unwrap();
                assert_eq!(
                    held.trajectory.poses[k], s.trajectory.poses[k],
                    "seed {seed}: the beat at {b} s"
                );
            }
        }
    }

    #[test]
    fn a_hold_keeps_the_robot_where_the_step_before_left_it() {
        // A pose too far for one step at the cap, then the same pose again as a hold.
        let mut far = REST_POSE;
        far[PepperJoint::RShoulderPitch.index()] = -1.0;
        let t = Trajectory {
            times: vec![0.1, 0.6],
            poses: vec![far, far],
        };
        let held = filter_trajectory_holding(&REST_POSE, &t, &[1], 0.5).trajectory;
        assert_ne!(held.poses[0], far, "too far for one step");
        assert_eq!(held.poses[1], held.poses[0]);
        let unheld = filter_trajectory(&REST_POSE, &t, 0.5).trajectory;
        assert_eq!(unheld.poses[0], held.poses[0]);
        assert_ne!(
            unheld.poses[1], unheld.poses[0],
            "without the hold it goes on"
        );
    }

    #[test]
    fn every_unit_is_warped_within_bounds() {
        let dt = 1.0 / RATE;
        for seed in 1..=8 {
            let duration = 3.0 + seed as f32;
            let speech = syllables(duration, 0.15 + 0.05 * seed as f32, 0.9, None, seed);
            let p = plan(&candidates_for(duration, seed), &speech, &[], duration);
            assert!(!p.beats.is_empty());
            assert!(!p.warps.is_empty());
            for w in &p.warps {
                assert!(
                    (WARP_MIN - 1e-5..=WARP_MAX + 1e-5).contains(w),
                    "seed {seed}: warp {w}"
                );
            }
            // And the keyframes say so: between two different poses of a phrase, 0.67 to
            // 1.5 pose periods (plus at most a skipped hold keyframe's step).
            let t = &p.sliced.trajectory;
            for k in 1..t.poses.len() {
                if t.poses[k] != t.poses[k - 1] {
                    let step = t.times[k] - t.times[k - 1];
                    assert!(
                        step >= WARP_MIN * dt - 1e-4 && step <= WARP_MAX * dt + MIN_STEP_S,
                        "seed {seed}: step {step} at {}",
                        t.times[k]
                    );
                }
            }
        }
    }

    #[test]
    fn a_pause_gets_a_hold() {
        let (duration, pause) = (9.0, (4.0, 4.8));
        let speech = syllables(duration, 0.3, 0.6, Some(pause), 3);
        let p = plan(&candidates_for(duration, 3), &speech, &[pause], duration);
        assert!(p.beats.iter().any(|b| *b < pause.0) && p.beats.iter().any(|b| *b > pause.1));
        let settings = MeasureSettings::default();
        let samples = resample(&REST_POSE, &filtered(&p), settings.beat_rate_hz);
        let speed = hands_speed(&samples, settings.beat_rate_hz);
        let inside: Vec<f32> = speed
            .iter()
            .enumerate()
            .filter(|(k, _)| {
                let t = *k as f32 / settings.beat_rate_hz;
                t >= pause.0 && t + 1.0 / settings.beat_rate_hz <= pause.1
            })
            .map(|(_, v)| *v)
            .collect();
        assert!(inside.len() > 30, "{}", inside.len());
        assert!(inside.iter().all(|v| *v < 1e-4), "{inside:?}");
        // Without the pause, the hands move through that time.
        let moving = plan(&candidates_for(duration, 3), &speech, &[], duration);
        let samples = resample(&REST_POSE, &filtered(&moving), settings.beat_rate_hz);
        let speed = hands_speed(&samples, settings.beat_rate_hz);
        let rate = settings.beat_rate_hz;
        let during = speed[(pause.0 * rate) as usize..(pause.1 * rate) as usize].iter();
        assert!(during.fold(0.0f32, |a, v| a.max(*v)) > 0.1);
    }

    #[test]
    fn a_long_pause_goes_to_rest() {
        let (duration, pause) = (9.0, (3.0, 5.5));
        let speech = syllables(duration, 0.3, 0.6, Some(pause), 4);
        let p = plan(&candidates_for(duration, 4), &speech, &[pause], duration);
        let t = filtered(&p);
        assert_eq!(trajectory_at(&REST_POSE, &t, 5.2), REST_POSE);
        assert_ne!(trajectory_at(&REST_POSE, &t, 2.9), REST_POSE);
        assert!(p.beats.iter().any(|b| *b > pause.1));
    }

    #[test]
    fn limits_hold_and_the_end_is_rest_with_the_voice() {
        for seed in 1..=6 {
            let duration = 2.0 + 1.5 * seed as f32;
            let speech = syllables(duration, 0.2, 0.6, None, seed);
            let p = plan(&candidates_for(duration, seed), &speech, &[], duration);
            let t = &p.sliced.trajectory;
            assert!(!p.beats.is_empty());
            assert_eq!(t.poses.last(), Some(&REST_POSE));
            assert!((t.duration() - duration).abs() < 1e-4, "{}", t.duration());
            assert!(t.times[0] > 0.0 && t.times.windows(2).all(|w| w[1] > w[0]));
            let f = filter_trajectory(&REST_POSE, t, 0.5);
            for pose in &f.trajectory.poses {
                for j in PepperJoint::ALL {
                    let (v, l) = (pose[j.index()], j.limit());
                    assert!(v >= l.lower && v <= l.upper, "{j:?} = {v}");
                }
            }
            // Sized so the filter has nothing to do: the beats stay where planned.
            assert_eq!(f.clamped_total(), 0, "seed {seed}");
            assert_eq!(f.trajectory.poses.last(), Some(&REST_POSE));
            assert_eq!(f.trajectory.times, t.times);
            // The gestures end where the move to rest begins.
            let g = p.sliced.gesture_poses;
            assert!(g > 0 && g < t.poses.len());
            assert!(t.times[g - 1] >= *p.beats.last().unwrap());
        }
    }

    #[test]
    fn one_to_two_beats_a_second_on_dense_candidates() {
        for seed in 1..=6 {
            let duration = 3.0 + 2.0 * seed as f32;
            let speech = syllables(duration, 0.12, 0.25, None, seed);
            let p = plan(&candidates_for(duration, seed), &speech, &[], duration);
            let rate = beats_per_second(&p.beats, duration);
            println!(
                "{duration} s, {} candidates: {rate:.2} beats/s",
                speech.len()
            );
            assert!((1.0..=2.0).contains(&rate), "seed {seed}: {rate} beats/s");
            assert!(p.beats.windows(2).all(|w| w[1] - w[0] >= 0.5));
        }
    }

    #[test]
    fn without_beats_the_units_are_sliced_as_before() {
        let duration = 5.0;
        let units = candidates_for(duration, 9);
        let slice = SliceSettings::default();
        let chosen = choose_units(&units, units_needed(duration, RATE) as usize, &REST_POSE);
        let before = time_slice(&REST_POSE, &chosen, &slice);
        // No candidates (all function words), or none leaving time for a stroke.
        for beats in [vec![], vec![0.05], vec![f32::NAN, -1.0, 7.0]] {
            let p = plan(&units, &beats, &[], duration);
            assert!(p.beats.is_empty());
            assert_eq!(p.sliced, before);
            assert_eq!(p.warps, vec![1.0; chosen.len()]);
        }
        // A candidate right after a long pause has no time for its stroke: skipped.
        let p = plan(&units, &[1.0, 2.1, 3.0], &[(1.3, 2.0)], duration);
        assert_eq!(p.beats, vec![1.0, 3.0]);
        assert!(plan(&[], &[1.0], &[], duration)
            .sliced
            .trajectory
            .poses
            .is_empty());
    }

    #[test]
    fn planned_beats_align_with_the_speech_better_than_chance_and_the_row_of_units() {
        let settings = MeasureSettings::default();
        let (mut planned, mut shifted, mut shuffled, mut row) = (vec![], vec![], vec![], vec![]);
        let mut planned_rate = vec![];
        for seed in 1..=8 {
            let duration = 6.0 + seed as f32;
            let speech = syllables(duration, 0.3, 0.7, None, 100 + seed);
            let units = candidates_for(duration, seed);
            let p = plan(&units, &speech, &[], duration);
            let t = filtered(&p);
            planned.push(beat_figures(&REST_POSE, &t, &speech, &settings));
            planned_rate.push(beats_per_second(&p.beats, duration));
            for k in 1..=4 {
                let moved = shifted_beats(&speech, k as f32 * duration / 5.0 + 0.13, duration);
                shifted.push(beat_figures(&REST_POSE, &t, &moved, &settings));
            }
            // The intervals in a scrambled order (a fixed stride through them).
            let n = speech.len();
            let stride = (1..n).rev().find(|s| gcd(*s, n) == 1).unwrap_or(1);
            let order: Vec<usize> = (0..n).map(|i| (i * stride + 1) % n).collect();
            let scrambled = permuted_intervals(&speech, &order);
            shuffled.push(beat_figures(&REST_POSE, &t, &scrambled, &settings));
            let today = filtered(&plan(&units, &[], &[], duration));
            row.push(beat_figures(&REST_POSE, &today, &speech, &settings));
        }
        let mean = |v: &[BeatFigures], f: fn(&BeatFigures) -> f32| {
            v.iter().map(f).sum::<f32>() / v.len() as f32
        };
        let report = |name: &str, v: &[BeatFigures]| {
            println!(
                "{name:>10}: score {:.3}  motion beats/s {:.2}  p99 speed {:.2} rad/s  p99 jerk {:.0} rad/s³",
                mean(v, |f| f.score),
                mean(v, |f| f.beats_per_s),
                mean(v, |f| f.p99_speed),
                mean(v, |f| f.p99_jerk)
            );
        };
        report("planned", &planned);
        report("shifted", &shifted);
        report("shuffled", &shuffled);
        report("time_slice", &row);
        let planned_rate = planned_rate.iter().sum::<f32>() / planned_rate.len() as f32;
        println!("planned beats/s {planned_rate:.2}");
        let score = mean(&planned, |f| f.score);
        for (name, other) in [
            ("shifted", &shifted),
            ("shuffled", &shuffled),
            ("time_slice", &row),
        ] {
            let theirs = mean(other, |f| f.score);
            assert!(score > theirs + 0.15, "planned {score} vs {name} {theirs}");
        }
    }

    fn gcd(a: usize, b: usize) -> usize {
        if b == 0 {
            a
        } else {
            gcd(b, a % b)
        }
    }

    #[test]
    fn minima_are_strict_within_the_window_and_a_hold_counts_at_its_start() {
        assert_eq!(local_minima(&[3.0, 2.0, 1.0, 2.0, 3.0], 2), vec![2]);
        assert_eq!(local_minima(&[3.0, 1.0, 1.0, 1.0, 3.0], 1), vec![1]);
        // Edges are no minima (nothing on one side), nor are equal neighbours.
        assert!(local_minima(&[1.0, 2.0, 3.0], 1).is_empty());
        assert!(local_minima(&[3.0, 2.0, 1.0], 1).is_empty());
        assert_eq!(local_minima(&[2.0, 1.0, 2.0, 1.0], 1), vec![1]);
        // A shallow dip next to a deeper one within the window is no beat.
        assert_eq!(local_minima(&[3.0, 2.0, 3.0, 1.0, 3.0], 2), vec![3]);
        assert_eq!(local_minima(&[3.0, 2.0, 3.0, 1.0, 3.0], 1), vec![1, 3]);
        assert!(local_minima(&[], 3).is_empty());
    }

    #[test]
    fn the_score_is_aist_plus_plus_beat_alignment() {
        assert_eq!(beat_align_score(&[1.0, 2.0], &[1.0, 2.0, 3.0], 0.1), 1.0);
        // 0.1 s off at σ 0.1: exp(-1/2); mean with a hit.
        let s = beat_align_score(&[1.1, 2.0], &[1.0, 2.0], 0.1);
        assert!((s - (1.0 + (-0.5f32).exp()) / 2.0).abs() < 1e-5, "{s}");
        // Over motion beats: speech beats nobody moves on do not count.
        assert_eq!(beat_align_score(&[1.0], &[0.2, 1.0, 5.0], 0.1), 1.0);
        assert_eq!(beat_align_score(&[], &[1.0], 0.1), 0.0);
        assert_eq!(beat_align_score(&[1.0], &[], 0.1), 0.0);
        assert_eq!(beats_per_second(&[1.0, 2.0, 3.0], 2.0), 1.5);
        let close = |a: &[f32], b: &[f32]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
        };
        assert!(close(&shifted_beats(&[0.5, 1.5], 1.0, 2.0), &[0.5, 1.5]));
        assert!(close(&shifted_beats(&[0.2, 1.9], 0.5, 2.0), &[0.4, 0.7]));
        assert_eq!(
            permuted_intervals(&[1.0, 1.5, 3.5], &[2, 0, 1]),
            vec![2.0, 3.0, 3.5]
        );
    }

    #[test]
    fn a_hold_after_a_stroke_is_a_kinematic_beat() {
        // A stroke of the left arm to 1 s, held to 1.5 s, another to 2.5 s.
        let mut a = REST_POSE;
        a[PepperJoint::LShoulderPitch.index()] = 0.8;
        let t = Trajectory {
            times: vec![1.0, 1.5, 2.5],
            poses: vec![a, a, REST_POSE],
        };
        let beats = kinematic_beats(&REST_POSE, &t, &MeasureSettings::default());
        assert_eq!(beats.len(), 1, "{beats:?}");
        assert!((beats[0] - 1.01).abs() < 1e-5, "{beats:?}");
    }

    #[test]
    fn speed_and_jerk_of_known_motions() {
        // Constant speed of 0.5 rad/s: no jerk.
        let times: Vec<f32> = (1..=30).map(|k| k as f32 / RATE).collect();
        let poses: Vec<JointPose> = times
            .iter()
            .map(|t| {
                let mut p = REST_POSE;
                p[PepperJoint::RElbowYaw.index()] += 0.5 * t;
                p
            })
            .collect();
        let (speed, jerk) = speed_and_jerk_p99(&REST_POSE, &Trajectory { times, poses }, RATE);
        assert!((speed - 0.5).abs() < 1e-3, "{speed}");
        assert!(jerk < 1e-2, "{jerk}");
        // A step: jerk.
        let step = Trajectory {
            times: vec![0.5, 0.6, 1.0],
            poses: vec![REST_POSE, gesture_centre(), gesture_centre()],
        };
        let (_, jerk) = speed_and_jerk_p99(&REST_POSE, &step, RATE);
        assert!(jerk > 100.0, "{jerk}");
    }
}
