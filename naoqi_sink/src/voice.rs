//! Following the robot's own voice: bookmarks before the words, and the clock they give.
//!
//! The sink plans an utterance on espeak-ng's timing of its words ([`crate::rhythm`]),
//! but the robot speaks with its own voice, at its own rate, with its own pauses. So the
//! text the robot is sent carries a NAOqi bookmark (`\mrk=N\`) before each word
//! ([`insert_bookmarks`]); the voice raises `ALTextToSpeech/CurrentBookMark` N as it
//! reaches it, and each bookmark heard says where on the plan's clock the voice is
//! ([`VoiceClock`]). The clock maps the plan's seconds to the voice's: anchored at the
//! last bookmark heard, at the rate fitted over all the bookmarks heard, drawn toward the
//! plan's own rate while they span little of it ([`PRIOR_SPAN_S`]). One bookmark alone
//! gives the voice's start delay, not its rate; and a voice's words fall a little apart
//! from espeak-ng's even at the same rate, which a fit over two or three of them would
//! take for a change of rate.
//!
//! The sink re-anchors the rest of the utterance when the voice has drifted: when the
//! next beat (or the gestures' end) would come more than [`REANCHOR_S`] away from where
//! the voice now puts it ([`reanchor_on`]), the plan's remaining keyframes are re-timed
//! ([`retime`]) and sent as a new trajectory from where the robot is: from the robot's
//! place on the plan to the voice's clock by that event ([`VoiceMap::joining`]), on the
//! voice's clock after it. Re-timing, not re-planning, and from where the robot is on the
//! plan, not where the voice is: the gesture in progress goes on, only faster or slower,
//! never back over a stretch already made nor skipping one, so a correction never shows
//! as a jump. The threshold keeps corrections small
//! and rare (a voice at a steady rate other than the plan's is corrected once, when its
//! rate is first known), well inside the 0.3 s a beat may be off its syllable.
//!
//! Everything here is pure: times in, times out.

use crate::follow::trajectory_at;
use crate::robot::Trajectory;
use crate::safety::{filter_trajectory, JointPose};

/// A drift of the next beat beyond this re-anchors the rest of the utterance, s.
pub const REANCHOR_S: f64 = 0.08;
/// How much the plan's own rate counts in the voice's, as seconds of bookmarks: the
/// fitted rate weighs `span / (span + PRIOR_SPAN_S)` after bookmarks spanning `span` s
/// of the plan. (Rate changes inside the text, `\rspd\`, are in the plan already.)
pub const PRIOR_SPAN_S: f64 = 1.0;
/// Shortest span of the plan a rate is fitted over, s: two bookmarks closer than this
/// say more about the words' own lengths than about the voice's rate.
pub const MIN_RATE_SPAN_S: f64 = 0.3;
/// The voice's rate against the plan is taken to lie in this range (NAOqi's speed
/// setting goes from 50 % to 400 %; beyond 2x either way the plan is not worth keeping
/// in step with, and a wild fit is a bookmark lost, not a voice).
pub const RATE_RANGE: (f64, f64) = (0.5, 2.0);
/// How much a join may stretch the motion to the next beat: down to half (the voice is
/// ahead: the hands hurry, as far as the safety filter lets them) and up to four times
/// (the voice is behind: the hands all but wait for it, as a speaker's do in a pre-stroke
/// hold).
pub const JOIN_STRETCH: (f64, f64) = (0.5, 4.0);
/// How far ahead a re-anchored trajectory takes over, s. It reaches the robot a cycle or
/// two after it is planned (the re-anchor's filtering, the network), while the robot goes
/// on with the old one; so the new one's first keyframe is where the old one has the robot
/// this much later, and the re-timing starts from there. Planned from the robot's pose
/// now with a first step of 20 ms, the robot would have moved on by the time it came, and
/// making that up asked more than a joint's top speed (the soak's speed check caught it).
pub const MIN_LEAD_S: f64 = 0.1;

/// The text for the robot, with a bookmark before each word, and when the plan says the
/// voice reaches each bookmark.
#[derive(Debug, Clone, PartialEq)]
pub struct Bookmarked {
    pub text: String,
    /// The first bookmark's number; the k-th (from 0) is `first + k`.
    pub first: u32,
    /// Plan seconds (from the speech's start) of each bookmark, in order.
    pub plan_s: Vec<f32>,
}

