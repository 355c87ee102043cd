//! The other graphs a bridge has shaken hands with: whether their messages are laid out
//! as ours, and how their monotonic clock relates to ours (NTP-style, from a request's
//! and a response's timestamps), so capture times are re-based across hosts and stale
//! samples are told apart from fresh ones.

use std::collections::HashMap;

use gesticulate_runtime::bus::StopCommand;

use crate::wire::{Reader, SampleHeader, Wire, WireError};

/// Which graph a sample comes from: its host and its shared-memory prefix, so two graphs
/// on one machine (tests, or two robots' graphs side by side) are two origins.
pub type GraphId = u64;

/// The graph id of `machine` (its `/etc/machine-id` or host name) and `prefix`.
pub fn graph_id(machine: &str, prefix: &str) -> GraphId {
    let bytes = machine.bytes().chain([0]).chain(prefix.bytes());
    bytes.fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// A bridge's question in the handshake.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    /// [`crate::wire::layout_fingerprint`] of the asker.
    pub layout: u64,
    pub graph: GraphId,
    /// The asker's monotonic time when it asked (t1).
    pub sent_ns: u64,
}

/// The answer: the answerer's layout and graph, and its clock when the question arrived
/// (t2) and when it answered (t3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HelloReply {
    pub layout: u64,
    pub graph: GraphId,
    pub received_ns: u64,
    pub replied_ns: u64,
}

impl Wire for Hello {
    fn put(&self, out: &mut Vec<u8>) {
        [self.layout, self.graph, self.sent_ns].put(out);
    }
    fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
        let [layout, graph, sent_ns] = <[u64; 3]>::get(r)?;
        Ok(Self {
            layout,
            graph,
            sent_ns,
        })
    }
}

impl Wire for HelloReply {
    fn put(&self, out: &mut Vec<u8>) {
        [self.layout, self.graph, self.received_ns, self.replied_ns].put(out);
    }
    fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
        let [layout, graph, received_ns, replied_ns] = <[u64; 4]>::get(r)?;
        Ok(Self {
            layout,
            graph,
            received_ns,
            replied_ns,
        })
    }
}

/// How a peer's clock relates to ours: `local = remote + offset_ns`, give or take
/// `error_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockOffset {
    pub offset_ns: i64,
    /// Half the round trip spent on the link: the true offset lies within this of
    /// `offset_ns` whatever the split between the two directions.
    pub error_ns: u64,
}

/// NTP's estimate from one exchange: t1 asked (local clock), t2 received and t3
/// answered (remote clock), t4 the answer arrived (local clock).
pub fn clock_offset(t1: u64, t2: u64, t3: u64, t4: u64) -> ClockOffset {
    let (t1, t2, t3, t4) = (t1 as i128, t2 as i128, t3 as i128, t4 as i128);
    // NTP's theta is remote minus local; ours is the other way round.
    let remote_minus_local = ((t2 - t1) + (t3 - t4)) / 2;
    let round_trip = ((t4 - t1) - (t3 - t2)).max(0);
    ClockOffset {
        offset_ns: -remote_minus_local as i64,
        error_ns: (round_trip / 2) as u64,
    }
}

/// Exchanges remembered per peer: the estimate used is the one of least error among
/// them (a delayed exchange has a wide bound and loses to a quick one).
const KEPT_EXCHANGES: usize = 8;

/// What is known of one peer graph.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Peer {
    /// Its messages are laid out as ours; its clock's latest estimates.
    Accepted { recent: Vec<ClockOffset> },
    /// Another message layout: its samples are refused.
    Refused { layout: u64 },
}

impl Peer {
    /// The estimate of least error among the recent exchanges.
    pub fn offset(&self) -> Option<ClockOffset> {
        match self {
            Peer::Accepted { recent } => recent.iter().min_by_key(|o| o.error_ns).copied(),
            Peer::Refused { .. } => None,
        }
    }
}

/// What the handshake learnt from a reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Learnt {
    /// A peer seen for the first time, accepted.
    NewPeer(ClockOffset),
    /// A known peer's clock again.
    Refreshed(ClockOffset),
    /// A peer refused for the first time (say so once).
    NewlyRefused { layout: u64 },
    /// Nothing new (a refused peer again, or our own graph answering).
    Nothing,
}

