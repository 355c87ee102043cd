//! `gesticulate eval-speech`: how well the sink's gestures beat with the words (issue 16,
//! item 4). For each sentence, espeak-ng's rhythm (its stressed-syllable onsets and
//! pauses) and units from the model, planned twice as the sink plans an utterance: on the
//! beats ([`plan_beats`]) and as today's unaligned row of units ([`time_slice`]), both
//! through the safety filter. Each plan's kinematic beats are scored (AIST++'s beat
//! alignment, [`beat_figures`]) against the onsets, against the onsets shifted in time
//! and against their intervals permuted (the chance levels), beside its beats a second
//! and p99 joint speed and jerk.
//!
//! Then the beat plan against a robot's voice that is not espeak-ng's: 30 % slower, its
//! words where their characters fall (as the libqi stand-in's voice), reaching a bookmark
//! before each word. `slow-plan` is the plan as it is against that voice; `slow-follow`
//! is what the robot carries out when the sink keeps the plan in step with the voice's
//! bookmarks ([`followed`], the sink's own following, at its 20 ms cycle). Both are scored
//! against the stressed syllables where that voice says them.

use std::path::PathBuf;

use crate::fuzz::mutate::Rng;
use gesticulate_generator::model::{default_model_path, Generator};
use gesticulate_naoqi_sink::beats::{
    beat_align_score, beat_figures, kinematic_beats, permuted_intervals, plan_beats, shifted_beats,
    MeasureSettings,
};
use gesticulate_naoqi_sink::config::SinkConfig;
use gesticulate_naoqi_sink::rhythm::{rhythm_from_espeak, SpeechRhythm};
use gesticulate_naoqi_sink::robot::Trajectory;
use gesticulate_naoqi_sink::safety::{filter_trajectory, filter_trajectory_holding};
use gesticulate_naoqi_sink::slicing::{choose_units, time_slice};
use gesticulate_naoqi_sink::timing::units_needed;
use gesticulate_naoqi_sink::voice::{followed, insert_bookmarks, Following};
use gesticulate_runtime::config::load_section;
use gesticulate_runtime::msg::Unit;
use gesticulate_runtime::pepper::REST_POSE;

/// Sentences measured without `--text` beside the demo's three ([`crate::demo::SENTENCES`]):
/// a list, a question, pauses.
const MORE_SENTENCES: [&str; 3] = [
    "We need three things: a camera, a skeleton, and a robot.",
    "Would you like to see how I move when I explain something difficult?",
    "First, look at my hands. Then, watch them stop when I stop talking.",
];
/// Shifted and permuted copies of the speech averaged for the chance levels.
const CHANCE_DRAWS: usize = 16;
/// The other voice's length against espeak-ng's: 30 % slower.
const SLOW_VOICE: f64 = 1.3;
/// The sink's cycle, s: when it takes the bookmarks.
const CYCLE_S: f64 = 0.02;
/// The plans measured, in the table's order.
const PLANS: [&str; 4] = ["beats", "slicer", "slow-plan", "slow-follow"];

#[derive(clap::Args, Debug)]
pub struct EvalSpeechArgs {
    /// A sentence to measure (repeatable); default: the demo's three and three more.
    #[arg(long = "text")]
    pub texts: Vec<String>,
    /// The generator model (default: the shipped one, or $GESTICULATE_MODEL).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Config file whose `[sink]` section sets the slicing, the beats and espeak-ng.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the units and of the chance levels' draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write the rows as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// One plan of one sentence, measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Row {
    pub sentence: usize,
    /// One of [`PLANS`].
    pub plan: &'static str,
    pub speech_s: f32,
    pub stressed_onsets: usize,
    pub score: f32,
    pub score_shifted: f32,
    pub score_permuted: f32,
    pub beats_per_s: f32,
    pub p99_speed: f32,
    pub p99_jerk: f32,
    /// Against the other voice: each planned beat's offset from its syllable there, s
    /// (positive: late).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub beat_offsets_s: Vec<f32>,
    /// Of the plan's beats, how many put the hands where the units had them: the rest
    /// the safety filter turned aside (a pose reaching into the body); 0 of 0 for the
    /// slicer, which plans no beat.
    pub beat_poses: usize,
    pub beat_poses_reached: usize,
}