/// Puts `\mrk=N\` before each word of `text`; `words` are (byte where the word starts,
/// plan seconds of its start), in order. Numbers start after the highest bookmark the
/// text already has, so that a caller's own bookmarks are never taken for the sink's.
/// A word whose byte is not at a character boundary, past the text, or not after the
/// previous word is left without a bookmark.
pub fn insert_bookmarks(text: &str, words: &[(usize, f32)]) -> Bookmarked {
    let first = highest_bookmark(text).map_or(1, |n| n.saturating_add(1));
    let mut out = String::with_capacity(text.len() + words.len() * 9);
    let mut plan_s = Vec::with_capacity(words.len());
    let mut copied = 0;
    for &(byte, start_s) in words {
        // Each bookmark at its own place, after the one before.
        let after_last = if plan_s.is_empty() {
            byte >= copied
        } else {
            byte > copied
        };
        let usable = after_last
            && byte < text.len()
            && text.is_char_boundary(byte)
            && start_s.is_finite()
            && plan_s.last().is_none_or(|&last| start_s >= last);
        let number = first.checked_add(plan_s.len() as u32);
        let (true, Some(number)) = (usable, number) else {
            continue;
        };
        out.push_str(&text[copied..byte]);
        out.push_str(&format!("\\mrk={number}\\"));
        copied = byte;
        plan_s.push(start_s);
    }
    out.push_str(&text[copied..]);
    Bookmarked {
        text: out,
        first,
        plan_s,
    }
}

/// The highest `\mrk=N\` in `text`, if any (malformed tags are not bookmarks).
fn highest_bookmark(text: &str) -> Option<u32> {
    crate::rhythm::parse_tts_tags(text)
        .ok()?
        .iter()
        .filter_map(|t| match t {
            crate::rhythm::TtsToken::Mark { id } => Some(*id),
            _ => None,
        })
        .max()
}

/// Plan seconds to voice seconds, piecewise linear: from `anchor` to `knee` along the
/// line between them, then on from `knee` at `rate` (voice seconds per plan second; 1.3:
/// the voice is 30 % slower than planned). The voice's clock is a line through the last
/// bookmark heard (anchor and knee one point); a re-anchored trajectory joins the robot
/// where it is to that line by the next beat ([`VoiceMap::joining`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoiceMap {
    /// (plan s, voice s).
    pub anchor: (f64, f64),
    pub knee: (f64, f64),
    pub rate: f64,
}

impl VoiceMap {
    /// The plan as it is: the voice where the plan says.
    pub const PLAN: VoiceMap = VoiceMap::line(0.0, 0.0, 1.0);

    /// The line through (`plan_s`, `voice_s`) at `rate`.
    pub const fn line(plan_s: f64, voice_s: f64, rate: f64) -> VoiceMap {
        VoiceMap {
            anchor: (plan_s, voice_s),
            knee: (plan_s, voice_s),
            rate,
        }
    }

    /// A map that starts where the robot is, `from_plan_s` on the plan at `voice_now_s`,
    /// and reaches `event_plan_s` where `target` puts it (so the robot never goes back
    /// over motion it has made, nor skips any), then follows `target`. The stretch to the
    /// event stays within [`JOIN_STRETCH`]: an event too near to make up for is reached as
    /// near as that allows, and the next bookmark corrects the rest.
    pub fn joining(
        from_plan_s: f64,
        voice_now_s: f64,
        event_plan_s: f64,
        target: &VoiceMap,
    ) -> VoiceMap {
        let span = event_plan_s - from_plan_s;
        let stretch = if span > 0.0 {
            ((target.voice_s(event_plan_s) - voice_now_s) / span)
                .clamp(JOIN_STRETCH.0, JOIN_STRETCH.1)
        } else {
            1.0
        };
        VoiceMap {
            anchor: (from_plan_s, voice_now_s),
            knee: (event_plan_s, voice_now_s + span.max(0.0) * stretch),
            rate: target.rate,
        }
    }

    pub fn voice_s(&self, plan_s: f64) -> f64 {
        let ((p0, v0), (p1, v1)) = (self.anchor, self.knee);
        if plan_s < p1 && p1 > p0 {
            v0 + (plan_s - p0) * (v1 - v0) / (p1 - p0)
        } else {
            v1 + (plan_s - p1) * self.rate
        }
    }

    /// Where on the plan the map is at `voice_s` (its inverse).
    pub fn plan_s(&self, voice_s: f64) -> f64 {
        let ((p0, v0), (p1, v1)) = (self.anchor, self.knee);
        if voice_s < v1 && v1 > v0 && p1 > p0 {
            p0 + (voice_s - v0) * (p1 - p0) / (v1 - v0)
        } else {
            p1 + (voice_s - v1) / self.rate
        }
    }
}

