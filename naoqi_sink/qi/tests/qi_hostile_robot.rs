//! A hostile robot: a fake peer on 127.0.0.1 that answers the sink's `authenticate` (or
//! its first call after the login) with what any machine at the robot's address could
//! send. The client must come back with an error, within a bounded time and memory,
//! never a panic, a stack overflow or a multi-GB allocation.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use gesticulate_qi::hostile::{self, CLASSES};
use gesticulate_qi::message::{read_message, Address, Message, MessageKind, MAX_PAYLOAD};
use gesticulate_qi::session::CONNECT_TIMEOUT;
use gesticulate_qi::{CertificateCheck, Endpoint, QiError, Session};

/// Longer than any wait of the client (the login's timeout): past it, the client hangs.
const HANG: Duration = Duration::from_secs(60);

/// What the fake robot does once it has read the client's `authenticate` call (with its
/// message id). It keeps the connection open afterwards until the client closes it, so
/// the client must judge the reply itself, not learn from a closed socket.
type Answer = Box<dyn FnOnce(&mut TcpStream, u32) + Send>;

/// A fake robot for one connection.
fn hostile_robot(answer: Answer) -> (Endpoint, JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let robot = std::thread::spawn(move || {
        let (mut socket, _) = listener.accept().unwrap();
        let call = read_message(&mut socket).unwrap();
        answer(&mut socket, call.address.id);
        // Until the client gives up and closes.
        let mut sink = [0u8; 4096];
        while matches!(socket.read(&mut sink), Ok(n) if n > 0) {}
    });
    let endpoint = Endpoint::parse(&format!("tcp://127.0.0.1:{port}")).unwrap();
    (endpoint, robot)
}

/// Connects to a robot answering with `answer`; the error the client returns.
fn connect_to(answer: Answer) -> QiError {
    connect_to_robot(hostile_robot(answer))
}

fn connect_to_robot((endpoint, robot): (Endpoint, JoinHandle<()>)) -> QiError {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ =
            tx.send(Session::connect(&endpoint, None, &CertificateCheck::AcceptAny).map(|_| ()));
    });
    let result = rx
        .recv_timeout(HANG)
        .expect("the client neither logged in nor gave up");
    robot.join().unwrap();
    result.expect_err("logged in to a hostile robot")
}

/// The peak resident memory of this test process, from /proc.
fn peak_rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    let kb: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kb * 1024
}

/// The original bug allocated 4–8 GB; a hostile reply now costs at most the 8 MiB frame
/// and the 64 MiB decoding budget, whatever ran alongside in this process.
const PEAK_RSS_LIMIT: u64 = 1 << 30;

/// Whether the client can only wait on `frame` as the reply to message `id`: it is
/// less than a header, or a well-formed header whose payload has not all come, or a
/// message that is no reply to `id` (an event, a post: ignored, as libqi ignores them).
fn can_only_wait_on(frame: &[u8], id: u32) -> bool {
    let Some((header, payload)) = frame.split_first_chunk::<28>() else {
        return true;
    };
    match Message::decode_header(header) {
        Err(_) => false,
        Ok(h) => {
            payload.len() < h.size as usize
                || h.address.id != id
                || !matches!(
                    h.kind,
                    MessageKind::Reply | MessageKind::Error | MessageKind::Canceled
                )
        }
    }
}

/// Every class of hostile reply but bit flips (which may hit a byte nothing checks),
/// three seeds each, at the same time: the client refuses each, at once unless the
/// frame leaves it nothing to judge yet (a cut frame, see below), then after the
/// login's timeout.
#[test]
fn hostile_replies_to_authenticate_are_errors() {
    let clients: Vec<_> = (0..3 * CLASSES.len() as u64)
        .filter(|&seed| hostile::reply_frame(seed, 0).class != "bit-flips")
        .map(|seed| {
            std::thread::spawn(move || {
                let (tx, rx) = mpsc::channel();
                // The generator's own robot, as the fuzz tool runs it.
                let listener = TcpListener::bind("127.0.0.1:0").unwrap();
                let port = listener.local_addr().unwrap().port();
                let robot = std::thread::spawn(move || {
                    hostile::serve_one_login(&listener, |id| {
                        let frame = hostile::reply_frame(seed, id).bytes;
                        let _ = tx.send(can_only_wait_on(&frame, id));
                        frame
                    })
                    .unwrap();
                });
                let endpoint = Endpoint::parse(&format!("tcp://127.0.0.1:{port}")).unwrap();
                let e = connect_to_robot((endpoint, robot));
                (seed, e, rx.recv().unwrap())
            })
        })
        .collect();
    let mut refused = 0;
    for client in clients {
        let (seed, e, may_time_out) = client.join().unwrap();
        let class = hostile::reply_frame(seed, 0).class;
        assert!(
            may_time_out || !matches!(e, QiError::Timeout { .. }),
            "seed {seed} ({class}) was not recognized: {e}"
        );
        assert!(e.to_string().len() < 400, "seed {seed} ({class}): {e}");
        refused += 1;
    }
    println!("{refused} hostile replies refused");
    assert!(peak_rss_bytes() < PEAK_RSS_LIMIT, "{}", peak_rss_bytes());
}

