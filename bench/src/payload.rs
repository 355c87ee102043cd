//! What travels on a hop: the payload the sender fills and stamps, and the acknowledgement
//! the receiver sends back. Pure functions on byte buffers, shared by every transport so
//! that each one carries exactly the same bytes.
//!
//! Payload layout (little endian): `seq: u64`, `send_ns: u64`, then filler bytes up to the
//! payload size. The sender fills every byte once per message (as a real producer writes a
//! whole frame), then writes the stamp last, so `send_ns` marks "the message is ready".

use gesticulate_runtime::bus::ByteWriter;

/// Bytes of the stamp at the start of every payload.
pub const STAMP_BYTES: usize = 16;
/// Bytes of an acknowledgement.
pub const ACK_BYTES: usize = 24;
/// Sequence number of the acknowledgement a peer sends once it is ready to receive.
pub const READY_SEQ: u64 = u64::MAX;

/// Decoding errors: a payload or acknowledgement that is not what the sender wrote.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum PayloadError {
    #[error("message of {len} bytes is shorter than its {need}-byte header")]
    TooShort { len: usize, need: usize },
    #[error("payload {seq} ends with byte {found:#04x}, the sender wrote {expected:#04x}: it arrived incomplete or overwritten")]
    Corrupt { seq: u64, found: u8, expected: u8 },
}

/// What the sender wrote at the start of a payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    pub seq: u64,
    pub send_ns: u64,
}

/// The receiver's answer: which payload it got, when it was sent and when it arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ack {
    pub seq: u64,
    pub send_ns: u64,
    pub recv_ns: u64,
}

impl Ack {
    /// One-way latency of the acknowledged payload (0 if the clock readings are reversed,
    /// which one shared monotonic clock never does).
    pub fn latency_ns(&self) -> u64 {
        self.recv_ns.saturating_sub(self.send_ns)
    }
}

/// Filler byte of payload `seq`: changes every message, so a stale buffer is caught.
pub fn filler(seq: u64) -> u8 {
    (seq % 251) as u8 | 1
}

/// Fills `buf` entirely for payload `seq`, then stamps it with `now()` read after the fill.
/// Returns the stamp. `buf` may write into uninitialised memory (a loaned shared-memory
/// sample): the fill initialises every byte, the stamp then rewrites the first ones.
pub fn compose(buf: &mut ByteWriter, seq: u64, now: impl FnOnce() -> u64) -> Stamp {
    assert!(buf.len() >= STAMP_BYTES, "payload shorter than its stamp");
    buf.fill(filler(seq));
    let stamp = Stamp {
        seq,
        send_ns: now(),
    };
    write_words(buf.written_mut(), &[stamp.seq, stamp.send_ns]);
    stamp
}

/// Reads the stamp of a received payload and checks that its last byte is the filler the
/// sender wrote (the receiver touches the end of the payload, as a consumer would).
pub fn read_stamp(buf: &[u8]) -> Result<Stamp, PayloadError> {
    let [seq, send_ns] = read_words(buf)?;
    let expected = filler(seq);
    let found = buf[buf.len() - 1];
    if buf.len() > STAMP_BYTES && found != expected {
        return Err(PayloadError::Corrupt {
            seq,
            found,
            expected,
        });
    }
    Ok(Stamp { seq, send_ns })
}

/// Writes an acknowledgement into the first [`ACK_BYTES`] of `buf` (zeroes after them, if
/// the buffer is longer).
pub fn compose_ack(buf: &mut ByteWriter, ack: Ack) {
    buf.fill(0);
    write_words(buf.written_mut(), &[ack.seq, ack.send_ns, ack.recv_ns]);
}

/// Reads an acknowledgement.
pub fn read_ack(buf: &[u8]) -> Result<Ack, PayloadError> {
    let [seq, send_ns, recv_ns] = read_words(buf)?;
    Ok(Ack {
        seq,
        send_ns,
        recv_ns,
    })
}

fn write_words(buf: &mut [u8], words: &[u64]) {
    for (chunk, word) in buf.chunks_exact_mut(8).zip(words) {
        chunk.copy_from_slice(&word.to_le_bytes());
    }
}

fn read_words<const N: usize>(buf: &[u8]) -> Result<[u64; N], PayloadError> {
    if buf.len() < N * 8 {
        return Err(PayloadError::TooShort {
            len: buf.len(),
            need: N * 8,
        });
    }
    let mut words = [0u64; N];
    for (word, chunk) in words.iter_mut().zip(buf.chunks_exact(8)) {
        *word = u64::from_le_bytes(chunk.try_into().expect("chunks_exact(8) yields 8 bytes"));
    }
    Ok(words)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_composed_payload_reads_back_its_stamp() {
        let mut buf = vec![0u8; 64];
        let stamp = compose(&mut ByteWriter::over_bytes(&mut buf), 7, || 123_456);
        assert_eq!(
            stamp,
            Stamp {
                seq: 7,
                send_ns: 123_456
            }
        );
        assert_eq!(read_stamp(&buf), Ok(stamp));
        assert!(buf[STAMP_BYTES..].iter().all(|&b| b == filler(7)));
    }

    #[test]
    fn a_stale_payload_is_caught_by_its_last_byte() {
        let mut buf = vec![0u8; 64];
        compose(&mut ByteWriter::over_bytes(&mut buf), 7, || 1);
        // A newer stamp over an older body: the buffer was not refilled.
        write_words(&mut buf, &[8, 2]);
        assert!(matches!(
            read_stamp(&buf),
            Err(PayloadError::Corrupt { seq: 8, .. })
        ));
    }

    #[test]
    fn short_messages_are_refused() {
        assert_eq!(
            read_stamp(&[0; 15]),
            Err(PayloadError::TooShort { len: 15, need: 16 })
        );
        assert_eq!(
            read_ack(&[0; 16]),
            Err(PayloadError::TooShort { len: 16, need: 24 })
        );
    }

    #[test]
    fn an_ack_round_trips_and_gives_the_one_way_latency() {
        let ack = Ack {
            seq: 3,
            send_ns: 1_000,
            recv_ns: 1_750,
        };
        let mut buf = [0u8; ACK_BYTES];
        compose_ack(&mut ByteWriter::over_bytes(&mut buf), ack);
        assert_eq!(read_ack(&buf), Ok(ack));
        assert_eq!(ack.latency_ns(), 750);
    }
}
