//! Skeleton sources: one trait, one backend a sensor. Each backend hands out skeletons
//! already in the skeleton frame with the design's 15 joints; the node paces them, fills
//! their image pixels and publishes them.

use gesticulate_runtime::msg::{Hands, Intrinsics, Skeleton};

use crate::csv::SkeletonFrame;

pub mod allow;
pub mod synthetic;
pub mod udp;

/// A skeleton from a source.
#[derive(Debug, Clone, Copy)]
pub struct SourceFrame {
    pub skeleton: Skeleton,
    /// Time (s) on the source's own timeline, for pacing: the node publishes the frame
    /// when this much time (divided by the speed) has passed since the first frame.
    /// `None` for live sources: publish at once.
    pub due_s: Option<f64>,
    /// What the source saw of the hands with this skeleton (a recording's hand joints),
    /// published on `gesticulate/hands` with the skeleton's capture time.
    pub hands: Option<Hands>,
}

/// What a source has next.
// Returned by value once a frame; boxing the frame would allocate for every one.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Next {
    Frame(SourceFrame),
    /// Nothing yet (a live source waited its poll interval); ask again.
    Idle,
    /// The source is exhausted.
    End,
}

/// A backend that produces skeletons.
pub trait SkeletonSource {
    /// The next skeleton. Live sources block at most a short poll interval, so the node
    /// can notice a stop request.
    fn next_frame(&mut self) -> anyhow::Result<Next>;
}

/// Fills each tracked joint's image pixel (and clears the others) from the intrinsics.
pub fn fill_pixels(skeleton: &mut Skeleton, intrinsics: &Intrinsics) {
    for (i, pixel) in skeleton.pixel.iter_mut().enumerate() {
        let tracked = skeleton.tracked != 0
            && skeleton.confidence[i] > 0.0
            && skeleton.position[i].iter().all(|v| v.is_finite());
        *pixel = tracked
            .then(|| intrinsics.project(skeleton.position[i]))
            .flatten()
            .unwrap_or([f32::NAN; 2]);
    }
}

/// Replays a recording's frames, optionally looping. Pure: the pacing is the node's.
pub struct ReplaySource {
    frames: Vec<SkeletonFrame>,
    /// Per frame, the recording's hands at that frame's time, if any.
    hands: Vec<Option<Hands>>,
    looping: bool,
    next: usize,
    /// Added to recording times on each pass, so looped time keeps growing.
    offset_s: f64,
    /// Time from the last frame of a pass to the first of the next.
    loop_gap_s: f64,
}

impl ReplaySource {
    pub fn new(frames: Vec<SkeletonFrame>, looping: bool) -> Self {
        Self::with_hands(frames, None, looping)
    }

    /// A replay that also gives each frame the hands row at its time (rows on other
    /// times are `import`'s or the loader's error, not met here; a frame without one
    /// gives no hands).
    pub fn with_hands(
        frames: Vec<SkeletonFrame>,
        hands: Option<Vec<(f64, Hands)>>,
        looping: bool,
    ) -> Self {
        let mut rows = hands.unwrap_or_default().into_iter().peekable();
        let hands = frames
            .iter()
            .map(|f| {
                while rows.next_if(|(t, _)| *t < f.t - 5e-4).is_some() {}
                rows.next_if(|(t, _)| (*t - f.t).abs() <= 5e-4)
                    .map(|(_, h)| h)
            })
            .collect();
        // One typical frame interval between passes (the median, robust to gaps).
        let mut dts: Vec<f64> = frames.windows(2).map(|w| w[1].t - w[0].t).collect();
        dts.sort_by(f64::total_cmp);
        let loop_gap_s = dts
            .get(dts.len() / 2)
            .copied()
            .unwrap_or(1.0 / 30.0)
            .max(1e-3);
        Self {
            frames,
            hands,
            looping,
            next: 0,
            offset_s: 0.0,
            loop_gap_s,
        }
    }

    /// Frames in one pass.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

impl SkeletonSource for ReplaySource {
    fn next_frame(&mut self) -> anyhow::Result<Next> {
        if self.next == self.frames.len() {
            if !self.looping || self.frames.is_empty() {
                return Ok(Next::End);
            }
            let (first, last) = (self.frames[0].t, self.frames[self.frames.len() - 1].t);
            self.offset_s += last - first + self.loop_gap_s;
            self.next = 0;
        }
        let f = &self.frames[self.next];
        let hands = self.hands[self.next];
        self.next += 1;
        let mut skeleton = f.skeleton;
        skeleton.source_time = f.t as f32;
        skeleton.header = Default::default();
        Ok(Next::Frame(SourceFrame {
            skeleton,
            due_s: Some(f.t + self.offset_s),
            hands,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::skeleton::SkeletonJoint;

    fn frames() -> Vec<SkeletonFrame> {
        (0..3)
            .map(|i| {
                let mut s = Skeleton::untracked();
                s.tracked = 1;
                s.set_joint(SkeletonJoint::Head, Some([2.0, 0.0, 0.5]), 1.0);
                SkeletonFrame {
                    t: i as f64 * 0.1,
                    skeleton: s,
                }
            })
            .collect()
    }

    fn due(n: Next) -> Option<f64> {
        match n {
            Next::Frame(f) => f.due_s,
            _ => None,
        }
    }

    #[test]
    fn replay_ends_or_loops_with_growing_time() {
        let mut once = ReplaySource::new(frames(), false);
        for _ in 0..3 {
            assert!(matches!(once.next_frame().unwrap(), Next::Frame(_)));
        }
        assert!(matches!(once.next_frame().unwrap(), Next::End));

        let mut looped = ReplaySource::new(frames(), true);
        let times: Vec<f64> = (0..7)
            .map(|_| due(looped.next_frame().unwrap()).unwrap())
            .collect();
        let expected = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        for (t, e) in times.iter().zip(expected) {
            assert!((t - e).abs() < 1e-9, "{times:?}");
        }
        assert!(matches!(
            ReplaySource::new(vec![], true).next_frame().unwrap(),
            Next::End
        ));
    }

    #[test]
    fn pixels_follow_the_intrinsics_and_untracked_joints_have_none() {
        let k = Intrinsics::from_fov(640, 480, 60f32.to_radians());
        let mut s = frames()[0].skeleton;
        fill_pixels(&mut s, &k);
        assert_eq!(
            s.pixel[SkeletonJoint::Head.index()],
            k.project([2.0, 0.0, 0.5]).unwrap()
        );
        assert!(s.pixel[SkeletonJoint::Neck.index()][0].is_nan());
        s.tracked = 0;
        fill_pixels(&mut s, &k);
        assert!(s.pixel.iter().flatten().all(|v| v.is_nan()));
    }
}