/// Where the voice is on the plan's clock, from the bookmarks it has raised.
#[derive(Debug, Clone, PartialEq)]
pub struct VoiceClock {
    first: u32,
    plan_s: Vec<f32>,
    /// (plan s, voice s) of each bookmark heard, in order.
    heard: Vec<(f64, f64)>,
    /// The last bookmark heard, as an index into `plan_s`.
    last: Option<usize>,
    map: VoiceMap,
}

impl VoiceClock {
    pub fn new(bookmarks: &Bookmarked) -> VoiceClock {
        VoiceClock {
            first: bookmarks.first,
            plan_s: bookmarks.plan_s.clone(),
            heard: Vec::with_capacity(bookmarks.plan_s.len()),
            last: None,
            map: VoiceMap::PLAN,
        }
    }

    /// The voice reached bookmark `number` `voice_s` seconds after the speech started.
    /// False (and nothing changes) for a number not of this utterance or not after the
    /// last one heard (a late or repeated event), or a time before the last one's.
    pub fn heard(&mut self, number: u32, voice_s: f64) -> bool {
        let Some(k) = number.checked_sub(self.first).map(|k| k as usize) else {
            return false;
        };
        let Some(&plan_s) = self.plan_s.get(k) else {
            return false;
        };
        let plan_s = f64::from(plan_s);
        let in_order = self
            .heard
            .last()
            .is_none_or(|&(p, v)| plan_s > p && voice_s >= v);
        if !in_order || !voice_s.is_finite() {
            return false;
        }
        self.heard.push((plan_s, voice_s));
        self.last = Some(k);
        let rate = fitted_rate(&self.heard).map_or(1.0, |(slope, span)| {
            (slope * span + PRIOR_SPAN_S) / (span + PRIOR_SPAN_S)
        });
        self.map = VoiceMap::line(plan_s, voice_s, rate);
        true
    }

    /// The map the bookmarks heard so far give.
    pub fn map(&self) -> VoiceMap {
        self.map
    }

    /// When the next bookmark is overdue at `voice_now_s` (the map had the voice there
    /// already, and it has not said so): the voice is late, at most at that bookmark now,
    /// so the line through it now at the map's rate. None while it is not due, once the
    /// last has come, or before any has (a voice that sends none is not late, it is
    /// silent about it).
    pub fn overdue(&self, voice_now_s: f64) -> Option<VoiceMap> {
        let next = f64::from(*self.plan_s.get(self.last? + 1)?);
        (voice_now_s > self.map.voice_s(next))
            .then(|| VoiceMap::line(next, voice_now_s, self.map.rate))
    }

    pub fn heard_any(&self) -> bool {
        !self.heard.is_empty()
    }

    /// Bookmarks put in the text.
    pub fn bookmarks(&self) -> usize {
        self.plan_s.len()
    }

    /// The plan time of the first bookmark (none: the text has none).
    pub fn first_plan_s(&self) -> Option<f32> {
        self.plan_s.first().copied()
    }

    /// The voice's rate over the whole utterance so far, as the bookmarks alone say
    /// (none: they span too little of it).
    pub fn overall_rate(&self) -> Option<f64> {
        fitted_rate(&self.heard).map(|(slope, _)| slope)
    }

    /// The voice's rate against espeak-ng's estimate, on a plan that was the estimate
    /// scaled by `plan_rate`: the pace to plan the next utterances at (none: the
    /// bookmarks span too little of this one).
    pub fn rate_against_estimate(&self, plan_rate: f64) -> Option<f64> {
        self.overall_rate()
            .map(|r| (r * plan_rate).clamp(RATE_RANGE.0, RATE_RANGE.1))
    }
}

/// The least-squares slope of voice against plan seconds, clamped to [`RATE_RANGE`], and
/// the span of plan the points cover; none when that is less than [`MIN_RATE_SPAN_S`].
fn fitted_rate(window: &[(f64, f64)]) -> Option<(f64, f64)> {
    let span = window.last()?.0 - window.first()?.0;
    if span < MIN_RATE_SPAN_S {
        return None;
    }
    let n = window.len() as f64;
    let (mp, mv) = window
        .iter()
        .fold((0.0, 0.0), |(a, b), &(p, v)| (a + p / n, b + v / n));
    let (sxy, sxx) = window.iter().fold((0.0, 0.0), |(xy, xx), &(p, v)| {
        (xy + (p - mp) * (v - mv), xx + (p - mp) * (p - mp))
    });
    (sxx > 0.0).then(|| ((sxy / sxx).clamp(RATE_RANGE.0, RATE_RANGE.1), span))
}