/// The score of `trajectory`'s kinematic beats against `onsets` shifted at random and
/// with their intervals permuted, each the mean of [`CHANCE_DRAWS`] draws.
fn chance_scores(
    trajectory: &Trajectory,
    onsets: &[f32],
    duration_s: f32,
    measure: &MeasureSettings,
    draws: &mut Rng,
) -> (f32, f32) {
    let motion = kinematic_beats(&REST_POSE, trajectory, measure);
    let (mut shifted, mut permuted) = (0.0, 0.0);
    for _ in 0..CHANCE_DRAWS {
        let offset = duration_s * draws.uniform(0.1, 0.9) as f32;
        let speech = shifted_beats(onsets, offset, duration_s);
        shifted += beat_align_score(&motion, &speech, measure.sigma_s);
        let speech = permuted_intervals(onsets, &draws.permutation(onsets.len()));
        permuted += beat_align_score(&motion, &speech, measure.sigma_s);
    }
    let n = CHANCE_DRAWS as f32;
    (shifted / n, permuted / n)
}

/// A voice `factor` times as long as `rhythm` whose words start where their characters
/// fall in `text` (each stressed onset as far into its word as espeak-ng has it).
struct OtherVoice {
    /// When it reaches each word, s.
    words_s: Vec<f64>,
    /// (espeak-ng's time, this voice's) of each stressed onset of a content word, sorted.
    onsets: Vec<(f32, f32)>,
    length_s: f32,
}

fn character_voice(text: &str, rhythm: &SpeechRhythm, factor: f64) -> OtherVoice {
    let length_s = f64::from(rhythm.duration_s) * factor;
    let chars = |w: &gesticulate_naoqi_sink::rhythm::Word| {
        text.get(w.byte_range.clone())
            .map_or(0, |t| t.chars().count())
    };
    let total = rhythm.words.iter().map(chars).sum::<usize>().max(1) as f64;
    let mut before = 0;
    let starts: Vec<f64> = rhythm
        .words
        .iter()
        .map(|w| {
            let at = length_s * before as f64 / total;
            before += chars(w);
            at
        })
        .collect();
    let mut onsets = Vec::new();
    for (k, w) in rhythm.words.iter().enumerate().filter(|(_, w)| w.content) {
        let (plan_end, voice_end) = rhythm
            .words
            .get(k + 1)
            .map_or((f64::from(rhythm.duration_s), length_s), |n| {
                (f64::from(n.start_s), starts[k + 1])
            });
        let span = (plan_end - f64::from(w.start_s)).max(1e-3);
        for &o in &w.stressed_onsets_s {
            let into = (f64::from(o) - f64::from(w.start_s)) / span;
            onsets.push((o, (starts[k] + into * (voice_end - starts[k])) as f32));
        }
    }
    onsets.sort_by(|a, b| a.0.total_cmp(&b.0));
    OtherVoice {
        words_s: starts,
        onsets,
        length_s: length_s as f32,
    }
}

/// How far each beat of `planned` (its keyframes at `beats`, s, on a plan `plan_rate`
/// times espeak-ng's timing) is, in `played`, from where `voice` says its syllable is:
/// when `played` first reaches the beat's pose, less the voice's time of the onset, s. A
/// beat whose pose is never reached is left out.
fn beat_offsets(
    planned: &Trajectory,
    beats: &[f32],
    plan_rate: f32,
    played: &Trajectory,
    voice: &OtherVoice,
) -> Vec<f32> {
    beats
        .iter()
        .filter_map(|&b| {
            let k = beat_keyframe(planned, b)?;
            let reached = played.poses.iter().position(|p| *p == planned.poses[k])?;
            let (_, said) = voice
                .onsets
                .iter()
                .find(|(o, _)| (o * plan_rate - b).abs() < 1e-3)?;
            Some(played.times[reached] - said)
        })
        .collect()
}

/// One sentence planned on the beats as the sink plans it, through the safety filter.
struct OnTheBeats {
    trajectory: Trajectory,
    beats: Vec<f32>,
    gesture_poses: usize,
    /// How many beats' poses the filtered trajectory reaches as planned.
    beat_poses_reached: usize,
}

/// How many of the beats (keyframes of `planned` at those times, s) `filtered` reaches
/// exactly, rather than somewhere the safety filter turned the hands aside to.
fn beat_poses_reached(planned: &Trajectory, beats: &[f32], filtered: &Trajectory) -> usize {
    beats
        .iter()
        .filter_map(|&b| beat_keyframe(planned, b))
        .filter(|&k| filtered.poses.contains(&planned.poses[k]))
        .count()
}

/// The keyframe of `planned` a beat at `beat_s` ends on: the planner makes every beat a
/// keyframe.
fn beat_keyframe(planned: &Trajectory, beat_s: f32) -> Option<usize> {
    planned
        .times
        .iter()
        .position(|&t| (t - beat_s).abs() < 1e-4)
}

