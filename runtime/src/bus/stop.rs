//! `gesticulate/stop`: the emergency stop, an event service of its own. It carries no
//! data, so nothing queues in front of it: a notification wakes every sink's node loop
//! (and every bridge's) at once, whatever else the graph is busy with.
//!
//! What is asked travels as the iceoryx2 event id: stop, or release (movement allowed
//! again), each either asked on this graph or brought in by a bridge from another graph.
//! A bridge forwards only what was asked here, so a stop never goes back where it came
//! from and two bridges of one graph never feed each other.
//!
//! iceoryx2 keeps the ids a listener has not read as a set, not in order: a stop and a
//! release read together count as a stop (the safe side).

use std::cell::Cell;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use super::error::notify_err;
use super::node_loop::Wakeable;
use super::{Bus, BusError, Ipc};
use crate::services;

/// What a notification on `gesticulate/stop` asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopCommand {
    /// Hold at once, then go to rest; nothing moves the robot until a release.
    Stop,
    /// Movement is allowed again (the robot stays at rest until asked to move).
    Release,
}

/// Where a stop command was asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopOrigin {
    /// On this graph (`gesticulate stop`).
    Local,
    /// On another graph, brought here by a bridge (never sent back out).
    Bridged,
}

/// A stop command as it was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StopSignal {
    pub command: StopCommand,
    pub origin: StopOrigin,
}

impl StopSignal {
    /// The iceoryx2 event id of this signal (0 is iceoryx2's default id, not used).
    const fn event_id(self) -> usize {
        match (self.command, self.origin) {
            (StopCommand::Stop, StopOrigin::Local) => 1,
            (StopCommand::Release, StopOrigin::Local) => 2,
            (StopCommand::Stop, StopOrigin::Bridged) => 3,
            (StopCommand::Release, StopOrigin::Bridged) => 4,
        }
    }

    fn from_event_id(id: usize) -> Option<StopSignal> {
        let (command, origin) = match id {
            1 => (StopCommand::Stop, StopOrigin::Local),
            2 => (StopCommand::Release, StopOrigin::Local),
            3 => (StopCommand::Stop, StopOrigin::Bridged),
            4 => (StopCommand::Release, StopOrigin::Bridged),
            _ => return None,
        };
        Some(StopSignal { command, origin })
    }
}

/// What was read since the last [`StopListener::take`], one flag a signal.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Pending(u8);

impl Pending {
    fn add(self, signal: StopSignal) -> Pending {
        Pending(self.0 | 1 << signal.event_id())
    }

    fn has(self, signal: StopSignal) -> bool {
        self.0 & (1 << signal.event_id()) != 0
    }

    /// The command to act on when `origins` are taken into account: a stop wins over a
    /// release read with it.
    fn command(self, origins: &[StopOrigin]) -> Option<StopCommand> {
        [StopCommand::Stop, StopCommand::Release]
            .into_iter()
            .find(|&command| {
                origins
                    .iter()
                    .any(|&origin| self.has(StopSignal { command, origin }))
            })
    }
}

/// A reader of `gesticulate/stop`: a source of the node loop, and the place its step
/// asks whether a stop came.
pub struct StopListener {
    listener: Listener<Ipc>,
    pending: Cell<Pending>,
}

impl StopListener {
    fn read(&self) {
        let mut pending = self.pending.get();
        let _ = self.listener.try_wait(|activation| {
            if let Some(signal) = StopSignal::from_event_id(activation.id.as_value()) {
                pending = pending.add(signal);
            }
        });
        self.pending.set(pending);
    }

    /// The command asked since the last call, from anywhere (what a sink obeys); a stop
    /// wins over a release. Reads the listener itself, so a step that checks this first
    /// sees a stop even when another source woke it.
    pub fn take(&self) -> Option<StopCommand> {
        self.take_from(&[StopOrigin::Local, StopOrigin::Bridged])
    }

    /// Whether a command waits to be taken (read now, kept for [`StopListener::take`]):
    /// for work that should give up early, such as planning while a stop comes.
    pub fn asked(&self) -> bool {
        self.read();
        self.pending.get() != Pending::default()
    }