/// The next of `events_plan_s` (the beats, the gestures' end; sorted) the robot, at
/// `robot_plan_s` on the plan, has still to reach, if following `sent` would put it more
/// than [`REANCHOR_S`] away from where the voice's clock `now` does: the event to
/// re-anchor on. None while the robot keeps in step.
pub fn reanchor_on(
    sent: &VoiceMap,
    now: &VoiceMap,
    events_plan_s: &[f32],
    robot_plan_s: f64,
) -> Option<f64> {
    events_plan_s
        .iter()
        .map(|&e| f64::from(e))
        .find(|&e| e > robot_plan_s)
        .filter(|&e| (now.voice_s(e) - sent.voice_s(e)).abs() > REANCHOR_S)
}

/// The keyframes of `plan` (times in plan seconds from the speech's start) the robot, at
/// `robot_plan_s`, has still to reach, timed from `voice_now_s` by `map`; and how many
/// were dropped from the front (those passed). Each comes at least the filter's shortest
/// step ([`crate::safety::MIN_STEP_S`]) after the one before, the first that long after
/// [`MIN_LEAD_S`] (where the old trajectory hands over): none is skipped, and times
/// strictly increase.
pub fn retime(
    plan: &Trajectory,
    map: &VoiceMap,
    robot_plan_s: f64,
    voice_now_s: f64,
) -> (Trajectory, usize) {
    let mut out = Trajectory::default();
    let mut dropped = 0;
    for (&t, pose) in plan.times.iter().zip(&plan.poses) {
        if f64::from(t) <= robot_plan_s {
            if out.times.is_empty() {
                dropped += 1;
            }
            continue;
        }
        let soonest = out.times.last().map_or(MIN_LEAD_S, |&l| f64::from(l))
            + f64::from(crate::safety::MIN_STEP_S);
        let lead = (map.voice_s(f64::from(t)) - voice_now_s).max(soonest);
        out.times.push(lead as f32);
        out.poses.push(*pose);
    }
    (out, dropped)
}

/// A beat plan kept in step with the voice: the voice's clock, the map the robot's
/// trajectory follows, and what must stay in step. The sink's node feeds it the bookmarks
/// and sends what it returns ([`Following::hear`]); `eval-speech` drives it with a
/// simulated voice ([`followed`]).
#[derive(Debug, Clone)]
pub struct Following {
    pub clock: VoiceClock,
    /// The map the trajectory on the robot follows now.
    pub sent: VoiceMap,
    /// The utterance's whole filtered plan, its times from the speech's start.
    pub plan: Trajectory,
    /// The plan's beats and the end of its gestures (plan s, sorted).
    pub events_s: Vec<f32>,
    /// The plan's poses before the fade into rest.
    pub gesture_poses: usize,
    /// The speech's planned length, s.
    pub speech_s: f32,
}

/// The rest of an utterance re-timed on the voice, to be sent after what the old
/// trajectory has the robot do for [`MIN_LEAD_S`] from now ([`Retimed::after`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Retimed {
    /// The plan's keyframes still ahead, timed from now (the first after [`MIN_LEAD_S`]).
    pub trajectory: Trajectory,
    /// The map it follows.
    pub map: VoiceMap,
    /// Poses of the rest before the fade into rest.
    pub gesture_poses: usize,
    /// The speech still to come as the voice's clock has it, s.
    pub speech_left_s: f64,
    /// The voice's rate, and how far off the next beat would have been, s.
    pub rate: f64,
    pub drift_s: f64,
}