/// `rhythm` planned on the beats as the sink plans it, from units the model makes with
/// `seed`; and those units.
fn plan_on(
    generator: &mut Generator,
    rhythm: &SpeechRhythm,
    seed: u64,
    sink: &SinkConfig,
) -> anyhow::Result<(OnTheBeats, Vec<Unit>)> {
    let slice = sink.slice_settings();
    let slots = units_needed(rhythm.duration_s, slice.pose_rate_hz).max(1);
    let candidates = generator.generate((slots * sink.candidates) as usize, seed)?;
    let pauses: Vec<(f32, f32)> = rhythm.pauses.iter().map(|p| (p.start_s, p.end_s)).collect();
    let plan = plan_beats(
        &REST_POSE,
        &candidates,
        &rhythm.beat_candidates(),
        &pauses,
        rhythm.duration_s,
        &slice,
        &sink.beat,
    );
    let trajectory = filter_trajectory_holding(
        &REST_POSE,
        &plan.sliced.trajectory,
        &plan.sliced.holds,
        sink.speed_cap,
    )
    .trajectory;
    let on_the_beats = OnTheBeats {
        beat_poses_reached: beat_poses_reached(&plan.sliced.trajectory, &plan.beats, &trajectory),
        trajectory,
        beats: plan.beats,
        gesture_poses: plan.sliced.gesture_poses,
    };
    Ok((on_the_beats, candidates))
}

/// Measures every sentence's plans ([`PLANS`]). The sentences are one session to the
/// other voice: as the sink does, each is followed on a plan at the pace the voice took
/// over the ones before
/// ([`gesticulate_naoqi_sink::voice::VoiceClock::rate_against_estimate`]); the first at
/// espeak-ng's.
pub fn rows(args: &EvalSpeechArgs, sink: &SinkConfig) -> anyhow::Result<Vec<Row>> {
    use anyhow::Context;
    let model = args.model.clone().unwrap_or_else(default_model_path);
    let mut generator = Generator::load(&model)?;
    let texts: Vec<String> = if args.texts.is_empty() {
        crate::demo::SENTENCES
            .iter()
            .chain(&MORE_SENTENCES)
            .map(|s| s.to_string())
            .collect()
    } else {
        args.texts.clone()
    };
    let slice = sink.slice_settings();
    let measure = MeasureSettings::default();
    let mut draws = Rng::seeded(args.seed);
    let mut out = Vec::new();
    let mut learned_rate = 1.0f64;
    for (i, text) in texts.iter().enumerate() {
        let rhythm = rhythm_from_espeak(text, &sink.espeak)
            .with_context(|| format!("the rhythm of sentence {}", i + 1))?;
        let duration_s = rhythm.duration_s;
        let onsets = rhythm.beat_candidates();
        let seed = args.seed.wrapping_add(i as u64);
        let filtered = |t: &Trajectory| filter_trajectory(&REST_POSE, t, sink.speed_cap).trajectory;
        let (on_the_beats, candidates) = plan_on(&mut generator, &rhythm, seed, sink)?;
        let slots = units_needed(duration_s, slice.pose_rate_hz).max(1);
        let in_a_row = time_slice(
            &REST_POSE,
            &choose_units(&candidates, slots as usize, &REST_POSE),
            &slice,
        );
        // The plan against the other voice as it is, and a plan at the session's pace so
        // far kept in step with it.
        let slow = character_voice(text, &rhythm, SLOW_VOICE);
        let slow_onsets: Vec<f32> = slow.onsets.iter().map(|o| o.1).collect();
        let paced_rhythm = rhythm.scaled(learned_rate as f32);
        let (paced, _) = plan_on(&mut generator, &paced_rhythm, seed, sink)?;
        let bookmarks = insert_bookmarks(
            text,
            &paced_rhythm
                .words
                .iter()
                .map(|w| (w.byte_range.start, w.start_s))
                .collect::<Vec<_>>(),
        );
        let mut following = Following::new(
            &bookmarks,
            paced.trajectory.clone(),
            &paced.beats,
            paced.gesture_poses,
            paced_rhythm.duration_s,
        );
        let kept_in_step = followed(
            &mut following,
            &bookmarks,
            &REST_POSE,
            &slow.words_s,
            CYCLE_S,
            sink.speed_cap,
        );
        if let Some(rate) = following.clock.rate_against_estimate(learned_rate) {
            learned_rate = rate;
        }
        let on_plan = beat_offsets(
            &on_the_beats.trajectory,
            &on_the_beats.beats,
            1.0,
            &on_the_beats.trajectory,
            &slow,
        );
        let kept = beat_offsets(
            &paced.trajectory,
            &paced.beats,
            paced_rhythm.duration_s / duration_s,
            &kept_in_step,
            &slow,
        );
        let measured = [
            (
                "beats",
                on_the_beats.trajectory.clone(),
                &onsets,
                duration_s,
                Vec::new(),
                (on_the_beats.beats.len(), on_the_beats.beat_poses_reached),
            ),
            (
                "slicer",
                filtered(&in_a_row.trajectory),
                &onsets,
                duration_s,
                Vec::new(),
                (0, 0),
            ),
            (
                "slow-plan",
                on_the_beats.trajectory,
                &slow_onsets,
                slow.length_s,
                on_plan,
                (on_the_beats.beats.len(), on_the_beats.beat_poses_reached),
            ),
            (
                "slow-follow",
                kept_in_step,
                &slow_onsets,
                slow.length_s,
                kept,
                (paced.beats.len(), paced.beat_poses_reached),
            ),
        ];
        for (plan, played, onsets, duration_s, beat_offsets_s, (beat_poses, beat_poses_reached)) in
            measured
        {
            let figures = beat_figures(&REST_POSE, &played, onsets, &measure);
            let (score_shifted, score_permuted) =
                chance_scores(&played, onsets, duration_s, &measure, &mut draws);
            out.push(Row {
                sentence: i + 1,
                plan,
                speech_s: duration_s,
                stressed_onsets: onsets.len(),
                score: figures.score,
                score_shifted,
                score_permuted,
                beats_per_s: figures.beats_per_s,
                p99_speed: figures.p99_speed,
                p99_jerk: figures.p99_jerk,
                beat_offsets_s,
                beat_poses,
                beat_poses_reached,
            });
        }
    }
    Ok(out)
}