    /// The command asked on this graph since the last call (what a bridge sends out).
    pub fn take_local(&self) -> Option<StopCommand> {
        self.take_from(&[StopOrigin::Local])
    }

    fn take_from(&self, origins: &[StopOrigin]) -> Option<StopCommand> {
        self.read();
        self.pending.replace(Pending::default()).command(origins)
    }
}

impl Wakeable for StopListener {
    fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    fn drain(&self) {
        self.read();
    }
}

/// A sender of stop commands on `gesticulate/stop`.
pub struct StopNotifier {
    notifier: Notifier<Ipc>,
}

impl StopNotifier {
    /// Sends `signal` to every listener; returns how many there were (sinks and
    /// bridges of this graph).
    pub fn send(&self, signal: StopSignal) -> Result<usize, BusError> {
        self.notifier
            .notify_with_custom_event_id(EventId::new(signal.event_id()))
            .map_err(notify_err(services::STOP))
    }
}

impl Bus {
    /// A reader of `gesticulate/stop` (sinks, bridges).
    pub fn stop_listener(&self) -> Result<StopListener, BusError> {
        Ok(StopListener {
            listener: self.listener(services::STOP)?,
            pending: Cell::new(Pending::default()),
        })
    }

    /// A sender on `gesticulate/stop` (`gesticulate stop`, bridges).
    pub fn stop_notifier(&self) -> Result<StopNotifier, BusError> {
        Ok(StopNotifier {
            notifier: self.notifier(services::STOP)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [StopSignal; 4] = [
        StopSignal {
            command: StopCommand::Stop,
            origin: StopOrigin::Local,
        },
        StopSignal {
            command: StopCommand::Release,
            origin: StopOrigin::Local,
        },
        StopSignal {
            command: StopCommand::Stop,
            origin: StopOrigin::Bridged,
        },
        StopSignal {
            command: StopCommand::Release,
            origin: StopOrigin::Bridged,
        },
    ];

    #[test]
    fn every_signal_has_its_own_event_id_and_reads_back() {
        for s in ALL {
            assert_eq!(StopSignal::from_event_id(s.event_id()), Some(s));
        }
        assert_eq!(StopSignal::from_event_id(0), None, "iceoryx2's default id");
        assert_eq!(StopSignal::from_event_id(5), None);
    }

    #[test]
    fn a_stop_wins_and_a_bridge_sees_only_what_was_asked_here() {
        let [stop, release, bridged_stop, bridged_release] = ALL;
        let both = [StopOrigin::Local, StopOrigin::Bridged];
        let local = [StopOrigin::Local];
        let p = Pending::default().add(release).add(stop);
        assert_eq!(p.command(&both), Some(StopCommand::Stop));
        let p = Pending::default().add(release).add(bridged_stop);
        assert_eq!(p.command(&both), Some(StopCommand::Stop));
        assert_eq!(p.command(&local), Some(StopCommand::Release));
        let p = Pending::default().add(bridged_stop).add(bridged_release);
        assert_eq!(p.command(&local), None, "never forwarded back out");
        assert_eq!(p.command(&both), Some(StopCommand::Stop));
        assert_eq!(Pending::default().command(&both), None);
    }

    #[test]
    fn a_stop_reaches_every_listener_of_its_graph_with_its_origin() {
        let prefix = format!("gstop{}_", std::process::id());
        let bus = Bus::on_graph(&prefix, "stop_test").unwrap();
        let sink = bus.stop_listener().unwrap();
        let bridge = bus.stop_listener().unwrap();
        let tool = bus.stop_notifier().unwrap();
        assert_eq!(sink.take(), None);
        let [stop, release, bridged_stop, _] = ALL;
        assert_eq!(tool.send(stop).unwrap(), 2, "both listeners notified");
        assert_eq!(sink.take(), Some(StopCommand::Stop));
        assert_eq!(sink.take(), None, "taken once");
        assert_eq!(bridge.take_local(), Some(StopCommand::Stop));
        tool.send(bridged_stop).unwrap();
        assert_eq!(bridge.take_local(), None, "a bridged stop stays here");
        assert_eq!(sink.take(), Some(StopCommand::Stop));
        tool.send(release).unwrap();
        assert_eq!(sink.take(), Some(StopCommand::Release));
    }
}