impl Retimed {
    /// The trajectory to send now, `elapsed_s` into `old` (the one the robot follows, from
    /// `old_from`): `old`'s keyframes due from half [`MIN_LEAD_S`] on, the pose it has at
    /// [`MIN_LEAD_S`], then the re-timed rest; and its poses before the fade into rest. The
    /// first step is never shorter than half that, however late the trajectory reaches the
    /// robot within it (a keyframe of `old` due sooner is passed by the straight line to
    /// the next: a few hundredths of a radian of corner at most).
    pub fn after(
        &self,
        old: &Trajectory,
        old_from: &JointPose,
        elapsed_s: f64,
    ) -> (Trajectory, usize) {
        let mut out = Trajectory::default();
        // `old`'s own keyframes due in the second half of the hand-over: a command reaches
        // the robot well within half of it, so it is not past them yet.
        for (&t, pose) in old.times.iter().zip(&old.poses) {
            let lead = f64::from(t) - elapsed_s;
            if (MIN_LEAD_S / 2.0..MIN_LEAD_S - 1e-3).contains(&lead) {
                out.times.push(lead as f32);
                out.poses.push(*pose);
            }
        }
        out.times.push(MIN_LEAD_S as f32);
        out.poses
            .push(trajectory_at(old_from, old, elapsed_s + MIN_LEAD_S));
        let handed_over = out.poses.len();
        out.times.extend(&self.trajectory.times);
        out.poses.extend(&self.trajectory.poses);
        (out, self.gesture_poses + handed_over)
    }
}

impl Following {
    /// Following `plan` (the filtered trajectory sent, times from the speech's start),
    /// whose `beats` (s) and gestures' end (the last of its first `gesture_poses` poses)
    /// must stay in step with the voice reaching `bookmarks`.
    pub fn new(
        bookmarks: &Bookmarked,
        plan: Trajectory,
        beats: &[f32],
        gesture_poses: usize,
        speech_s: f32,
    ) -> Following {
        let mut events_s = beats.to_vec();
        if let Some(&fade_s) = gesture_poses.checked_sub(1).and_then(|i| plan.times.get(i)) {
            events_s.push(fade_s);
        }
        events_s.sort_by(f32::total_cmp);
        Following {
            clock: VoiceClock::new(bookmarks),
            sent: VoiceMap::PLAN,
            plan,
            events_s,
            gesture_poses,
            speech_s,
        }
    }

    /// Takes the bookmarks heard this cycle, (number, voice s); when they moved the
    /// voice's clock (or the next bookmark is overdue: [`VoiceClock::overdue`]) so that
    /// the next beat would be more than [`REANCHOR_S`] off, the rest re-timed to be sent
    /// now (`voice_now_s`); the robot is taken to follow it from then on. A late voice is
    /// so found out before its bookmark comes, while the robot can still wait for it.
    pub fn hear(
        &mut self,
        marks: impl IntoIterator<Item = (u32, f64)>,
        voice_now_s: f64,
    ) -> Option<Retimed> {
        let mut heard = false;
        for (number, voice_s) in marks {
            heard |= self.clock.heard(number, voice_s);
        }
        let voice = if heard {
            self.clock.map()
        } else {
            self.clock.overdue(voice_now_s)?
        };
        // Where the old trajectory has the robot when the new one takes over.
        let handover_s = voice_now_s + MIN_LEAD_S;
        let robot_plan_s = self.sent.plan_s(handover_s);
        // A beat due before the hand-over is left to land as planned; the next bookmark
        // re-anchors after it.
        let robot_now_s = self.sent.plan_s(voice_now_s);
        if self
            .events_s
            .iter()
            .any(|&e| f64::from(e) > robot_now_s && f64::from(e) <= robot_plan_s)
        {
            return None;
        }
        let event_s = reanchor_on(&self.sent, &voice, &self.events_s, robot_plan_s)?;
        let map = VoiceMap::joining(robot_plan_s, handover_s, event_s, &voice);
        let (trajectory, dropped) = retime(&self.plan, &map, robot_plan_s, voice_now_s);
        if trajectory.poses.is_empty() {
            return None;
        }
        let retimed = Retimed {
            trajectory,
            map,
            gesture_poses: self.gesture_poses.saturating_sub(dropped),
            speech_left_s: (map.voice_s(f64::from(self.speech_s)) - voice_now_s).max(0.0),
            rate: voice.rate,
            drift_s: voice.voice_s(event_s) - self.sent.voice_s(event_s),
        };
        self.sent = map;
        Some(retimed)
    }
}