/// The rows as the table printed, with a mean row per plan.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "sentence  plan         speech_s  onsets  score  shifted  permuted  beats/s  p99_speed  p99_jerk\n",
    );
    let line = |s: &mut String, name: &str, r: &Row| {
        s.push_str(&format!(
            "{name:<8}  {:<11}  {:>8.2}  {:>6}  {:>5.2}  {:>7.2}  {:>8.2}  {:>7.2}  {:>9.2}  {:>8.0}\n",
            r.plan,
            r.speech_s,
            r.stressed_onsets,
            r.score,
            r.score_shifted,
            r.score_permuted,
            r.beats_per_s,
            r.p99_speed,
            r.p99_jerk
        ));
    };
    for r in rows {
        line(&mut s, &r.sentence.to_string(), r);
    }
    for plan in PLANS {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.plan == plan).collect();
        if mine.is_empty() {
            continue;
        }
        let n = mine.len() as f32;
        let mean = |f: fn(&Row) -> f32| mine.iter().map(|r| f(r)).sum::<f32>() / n;
        let r = Row {
            sentence: 0,
            plan,
            speech_s: mean(|r| r.speech_s),
            stressed_onsets: mine.iter().map(|r| r.stressed_onsets).sum(),
            score: mean(|r| r.score),
            score_shifted: mean(|r| r.score_shifted),
            score_permuted: mean(|r| r.score_permuted),
            beats_per_s: mean(|r| r.beats_per_s),
            p99_speed: mean(|r| r.p99_speed),
            p99_jerk: mean(|r| r.p99_jerk),
            beat_offsets_s: Vec::new(),
            beat_poses: 0,
            beat_poses_reached: 0,
        };
        line(&mut s, "mean", &r);
    }
    let beats: Vec<&Row> = rows.iter().filter(|r| r.plan == "beats").collect();
    if !beats.is_empty() {
        s.push_str(&format!(
            "beats: {} of {} beat poses reached as planned; the safety filter turned the rest aside\n",
            beats.iter().map(|r| r.beat_poses_reached).sum::<usize>(),
            beats.iter().map(|r| r.beat_poses).sum::<usize>(),
        ));
    }
    for plan in ["slow-plan", "slow-follow"] {
        let mut offsets: Vec<f32> = rows
            .iter()
            .filter(|r| r.plan == plan)
            .flat_map(|r| r.beat_offsets_s.iter().map(|o| o.abs()))
            .collect();
        if offsets.is_empty() {
            continue;
        }
        offsets.sort_by(f32::total_cmp);
        let within = offsets.iter().filter(|&&o| o <= 0.3).count();
        s.push_str(&format!(
            "{plan}: {} planned beats off their syllables as the slower voice says them by {:.2} s (median), {:.2} s at worst; {within} within 0.3 s\n",
            offsets.len(),
            offsets[offsets.len() / 2],
            offsets[offsets.len() - 1],
        ));
    }
    s
}

/// Runs `gesticulate eval-speech`.
pub fn eval_speech(args: EvalSpeechArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    let sink: SinkConfig = load_section(args.config.as_deref(), "sink")?;
    sink.validate()?;
    let rows = rows(&args, &sink)?;
    print!("{}", table(&rows));
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
