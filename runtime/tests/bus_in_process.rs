//! The bus inside one process: typed pub/sub, frames, request/response, the node loop.

use std::time::Duration;

use gesticulate_runtime::bus::{Bus, Flow, LeftoversGuard, Wake};
use gesticulate_runtime::msg::*;
use gesticulate_runtime::services::{self, Delivery};

/// A graph of this test's own (named, not through the environment, which the tests of
/// this binary share as they run side by side); its shared memory goes when the guard
/// drops, after the test's ports (declare it first).
fn isolate(test: &str) -> LeftoversGuard {
    LeftoversGuard(format!("gt{}{}_", std::process::id(), test))
}

#[test]
fn pubsub_newest_and_lossless_and_frames_and_units() {
    let graph = isolate("a");
    let bus = Bus::on_graph(&graph.0, "test").unwrap();
    let mut publisher = bus.publisher(&services::POSE).unwrap();
    let newest = bus.subscriber(&services::POSE, Delivery::Newest).unwrap();
    let lossless = bus.subscriber(&services::POSE, Delivery::Lossless).unwrap();
    for i in 0..10 {
        let mut p = Pose::default();
        p.joints[0] = i as f32;
        p.header.capture_ns = 1000 + i;
        let h = publisher.publish(p).unwrap();
        assert_eq!(h.seq, i);
        assert!(h.publish_ns > 0);
    }
    assert_eq!(newest.latest().unwrap().unwrap().joints[0], 9.0);
    assert!(newest.next().unwrap().is_none());
    let mut got = vec![];
    while let Some(p) = lossless.next().unwrap() {
        got.push(p.header.capture_ns);
    }
    assert_eq!(got, (1000..1010).collect::<Vec<_>>());

    // Frames: written in place, read in place.
    let mut frames = bus.frame_publisher(64 * 48 * 3).unwrap();
    let reader = bus.frame_subscriber().unwrap();
    let header = CameraHeader {
        width: 64,
        height: 48,
        stride: 64 * 3,
        pixel_format: PixelFormat::Bgr8 as u32,
        ..Default::default()
    };
    frames
        .publish(header, |b| {
            b.fill(7);
            Ok(())
        })
        .unwrap();
    let f = reader
        .latest_timeout(Duration::from_secs(1))
        .unwrap()
        .unwrap();
    assert_eq!(f.header().width, 64);
    assert_eq!(f.data().len(), 64 * 48 * 3);
    assert!(f.data().iter().all(|b| *b == 7));
    drop(f);
    // Three frames unread: the reader gets the last, once.
    for fill in [1, 2, 3] {
        frames
            .publish(header, |b| {
                b.fill(fill);
                Ok(())
            })
            .unwrap();
    }
    assert_eq!(reader.latest().unwrap().unwrap().data()[0], 3);
    assert!(reader.latest().unwrap().is_none());
    newest_frame_while_a_publisher_races(&bus, &graph.0, header);

    // Units: with no one serving, a request times out with an error naming the service.
    let server = bus.units_server().unwrap();
    let client = bus.units_client().unwrap();
    let mut out = Vec::new();
    assert_eq!(server.serve_pending(|_, _| Ok(())).unwrap(), 0);
    let err = client
        .request(3, 42, Duration::from_millis(50), &mut out)
        .unwrap_err()
        .to_string();
    assert!(err.contains("gesticulate/units"), "{err}");
    let n = server
        .serve_pending(|req, units| {
            for (i, u) in units.iter_mut().enumerate() {
                u.poses[0][0] = req.seed as f32 + i as f32;
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(
        n, 1,
        "the timed-out request is still answered: nothing is dropped"
    );
}

#[test]
fn node_loop_wakes_on_data_and_ticks() {
    let graph = isolate("b");
    let bus = Bus::on_graph(&graph.0, "loop").unwrap();
    let mut publisher = bus.publisher(&services::HANDS).unwrap();
    let sub = bus
        .subscriber(&services::HANDS, Delivery::Lossless)
        .unwrap();
    let mut ticks = 0;
    let mut seen = 0;
    let stopped = bus
        .run(&[&sub], Some(Duration::from_millis(5)), |wake| {
            match wake {
                Wake::Tick => {
                    ticks += 1;
                    if ticks <= 3 {
                        publisher.publish(Hands::default())?;
                    }
                }
                Wake::Data => {
                    while sub.next()?.is_some() {
                        seen += 1;
                    }
                }
            }
            Ok(if seen >= 3 {
                Flow::Stop
            } else {
                Flow::Continue
            })
        })
        .unwrap();
    assert_eq!(stopped, gesticulate_runtime::bus::Stopped::ByStep);
    assert_eq!(seen, 3);
}

/// A worker thread hands results over a channel and wakes the node loop through the bus:
/// the loop handles each result because it woke on the worker's notifier (its wake count
/// counts only those wakes, not its sweeps for lost wake-ups), and once the loop's node
/// and the worker's have gone, the graph has nothing left.
#[test]
fn a_worker_thread_wakes_the_node_loop() {
    use gesticulate_runtime::bus::{graph_files, remove_prefix_leftovers};
    let graph = isolate("w");
    {
        let bus = Bus::on_graph(&graph.0, "waker").unwrap();
        let (wakeup, waker) = bus.thread_wakeup().unwrap();
        let (results_tx, results) = crossbeam_channel::unbounded::<u32>();
        let (next_tx, next) = crossbeam_channel::unbounded::<()>();
        // Each result only after the loop woke on the one before, so no two wakes merge.
        let worker = std::thread::spawn(move || {
            let waker = waker.connect().unwrap();
            for i in 0..3 {
                if next.recv().is_err() {
                    return;
                }
                results_tx.send(i).unwrap();
                waker.wake().unwrap();
            }
        });
        next_tx.send(()).unwrap();
        let mut got = Vec::new();
        let mut woke_for = Vec::new();
        let mut acknowledged = 0;
        // The period only ends a test whose wakes never come.
        bus.run(&[&wakeup], Some(Duration::from_secs(20)), |wake| {
            assert_eq!(wake, Wake::Data, "no wake from the worker in 20 s");
            while let Ok(r) = results.try_recv() {
                got.push(r);
            }
            if wakeup.wake_count() > acknowledged {
                acknowledged = wakeup.wake_count();
                woke_for.push(got.len());
                let _ = next_tx.send(());
            }
            Ok(if acknowledged >= 3 {
                Flow::Stop
            } else {
                Flow::Continue
            })
        })
        .unwrap();
        worker.join().unwrap();
        while let Ok(r) = results.try_recv() {
            got.push(r);
        }
        assert_eq!(got, [0, 1, 2]);
        assert_eq!(wakeup.wake_count(), 3);
        // Each wake found its result there: none waited for a sweep.
        assert_eq!(woke_for, [1, 2, 3]);
    }
    assert!(
        remove_prefix_leftovers(&graph.0).unwrap(),
        "a node outlived its test"
    );
    assert_eq!(
        graph_files(&graph.0).unwrap(),
        Vec::<std::path::PathBuf>::new()
    );
}

/// A reader asking for the newest frame while another thread publishes as fast as it
/// can: a frame landing between two receives must not make the reader hold two frames
/// (the camera service lends one frame per reader; CI once failed the demo on this
/// with `ExceedsMaxBorrows`).
fn newest_frame_while_a_publisher_races(bus: &Bus, prefix: &str, header: CameraHeader) {
    let reader = bus.frame_subscriber().unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let publishing = {
        let stop = stop.clone();
        let prefix = prefix.to_string();
        std::thread::spawn(move || {
            let bus = Bus::on_graph(&prefix, "racer").unwrap();
            let mut frames = bus.frame_publisher(64 * 48 * 3).unwrap();
            let mut sent = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                frames
                    .publish(header, |b| {
                        b.fill(sent as u8);
                        Ok(())
                    })
                    .unwrap();
                sent += 1;
            }
            sent
        })
    };
    let mut seen = 0;
    let until = std::time::Instant::now() + Duration::from_millis(1500);
    while std::time::Instant::now() < until {
        if let Some(f) = reader.latest().unwrap() {
            assert_eq!(f.data().len(), 64 * 48 * 3);
            seen += 1;
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = publishing.join().unwrap();
    assert!(seen > 0 && sent > 0, "seen {seen} of {sent} frames");
}

/// A writer that leaves part of a message unwritten gets it refused, naming the service
/// and how much was written: nothing uninitialised reaches a reader.
#[test]
fn an_incompletely_written_message_is_refused_not_sent() {
    use gesticulate_runtime::bus::BusError;
    let graph = isolate("c");
    let bus = Bus::on_graph(&graph.0, "incomplete").unwrap();
    let mut frames = bus.frame_publisher(8 * 2 * 3).unwrap();
    let reader = bus.frame_subscriber().unwrap();
    let header = CameraHeader {
        width: 8,
        height: 2,
        stride: 8 * 3,
        pixel_format: PixelFormat::Bgr8 as u32,
        ..Default::default()
    };
    let err = frames
        .publish(header, |b| Ok(b.put(&[1; 10])?))
        .unwrap_err();
    assert!(
        matches!(
            err.downcast_ref::<BusError>(),
            Some(BusError::Incomplete {
                written: 10,
                len: 48,
                ..
            })
        ),
        "{err:#}"
    );
    assert!(err.to_string().contains(services::CAMERA), "{err}");
    assert!(reader.latest().unwrap().is_none());
    // The refused loan went back: the next, whole frame is sent.
    frames
        .publish(header, |b| {
            b.put(&[2; 20])?;
            b.fill(3);
            Ok(())
        })
        .unwrap();
    let frame = reader
        .latest_timeout(Duration::from_secs(1))
        .unwrap()
        .unwrap();
    assert_eq!(&frame.data()[18..22], &[2, 2, 3, 3]);
    drop(frame);

    let mut bytes = bus.bytes_publisher("gesticulate/test/bytes", 16).unwrap();
    let bytes_reader = bus.bytes_subscriber("gesticulate/test/bytes").unwrap();
    bytes.publish(16, 0, true, |w| w.fill(9)).unwrap();
    assert_eq!(bytes_reader.receive().unwrap().unwrap().data(), &[9; 16]);
    let err = bytes
        .publish(16, 0, true, |w| w.put(&[1; 4]).unwrap())
        .unwrap_err();
    assert!(
        matches!(
            err,
            BusError::Incomplete {
                written: 4,
                len: 16,
                ..
            }
        ),
        "{err}"
    );
    assert!(bytes_reader.receive().unwrap().is_none());
}

#[test]
fn a_wait_of_no_time_returns_rather_than_blocking() {
    // iceoryx2's listener took a timeout under a microsecond as none at all and blocked
    // until the next notification: with no publisher, forever.
    let graph = isolate("zero-wait");
    let (done, finished) = std::sync::mpsc::channel();
    let name = graph.0.clone();
    std::thread::spawn(move || {
        let bus = Bus::on_graph(&name, "test").unwrap();
        let bytes = bus.bytes_subscriber("gesticulate/zero-wait").unwrap();
        let skeletons = bus
            .subscriber(&services::SKELETON, Delivery::Lossless)
            .unwrap();
        let waits = (
            bytes.wait(Duration::ZERO).unwrap(),
            skeletons.next_timeout(Duration::from_nanos(300)).unwrap(),
        );
        done.send(waits).unwrap();
    });
    // Generous: a hang is what is tested, not a speed.
    let (woken, none) = finished.recv_timeout(Duration::from_secs(30)).unwrap();
    assert_eq!(woken, 0);
    assert!(none.is_none());
}