/// What the robot carries out when `plan` (filtered, from `from`, times from the
/// speech's start) is kept in step with a voice that reaches bookmark k of `bookmarks`
/// at `voice_s[k]`, heard at the sink's `cycle_s`: each trajectory sent, until the next
/// took over, as one trajectory from the speech's start. Each re-timed rest is filtered
/// from where the robot is, as the sink does (`speed_cap`). Pure: for measuring the
/// following offline.
pub fn followed(
    following: &mut Following,
    bookmarks: &Bookmarked,
    from: &JointPose,
    voice_s: &[f64],
    cycle_s: f64,
    speed_cap: f32,
) -> Trajectory {
    let (mut current, mut current_from, mut current_start) =
        (following.plan.clone(), *from, 0.0f64);
    let mut done = Trajectory::default();
    let end_s = f64::from(following.plan.duration()) * RATE_RANGE.1 + 1.0;
    let (mut next_mark, mut now) = (0, 0.0f64);
    while now < end_s {
        now += cycle_s;
        let first = next_mark;
        while next_mark < voice_s.len() && voice_s[next_mark] <= now {
            next_mark += 1;
        }
        let heard = (first..next_mark).map(|k| (bookmarks.first + k as u32, voice_s[k]));
        let Some(retimed) = following.hear(heard, now) else {
            continue;
        };

        let here = trajectory_at(&current_from, &current, now - current_start);
        let (rest, _) = retimed.after(&current, &current_from, now - current_start);
        keep_until(&mut done, &current, current_start, now);
        if done.times.last().is_none_or(|&l| l < now as f32) {
            done.times.push(now as f32);
            done.poses.push(here);
        }
        current = filter_trajectory(&here, &rest, speed_cap).trajectory;
        (current_from, current_start) = (here, now);
    }
    keep_until(&mut done, &current, current_start, f64::INFINITY);
    done
}

/// Appends to `done` the keyframes of `trajectory` (started at `start_s`) due before
/// `until_s`, timed from 0.
fn keep_until(done: &mut Trajectory, trajectory: &Trajectory, start_s: f64, until_s: f64) {
    for (&t, pose) in trajectory.times.iter().zip(&trajectory.poses) {
        let at = start_s + f64::from(t);
        if at >= until_s {
            break;
        }
        // A keyframe at the instant of the hand-over before (to f32's precision) is there.
        if done.times.last().is_some_and(|&l| l >= at as f32) {
            continue;
        }
        done.times.push(at as f32);
        done.poses.push(*pose);
    }
}