/// Why an imported sample is not published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drop {
    /// It comes from this very graph (it went out and came back).
    Echo,
    /// From a graph the handshake has not reached yet.
    UnknownPeer,
    /// From a graph of another message layout.
    RefusedPeer,
    /// It spent longer than the bound on its way (a backlog after the link came back).
    Stale { transit_ns: u64 },
}

/// A received sample's capture time on this host's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rebased {
    pub capture_ns: u64,
    /// How long it was on its way, by our clock.
    pub transit_ns: u64,
}

/// The peers of one bridge.
#[derive(Debug, Clone)]
pub struct Peers {
    own: GraphId,
    layout: u64,
    peers: HashMap<GraphId, Peer>,
}

impl Peers {
    pub fn new(own: GraphId, layout: u64) -> Self {
        Self {
            own,
            layout,
            peers: HashMap::new(),
        }
    }

    pub fn own(&self) -> GraphId {
        self.own
    }

    /// Our question, asked at `now_ns`.
    pub fn hello(&self, now_ns: u64) -> Hello {
        Hello {
            layout: self.layout,
            graph: self.own,
            sent_ns: now_ns,
        }
    }

    /// Our answer to `hello`, received at `received_ns` and answered at `now_ns`.
    pub fn answer(&self, received_ns: u64, now_ns: u64) -> HelloReply {
        HelloReply {
            layout: self.layout,
            graph: self.own,
            received_ns,
            replied_ns: now_ns,
        }
    }

    /// Whether an asker's layout is ours (else the answer is a refusal).
    pub fn compatible(&self, hello: &Hello) -> bool {
        hello.layout == self.layout
    }

    /// Takes in `reply` to the question asked at `asked_ns`, arrived at `now_ns`.
    pub fn learn(&mut self, asked_ns: u64, reply: &HelloReply, now_ns: u64) -> Learnt {
        if reply.graph == self.own {
            return Learnt::Nothing;
        }
        if reply.layout != self.layout {
            let before = self.peers.insert(
                reply.graph,
                Peer::Refused {
                    layout: reply.layout,
                },
            );
            return match before {
                Some(Peer::Refused { .. }) => Learnt::Nothing,
                _ => Learnt::NewlyRefused {
                    layout: reply.layout,
                },
            };
        }
        let estimate = clock_offset(asked_ns, reply.received_ns, reply.replied_ns, now_ns);
        match self.peers.get_mut(&reply.graph) {
            Some(Peer::Accepted { recent }) => {
                if recent.len() == KEPT_EXCHANGES {
                    recent.remove(0);
                }
                recent.push(estimate);
                Learnt::Refreshed(estimate)
            }
            _ => {
                self.peers.insert(
                    reply.graph,
                    Peer::Accepted {
                        recent: vec![estimate],
                    },
                );
                Learnt::NewPeer(estimate)
            }
        }
    }

    pub fn get(&self, graph: GraphId) -> Option<&Peer> {
        self.peers.get(&graph)
    }