/// The deep signature and the 2^32 empty tuples of the original report, by hand.
#[test]
fn the_reported_replies_are_codec_errors() {
    let reply = |payload: Vec<u8>| {
        Box::new(move |socket: &mut TcpStream, id: u32| {
            let mut m = Message::new(MessageKind::Reply, auth_address(id), payload);
            m.flags = 1; // dynamic payload
            let _ = socket.write_all(&m.encode());
        }) as Answer
    };
    let dynamic = |signature: &str, value: &[u8]| {
        let mut p = (signature.len() as u32).to_le_bytes().to_vec();
        p.extend_from_slice(signature.as_bytes());
        p.extend_from_slice(value);
        p
    };
    let deep = format!("{}f{}", "[".repeat(100_000), "]".repeat(100_000));
    let empty_tuples = dynamic("[()]", &u32::MAX.to_le_bytes());
    assert!(28 + empty_tuples.len() <= 40);
    for payload in [
        dynamic(&deep, &[]),
        empty_tuples,
        dynamic("[v]", &u32::MAX.to_le_bytes()),
    ] {
        let e = connect_to(reply(payload));
        assert!(matches!(e, QiError::Codec { .. }), "{e}");
    }
}

fn auth_address(id: u32) -> Address {
    Address {
        id,
        service: 0,
        object: 0,
        action: 8,
    }
}

/// A reply cut short on a connection the robot keeps open: the client waits for the rest
/// only as long as the login may take, then gives up.
#[test]
fn a_truncated_reply_times_out() {
    let honest = hostile::honest_reply(0);
    let e = connect_to(Box::new(move |socket, id| {
        let whole = hostile::honest_reply(id);
        let _ = socket.write_all(&whole[..honest.len() - 5]);
    }));
    assert!(matches!(e, QiError::Timeout { .. }), "{e}");
}

/// A header that announces the largest payload allowed and then sends nothing: a
/// timeout, without the 8 MiB being allocated up front (see message.rs's own test).
#[test]
fn an_announced_payload_that_never_comes_times_out() {
    let e = connect_to(Box::new(|socket, id| {
        let mut header = Message::new(MessageKind::Reply, auth_address(id), vec![]).encode();
        header[8..12].copy_from_slice(&MAX_PAYLOAD.to_le_bytes());
        let _ = socket.write_all(&header);
    }));
    assert!(matches!(e, QiError::Timeout { .. }), "{e}");
}

/// A robot that floods the client with messages (events of 1 MiB and replies to calls
/// never made, 256 MiB in all: 32 times the largest message) and never answers: read
/// and dropped one by one, in bounded memory; the login times out.
#[test]
fn a_flood_of_messages_is_survived() {
    const FLOOD_BYTES: u64 = 256 << 20;
    let (tx, rx) = mpsc::channel();
    let e = connect_to(Box::new(move |socket, id| {
        let event = Message::new(MessageKind::Event, auth_address(id), vec![0; 1 << 20]).encode();
        let mut sent = 0u64;
        for n in 0u32.. {
            let frame = if n % 2 == 0 {
                event.clone()
            } else {
                Message::new(MessageKind::Reply, auth_address(id + 1 + n), vec![1; 64]).encode()
            };
            if sent >= FLOOD_BYTES || socket.write_all(&frame).is_err() {
                break;
            }
            sent += frame.len() as u64;
        }
        let _ = tx.send(sent);
    }));
    assert!(matches!(e, QiError::Timeout { .. }), "{e}");
    let sent = rx.recv().unwrap();
    println!(
        "flood: {} MiB read within the {} s login timeout, peak RSS of this test process {} MiB",
        sent >> 20,
        CONNECT_TIMEOUT.as_secs(),
        peak_rss_bytes() >> 20
    );
    assert!(
        sent > 8 * u64::from(MAX_PAYLOAD),
        "the flood was only {sent} bytes"
    );
    assert!(peak_rss_bytes() < PEAK_RSS_LIMIT, "{}", peak_rss_bytes());
}

/// The login succeeds, then the ServiceDirectory's `metaObject` reply declares 2^32
/// methods: an error naming the call, not an allocation.
#[test]
fn a_hostile_reply_to_the_first_call_after_login_is_an_error() {
    let e = connect_to(Box::new(|socket, id| {
        let _ = socket.write_all(&hostile::honest_reply(id));
        let Ok(call) = read_message(socket) else {
            return;
        };
        let mut payload = u32::MAX.to_le_bytes().to_vec();
        payload.extend_from_slice(&[0; 12]);
        let reply = Message::new(MessageKind::Reply, call.address, payload);
        let _ = socket.write_all(&reply.encode());
    }));
    match e {
        QiError::Codec { what, .. } => assert!(what.contains("metaObject"), "{what}"),
        other => panic!("{other}"),
    }
}