/// How near the path through `played` (straight between successive poses, as the robot
/// interpolates) passes `pose`: the least, over the path, of the largest joint difference,
/// rad. For the tests of what re-anchoring does to the motion.
#[cfg(test)]
pub(crate) fn path_gap(pose: &JointPose, played: &[JointPose]) -> f32 {
    let gap = |p: &JointPose| {
        p.iter()
            .zip(pose)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max)
    };
    let mut best = played.first().map_or(f32::INFINITY, gap);
    for w in played.windows(2) {
        for k in 1..=50 {
            let f = k as f32 / 50.0;
            let p: JointPose = std::array::from_fn(|j| w[0][j] + (w[1][j] - w[0][j]) * f);
            best = best.min(gap(&p));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::PEPPER_JOINTS;

    const TEXT: &str = "Hello there, \\rspd=80\\my friend.";

    fn words() -> Vec<(usize, f32)> {
        // "Hello" 0, "there," 6, "my" 22, "friend." 25
        vec![(0, 0.0), (6, 0.4), (22, 0.9), (25, 1.2)]
    }

    #[test]
    fn bookmarks_go_before_each_word_and_the_text_is_otherwise_unchanged() {
        let b = insert_bookmarks(TEXT, &words());
        assert_eq!(
            b.text,
            "\\mrk=1\\Hello \\mrk=2\\there, \\rspd=80\\\\mrk=3\\my \\mrk=4\\friend."
        );
        assert_eq!((b.first, b.plan_s.clone()), (1, vec![0.0, 0.4, 0.9, 1.2]));
        // What the robot gets still parses, and says the same words.
        let tagged = crate::rhythm::TaggedText::parse(&b.text).unwrap();
        assert_eq!(tagged.plain(), "Hello there, my friend.");
        let without = b.text.replace(|c: char| c.is_ascii_digit(), "");
        assert_eq!(without.matches("\\mrk=\\").count(), 4);
    }

    #[test]
    fn a_callers_own_bookmarks_keep_their_numbers() {
        let b = insert_bookmarks("\\mrk=7\\Hi you", &[(7, 0.0), (10, 0.3)]);
        assert_eq!(b.first, 8);
        assert_eq!(b.text, "\\mrk=7\\\\mrk=8\\Hi \\mrk=9\\you");
    }

    #[test]
    fn words_at_bad_places_get_no_bookmark() {
        let text = "né là";
        // Byte 2 is inside "é"; 99 is past the end; 0 again is not after the last.
        let b = insert_bookmarks(text, &[(0, 0.0), (2, 0.1), (99, 0.2), (0, 0.3), (4, 0.4)]);
        assert_eq!(b.text, "\\mrk=1\\né \\mrk=2\\là");
        assert_eq!(b.plan_s, vec![0.0, 0.4]);
        assert_eq!(insert_bookmarks("", &[(0, 0.0)]).text, "");
    }

    fn clock(plan_s: &[f32]) -> VoiceClock {
        VoiceClock::new(&Bookmarked {
            text: String::new(),
            first: 1,
            plan_s: plan_s.to_vec(),
        })
    }

    #[test]
    fn one_bookmark_gives_the_delay_and_more_give_the_rate() {
        let mut c = clock(&[0.0, 0.5, 1.0, 1.5]);
        assert_eq!(c.map(), VoiceMap::PLAN);
        assert!(c.heard(1, 0.2));
        assert!(
            (c.map().voice_s(1.0) - 1.2).abs() < 1e-9,
            "rate 1 from a delay"
        );
        // A voice 30 % slower than planned.
        assert!(c.heard(2, 0.2 + 0.65));
        assert!(c.heard(3, 0.2 + 1.3));
        // A second of bookmarks weighs as much as the plan's own rate.
        assert!((c.map().rate - 1.15).abs() < 1e-9, "{:?}", c.map());
        assert!((c.map().voice_s(1.5) - (0.2 + 1.3 + 0.5 * 1.15)).abs() < 1e-9);
        assert!((c.overall_rate().unwrap() - 1.3).abs() < 1e-9);
        assert!(c.heard(4, 0.2 + 1.95));
        assert!((c.map().rate - (1.3 * 1.5 + 1.0) / 2.5).abs() < 1e-9);
    }

    #[test]
    fn a_bookmark_that_does_not_come_when_due_says_the_voice_is_late() {
        let mut c = clock(&[0.0, 0.5, 1.0]);
        assert_eq!(
            c.overdue(3.0),
            None,
            "none heard: a silent voice, not a late one"
        );
        assert!(c.heard(1, 0.1));
        assert_eq!(c.overdue(0.55), None, "bookmark 2 is due at 0.6 s");
        assert_eq!(c.overdue(0.7), Some(VoiceMap::line(0.5, 0.7, 1.0)));
        assert!(c.heard(2, 0.9));
        assert!(c.heard(3, 1.4));
        assert_eq!(c.overdue(9.0), None, "all have come");
    }

    #[test]
    fn late_repeated_foreign_and_wild_bookmarks_change_nothing_or_are_bounded() {
        let mut c = clock(&[0.0, 0.5, 1.0]);
        assert!(!c.heard(0, 0.1), "not of this utterance");
        assert!(!c.heard(9, 0.1), "not of this utterance");
        assert!(c.heard(2, 0.5));
        assert!(!c.heard(1, 0.6), "before the last heard");
        assert!(!c.heard(2, 0.6), "repeated");
        assert!(!c.heard(3, f64::NAN));
        // Bookmark 3 ten seconds late: the rate is bounded, not 20x.
        assert!(c.heard(3, 10.0));
        assert_eq!(c.overall_rate(), Some(RATE_RANGE.1));
        assert!(c.map().rate <= RATE_RANGE.1);
        assert_eq!(c.map().anchor, (1.0, 10.0), "anchored where the voice is");
    }

    #[test]
    fn a_drift_past_the_threshold_at_the_next_beat_asks_for_a_reanchor() {
        let sent = VoiceMap::PLAN;
        let slow = VoiceMap::line(1.0, 1.0, 1.3);
        // The robot at plan 1.0 s; next beat 0.2 s on: 0.06 s off, within the threshold.
        assert_eq!(reanchor_on(&sent, &slow, &[0.5, 1.2, 3.0], 1.0), None);
        // Next beat 0.5 s on: 0.15 s off.
        assert_eq!(reanchor_on(&sent, &slow, &[0.5, 1.5, 3.0], 1.0), Some(1.5));
        // No event left ahead: nothing to keep in step.
        assert_eq!(reanchor_on(&sent, &slow, &[0.5], 1.0), None);
        assert_eq!(reanchor_on(&slow, &slow, &[3.0], 1.0), None);
    }

    #[test]
    fn a_join_starts_where_the_robot_is_and_meets_the_voice_at_the_beat() {
        // The voice is behind: at plan 1.0 s when the robot is at 1.2 s. The robot slows
        // down from where it is (it never goes back), and is on the voice's clock from the
        // beat at 2.0 s on.
        let voice = VoiceMap::line(1.0, 1.5, 1.3);
        let join = VoiceMap::joining(1.2, 1.5, 2.0, &voice);
        assert!((join.voice_s(1.2) - 1.5).abs() < 1e-12);
        assert!((join.voice_s(2.0) - voice.voice_s(2.0)).abs() < 1e-12);
        assert!((join.voice_s(3.0) - voice.voice_s(3.0)).abs() < 1e-12);
        assert!((join.plan_s(1.5) - 1.2).abs() < 1e-12);
        assert!((join.plan_s(join.voice_s(2.5)) - 2.5).abs() < 1e-12);
        // A beat too near to make up for: stretched no more than four times.
        let late = VoiceMap::line(1.0, 9.0, 1.0);
        let join = VoiceMap::joining(1.2, 1.5, 1.4, &late);
        assert!((join.voice_s(1.4) - (1.5 + 0.2 * JOIN_STRETCH.1)).abs() < 1e-12);
    }

    #[test]
    fn the_rest_of_the_plan_is_retimed_from_where_the_robot_is() {
        let plan = Trajectory {
            times: vec![0.5, 1.0, 1.5, 2.0],
            poses: (0..4).map(|i| [i as f32; PEPPER_JOINTS]).collect(),
        };
        let map = VoiceMap::line(1.0, 1.2, 1.5);
        // The robot is past plan 1.0 s: that keyframe is not played again though the
        // voice's clock has it 0.1 s ahead.
        let (rest, dropped) = retime(&plan, &map, 1.05, 1.1);
        assert_eq!(dropped, 2);
        assert_eq!(rest.poses, vec![[2.0; PEPPER_JOINTS], [3.0; PEPPER_JOINTS]]);
        // Plan 1.5 s is voice 1.95 s, 0.85 s from now; plan 2.0 s is 0.75 s after it.
        assert!((rest.times[0] - 0.85).abs() < 1e-6 && (rest.times[1] - 1.6).abs() < 1e-6);
        let (none, dropped) = retime(&plan, &map, 2.0, 9.0);
        assert!(none.poses.is_empty() && dropped == 4);
    }

    #[test]
    fn a_followed_plan_meets_each_beat_where_a_slower_voice_says_it() {
        use gesticulate_runtime::pepper::{PepperJoint, REST_POSE};
        let shoulder = PepperJoint::RShoulderPitch.index();
        let mut plan = Trajectory::default();
        for k in 1..=40 {
            let t = k as f32 * 0.1;
            let mut pose = REST_POSE;
            pose[shoulder] = 0.9 + 0.3 * t.sin();
            plan.times.push(t);
            plan.poses.push(pose);
        }
        let words: Vec<(usize, f32)> = (0..10).map(|k| (k * 3, k as f32 * 0.4)).collect();
        let bookmarks = insert_bookmarks(&"ab ".repeat(10), &words);
        let voice = |plan_s: f64| 0.1 + 1.3 * plan_s;
        let voice_s: Vec<f64> = bookmarks
            .plan_s
            .iter()
            .map(|&p| voice(f64::from(p)))
            .collect();
        let beats = [1.0f32, 2.0, 3.0];
        let mut following = Following::new(&bookmarks, plan.clone(), &beats, 40, 4.0);
        let done = followed(&mut following, &bookmarks, &REST_POSE, &voice_s, 0.02, 1.0);
        assert!(
            done.times.windows(2).all(|w| w[1] > w[0]),
            "time runs forward"
        );
        // Every planned pose is played, or passed within 0.05 rad on the way to a
        // hand-over (a re-anchor takes over 0.1 s on); each beat is played, where the
        // voice is.
        for (t, pose) in plan.times.iter().zip(&plan.poses) {
            let gap = path_gap(pose, &done.poses);
            assert!(gap <= 0.05, "plan pose at {t} s passed {gap} rad away");
            if beats.contains(t) {
                let k = done
                    .poses
                    .iter()
                    .position(|p| p == pose)
                    .expect("the beat played");
                let at = f64::from(done.times[k]);
                // Within 0.2 s: the rate is drawn toward the plan's while few
                // bookmarks are in, and a correction takes over 0.1 s after it is
                // made, so the first beats lead a little.
                assert!(
                    (at - voice(f64::from(*t))).abs() < 0.2,
                    "beat {t} s at {at:.2} s"
                );
            }
        }
        // Not followed, the last beat would be 1 s early.
        assert!(voice(3.0) - 3.0 > 0.9);
    }
}
