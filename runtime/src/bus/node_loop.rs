//! The node loop ([`Bus::run`]): a node sleeps until one of its sources has data or its
//! period elapses, and stops on its step's word or on SIGINT/SIGTERM. Also the blocking
//! wait of tools, tests and clients ([`wait_until`]).

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use super::{Bus, BusError, Ipc};

/// Something the node loop can wait on.
pub trait Wakeable {
    #[doc(hidden)]
    fn listener(&self) -> &Listener<Ipc>;

    /// Told each time the node loop woke on this source's listener (not on its sweeps for
    /// lost wake-ups).
    #[doc(hidden)]
    fn woke(&self) {}

    /// Reads what the listener holds so that it does not fire again for it: dropped,
    /// unless the source needs the event ids (`gesticulate/stop`).
    #[doc(hidden)]
    fn drain(&self) {
        let _ = self.listener().try_wait(|_| {});
    }
}

/// What woke the node loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// New data arrived on one of the watched ports (drain them).
    Data,
    /// The loop's period elapsed (fires every period, data or not).
    Tick,
}

/// What the step asks the loop to do next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// How a node loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stopped {
    /// The step returned [`Flow::Stop`].
    ByStep,
    /// SIGINT or SIGTERM arrived.
    BySignal,
}

/// Longest a node loop waits before it looks at its sources even without a wake-up (see
/// [`Bus::run`]).
const LOST_WAKEUP_RECOVERY: Duration = Duration::from_millis(50);

fn handle_recovery(
    step: &mut impl FnMut(Wake) -> anyhow::Result<Flow>,
    stopped: &mut Option<Stopped>,
    failure: &mut Option<anyhow::Error>,
) {
    match step(Wake::Data) {
        Ok(Flow::Continue) => {}
        Ok(Flow::Stop) => *stopped = Some(Stopped::ByStep),
        Err(e) => *failure = Some(e),
    }
}

impl Bus {
    /// The node loop: blocks until one of `sources` has new data or `period` elapses,
    /// then calls `step`. Returns when the step says [`Flow::Stop`] or on SIGINT/SIGTERM.
    /// With no period it waits for data only (and for a signal).
    pub fn run(
        &self,
        sources: &[&dyn Wakeable],
        period: Option<Duration>,
        mut step: impl FnMut(Wake) -> anyhow::Result<Flow>,
    ) -> anyhow::Result<Stopped> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(BusError::WaitSetCreate)?;
        let mut guards = Vec::with_capacity(sources.len() + 1);
        for source in sources {
            guards.push(
                waitset
                    .attach_notification(source.listener())
                    .map_err(BusError::WaitSetAttach)?,
            );
        }
        let tick = match period {
            Some(p) => Some(
                waitset
                    .attach_interval(p)
                    .map_err(BusError::WaitSetAttach)?,
            ),
            None => None,
        };
        if guards.is_empty() && tick.is_none() {
            return Err(BusError::NothingToWaitOn.into());
        }
        let mut failure: Option<anyhow::Error> = None;
        let mut stopped = None;
        while stopped.is_none() {
            let mut saw_data = false;
            let mut handle = |id: WaitSetAttachmentId<Ipc>| {
                let wake = match &tick {
                    Some(t) if id.has_event_from(t) => Wake::Tick,
                    _ => {
                        // Drain the listener that fired so it does not fire again for the
                        // same notifications.
                        for (source, guard) in sources.iter().zip(&guards) {
                            if id.has_event_from(guard) {
                                source.drain();
                                source.woke();
                            }
                        }
                        saw_data = true;
                        Wake::Data
                    }
                };
                match step(wake) {
                    Ok(Flow::Continue) => CallbackProgression::Continue,
                    Ok(Flow::Stop) => {
                        stopped = Some(Stopped::ByStep);
                        CallbackProgression::Stop
                    }
                    Err(e) => {
                        failure = Some(e);
                        CallbackProgression::Stop
                    }
                }
            };
            let result =
                waitset.wait_and_process_once_with_timeout(&mut handle, LOST_WAKEUP_RECOVERY);
            if failure.is_none() && stopped.is_none() && !saw_data && !sources.is_empty() {
                // iceoryx2 0.10 can lose a wake-up (a notification raced with the
                // listener's drain leaves it "notified" with nothing to read, and later
                // notifications are then not sent). Draining every listener clears that
                // state, and a Data step picks up whatever arrived unannounced: a lost
                // wake-up costs at most LOST_WAKEUP_RECOVERY, never a stalled node.
                for source in sources {
                    source.drain();
                }
                handle_recovery(&mut step, &mut stopped, &mut failure);
            }
            if let Some(e) = failure.take() {
                return Err(e);
            }
            match result {
                Ok(iceoryx2::waitset::WaitSetRunResult::TerminationRequest) => {
                    stopped = Some(Stopped::BySignal)
                }
                Ok(_) => {}
                Err(e) => return Err(BusError::WaitSetRun(e).into()),
            }
        }
        Ok(stopped.unwrap_or(Stopped::ByStep))
    }

    /// Sleeps up to `duration`; false when SIGINT/SIGTERM asks this process to stop.
    pub fn sleep(&self, duration: Duration) -> bool {
        self.node.wait(duration).is_ok()
    }
}

/// Longest single sleep of [`wait_until`]: a lost wake-up (see [`Bus::run`]) costs at
/// most this much.
const WAIT_SLICE: Duration = Duration::from_millis(50);

/// The shortest wait handed to an iceoryx2 listener. Its unix-socket waiter sets the
/// timeout as `SO_RCVTIMEO`, at microsecond resolution, where zero means no timeout: a wait
/// of less than a microsecond blocked until the next notification, and forever when none
/// came (a test hung on it, its deadline a few hundred nanoseconds away).
const SHORTEST_WAIT: Duration = Duration::from_micros(10);

/// `timeout` as handed to a listener's `timed_wait` (see [`SHORTEST_WAIT`]).
pub(crate) fn listener_timeout(timeout: Duration) -> Duration {
    timeout.max(SHORTEST_WAIT)
}

/// Polls `poll` until it gives a value or `timeout` passes, sleeping on `listener`
/// between tries (never spinning). The blocking form for tools, tests and clients; nodes
/// use [`Bus::run`].
pub(crate) fn wait_until<T>(
    listener: &Listener<Ipc>,
    timeout: Duration,
    mut poll: impl FnMut() -> Result<Option<T>, BusError>,
) -> Result<Option<T>, BusError> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = poll()? {
            return Ok(Some(v));
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(None);
        }
        let _ = listener.timed_wait(|_| {}, listener_timeout(left.min(WAIT_SLICE)));
    }
}