    /// Accepted peers and their best clock estimates.
    pub fn accepted(&self) -> impl Iterator<Item = (GraphId, ClockOffset)> + '_ {
        self.peers
            .iter()
            .filter_map(|(g, p)| Some((*g, p.offset()?)))
    }

    /// Where a sample received at `now_ns` was captured on our clock, or why it is
    /// dropped: samples from our own graph, from peers not (or not yet) accepted, and
    /// samples that spent longer than `stale_after_ns` on the way.
    pub fn rebase(
        &self,
        header: &SampleHeader,
        now_ns: u64,
        stale_after_ns: u64,
    ) -> Result<Rebased, Drop> {
        if header.origin == self.own {
            return Err(Drop::Echo);
        }
        let offset = match self.peers.get(&header.origin) {
            None => return Err(Drop::UnknownPeer),
            Some(Peer::Refused { .. }) => return Err(Drop::RefusedPeer),
            Some(peer) => peer.offset().ok_or(Drop::UnknownPeer)?,
        };
        let sent_local = header.sent_ns as i128 + offset.offset_ns as i128;
        // Within the offset's error a sample may seem to arrive before it left.
        let transit_ns = (now_ns as i128 - sent_local).max(0) as u64;
        if transit_ns > stale_after_ns {
            return Err(Drop::Stale { transit_ns });
        }
        let capture = (sent_local - header.age_ns as i128).clamp(1, now_ns as i128);
        Ok(Rebased {
            capture_ns: capture as u64,
            transit_ns,
        })
    }

    /// Whether a stop command from `header`'s graph is obeyed here. Never one of our own
    /// graph's (it went out and came back), nor one of a refused layout. A stop is safe
    /// to obey whoever asks: it is taken before the handshake has reached its graph and
    /// however late it comes (stopping late is still stopping). A release lets the robot
    /// move again, so it needs an accepted peer and a fresh sample, like any sample.
    pub fn admit_stop(
        &self,
        header: &SampleHeader,
        command: StopCommand,
        now_ns: u64,
        stale_after_ns: u64,
    ) -> Result<(), Drop> {
        if header.origin == self.own {
            return Err(Drop::Echo);
        }
        match command {
            StopCommand::Stop => match self.peers.get(&header.origin) {
                Some(Peer::Refused { .. }) => Err(Drop::RefusedPeer),
                _ => Ok(()),
            },
            StopCommand::Release => self.rebase(header, now_ns, stale_after_ns).map(|_| ()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAYOUT: u64 = 77;

    #[test]
    fn the_offset_is_exact_for_a_symmetric_link_and_bounded_otherwise() {
        // Remote clock 1 s ahead; 100 us each way; 20 us spent answering.
        let t1 = 5_000;
        let t2 = 1_000_000_000 + t1 + 100_000;
        let t3 = t2 + 20_000;
        let t4 = t1 + 100_000 + 20_000 + 100_000;
        let o = clock_offset(t1, t2, t3, t4);
        assert_eq!(o.offset_ns, -1_000_000_000);
        assert_eq!(o.error_ns, 100_000);
        // 300 us out, 100 us back: the estimate is off by 100 us, within the bound.
        let t2 = 1_000_000_000 + t1 + 300_000;
        let t3 = t2 + 20_000;
        let t4 = t1 + 300_000 + 20_000 + 100_000;
        let o = clock_offset(t1, t2, t3, t4);
        let truth = -1_000_000_000i64;
        assert!((o.offset_ns - truth).unsigned_abs() <= o.error_ns, "{o:?}");
        assert_eq!(o.error_ns, 200_000);
    }

    fn reply(graph: GraphId, layout: u64, remote_now: u64) -> HelloReply {
        HelloReply {
            layout,
            graph,
            received_ns: remote_now,
            replied_ns: remote_now,
        }
    }

    #[test]
    fn a_peer_of_another_layout_is_refused_once_and_its_samples_dropped() {
        let mut peers = Peers::new(1, LAYOUT);
        assert_eq!(
            peers.learn(0, &reply(2, LAYOUT + 1, 10), 20),
            Learnt::NewlyRefused { layout: LAYOUT + 1 }
        );
        assert_eq!(
            peers.learn(0, &reply(2, LAYOUT + 1, 10), 20),
            Learnt::Nothing
        );
        let h = SampleHeader {
            origin: 2,
            sent_ns: 10,
            age_ns: 0,
        };
        assert_eq!(peers.rebase(&h, 20, 1_000), Err(Drop::RefusedPeer));
        assert!(!peers.compatible(&Hello {
            layout: LAYOUT + 1,
            graph: 2,
            sent_ns: 0
        }));
    }

    #[test]
    fn own_unknown_and_stale_samples_are_dropped() {
        let mut peers = Peers::new(1, LAYOUT);
        let mut h = SampleHeader {
            origin: 1,
            sent_ns: 100,
            age_ns: 0,
        };
        assert_eq!(peers.rebase(&h, 100, 1_000), Err(Drop::Echo));
        h.origin = 3;
        assert_eq!(peers.rebase(&h, 100, 1_000), Err(Drop::UnknownPeer));
        // Peer 3's clock reads 1,000,000 more than ours.
        assert!(matches!(
            peers.learn(500, &reply(3, LAYOUT, 1_000_500), 500),
            Learnt::NewPeer(ClockOffset {
                offset_ns: -1_000_000,
                error_ns: 0
            })
        ));
        // Sent at its 1,002,000 (our 2,000), 300 ns old then, arrived at our 2,050.
        h.sent_ns = 1_002_000;
        h.age_ns = 300;
        assert_eq!(
            peers.rebase(&h, 2_050, 1_000),
            Ok(Rebased {
                capture_ns: 1_700,
                transit_ns: 50
            })
        );
        assert_eq!(
            peers.rebase(&h, 5_000, 1_000),
            Err(Drop::Stale { transit_ns: 3_000 })
        );
    }

    #[test]
    fn a_stop_is_taken_from_anyone_else_a_release_only_fresh_from_a_peer() {
        let mut peers = Peers::new(1, LAYOUT);
        let mut h = SampleHeader {
            origin: 1,
            sent_ns: 100,
            age_ns: 0,
        };
        for command in [StopCommand::Stop, StopCommand::Release] {
            assert_eq!(peers.admit_stop(&h, command, 100, 1_000), Err(Drop::Echo));
        }
        h.origin = 3;
        assert_eq!(peers.admit_stop(&h, StopCommand::Stop, 100, 1_000), Ok(()));
        assert_eq!(
            peers.admit_stop(&h, StopCommand::Release, 100, 1_000),
            Err(Drop::UnknownPeer)
        );
        peers.learn(100, &reply(3, LAYOUT, 100), 100);
        assert_eq!(
            peers.admit_stop(&h, StopCommand::Release, 200, 1_000),
            Ok(())
        );
        assert_eq!(
            peers.admit_stop(&h, StopCommand::Release, 90_000, 1_000),
            Err(Drop::Stale { transit_ns: 89_900 })
        );
        assert_eq!(
            peers.admit_stop(&h, StopCommand::Stop, 90_000, 1_000),
            Ok(()),
            "a late stop still stops"
        );
        h.origin = 4;
        peers.learn(100, &reply(4, LAYOUT + 1, 100), 100);
        assert_eq!(
            peers.admit_stop(&h, StopCommand::Stop, 100, 1_000),
            Err(Drop::RefusedPeer)
        );
    }

    #[test]
    fn the_least_uncertain_recent_exchange_wins_and_our_own_answer_is_ignored() {
        let mut peers = Peers::new(1, LAYOUT);
        assert_eq!(peers.learn(0, &reply(1, LAYOUT, 5), 10), Learnt::Nothing);
        // A quick exchange (error 5) then a slow one (error 500).
        peers.learn(0, &reply(2, LAYOUT, 5), 10);
        assert!(matches!(
            peers.learn(0, &reply(2, LAYOUT, 500), 1_000),
            Learnt::Refreshed(_)
        ));
        assert_eq!(peers.get(2).unwrap().offset().unwrap().error_ns, 5);
        for i in 0..KEPT_EXCHANGES as u64 {
            peers.learn(0, &reply(2, LAYOUT, 500 + i), 1_000);
        }
        // The quick one has aged out.
        assert_eq!(peers.get(2).unwrap().offset().unwrap().error_ns, 500);
        assert_eq!(peers.accepted().count(), 1);
    }

    #[test]
    fn graphs_differ_by_machine_and_by_prefix() {
        assert_ne!(graph_id("m1", "a_"), graph_id("m1", "b_"));
        assert_ne!(graph_id("m1", "a_"), graph_id("m2", "a_"));
        assert_eq!(graph_id("m1", "a_"), graph_id("m1", "a_"));
        let h = Hello {
            layout: 1,
            graph: 2,
            sent_ns: 3,
        };
        assert_eq!(
            crate::wire::decode::<Hello>("hello", &crate::wire::encode(&h)).unwrap(),
            h
        );
    }
}
