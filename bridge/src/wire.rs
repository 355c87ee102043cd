//! The bytes on the link: every message of the design field by field, little-endian, and
//! the header each sample carries across (where it comes from, when it was sent, how old
//! it was then).
//!
//! Each message is written field by field rather than as its in-memory bytes: the
//! `#[repr(C)]` types have trailing padding that must never be read, and a field list
//! checked by the compiler (every struct is rebuilt with a literal naming all its
//! fields) turns a changed message into a build error here, and into a new
//! [`layout_fingerprint`] that the handshake compares.

use gesticulate_runtime::bus::StopCommand;
use gesticulate_runtime::msg::{
    CameraHeader, HandObservation, Hands, Header, Intrinsics, Pose, RobotCommand, Skeleton,
    SpeechRequest, SpeechResponse, Unit, UnitsRequest,
};

/// Bumped by hand when the encoding itself changes (not the messages: their sizes are
/// in the fingerprint already). 2: robot events carry how an utterance ended, and the
/// stop crosses ([`encode_stop`]).
const WIRE_FORMAT: u32 = 2;

/// What went wrong reading bytes from the link.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("{what}: {len} bytes, expected {expected}")]
    Length {
        what: &'static str,
        len: usize,
        expected: usize,
    },
    #[error("{what}: {len} bytes, at most {max}")]
    TooLong {
        what: &'static str,
        len: usize,
        max: usize,
    },
    #[error("{what}: unknown value {value}")]
    Unknown { what: &'static str, value: u8 },
}

/// Reads fields front to back; running past the end is a [`WireError::Length`].
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    pub fn new(what: &'static str, bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0, what }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        let end = self.at + N;
        let chunk = self.bytes.get(self.at..end).ok_or(WireError::Length {
            what: self.what,
            len: self.bytes.len(),
            expected: end,
        })?;
        self.at = end;
        Ok(chunk.try_into().expect("chunk of N bytes"))
    }

    /// The bytes not read yet (a frame's pixels after its header).
    pub fn rest(self) -> &'a [u8] {
        &self.bytes[self.at..]
    }

    /// Checks that nothing is left: a message of the wrong length is refused whole.
    pub fn finish(self) -> Result<(), WireError> {
        if self.at == self.bytes.len() {
            Ok(())
        } else {
            Err(WireError::Length {
                what: self.what,
                len: self.bytes.len(),
                expected: self.at,
            })
        }
    }
}

/// A value with a fixed encoding on the link.
pub trait Wire: Sized {
    fn put(&self, out: &mut Vec<u8>);
    fn get(r: &mut Reader<'_>) -> Result<Self, WireError>;
}

macro_rules! wire_number {
    ($($t:ty),*) => {$(
        impl Wire for $t {
            fn put(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
                Ok(<$t>::from_le_bytes(r.take()?))
            }
        }
    )*};
}
wire_number!(u8, u32, u64, f32);

impl<T: Wire + Copy + Default, const N: usize> Wire for [T; N] {
    fn put(&self, out: &mut Vec<u8>) {
        self.iter().for_each(|v| v.put(out));
    }
    fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
        let mut a = [T::default(); N];
        for v in &mut a {
            *v = T::get(r)?;
        }
        Ok(a)
    }
}

/// Implements [`Wire`] for a struct from the list of all its fields, in order.
macro_rules! wire_struct {
    ($t:ident { $($field:ident),* $(,)? }) => {
        impl Wire for $t {
            fn put(&self, out: &mut Vec<u8>) {
                $( self.$field.put(out); )*
            }
            fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
                Ok($t { $( $field: Wire::get(r)?, )* })
            }
        }
    };
}

wire_struct!(Header {
    seq,
    capture_ns,
    publish_ns
});
wire_struct!(Skeleton {
    header,
    position,
    confidence,
    pixel,
    head_orientation,
    tracked,
    _pad,
    source_time,
});
wire_struct!(HandObservation {
    wrist_yaw,
    confidence,
    pixel_count,
    palm_pixels,
    back_pixels,
    window_area,
    dominant,
    palm_up,
    source,
    _pad,
});
wire_struct!(Hands { header, hands });
wire_struct!(Pose { header, joints });
wire_struct!(RobotCommand {
    header,
    send_ns,
    utterance_id,
    joints,
    clamped,
    kind,
    status,
    _pad,
});
wire_struct!(UnitsRequest { count, _pad, seed });
wire_struct!(Unit { poses });
wire_struct!(SpeechRequest {
    text_len,
    wav_path_len,
    duration_s,
    _pad,
    text,
    wav_path,
});
wire_struct!(SpeechResponse {
    accepted,
    _pad,
    reason_len,
    id,
    duration_s,
    units,
    reason,
});
wire_struct!(Intrinsics { fx, fy, cx, cy });
wire_struct!(CameraHeader {
    header,
    width,
    height,
    stride,
    pixel_format,
    intrinsics,
});

/// The encoding of `value`, alone.
pub fn encode<T: Wire>(value: &T) -> Vec<u8> {
    let mut out = Vec::new();
    value.put(&mut out);
    out
}

/// Reads exactly one `T` from `bytes`.
pub fn decode<T: Wire>(what: &'static str, bytes: &[u8]) -> Result<T, WireError> {
    let mut r = Reader::new(what, bytes);
    let v = T::get(&mut r)?;
    r.finish()?;
    Ok(v)
}

/// Units of one response, one after the other.
pub fn encode_units(units: &[Unit]) -> Vec<u8> {
    let mut out = Vec::with_capacity(units.len() * UNIT_BYTES);
    units.iter().for_each(|u| u.put(&mut out));
    out
}

/// Bytes of one encoded unit.
pub const UNIT_BYTES: usize = 4 * gesticulate_runtime::UNIT_VALUES;

/// Reads a units response: a whole number of units, at most `max`.
pub fn decode_units(bytes: &[u8], max: usize) -> Result<Vec<Unit>, WireError> {
    let what = "units response";
    if !bytes.len().is_multiple_of(UNIT_BYTES) {
        return Err(WireError::Length {
            what,
            len: bytes.len(),
            expected: bytes.len() / UNIT_BYTES * UNIT_BYTES,
        });
    }
    let count = bytes.len() / UNIT_BYTES;
    if count > max {
        return Err(WireError::TooLong {
            what,
            len: count,
            max,
        });
    }
    let mut r = Reader::new(what, bytes);
    (0..count).map(|_| Unit::get(&mut r)).collect()
}

/// What every sample carries across besides its message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleHeader {
    /// The graph the sample was published in ([`crate::peers::GraphId`]): a bridge drops
    /// samples of its own graph, so nothing returns to where it came from.
    pub origin: u64,
    /// The exporting bridge's monotonic time when it sent the sample (its host's clock).
    pub sent_ns: u64,
    /// The sample's age then: sent time minus capture time.
    pub age_ns: u64,
}

wire_struct!(SampleHeader {
    origin,
    sent_ns,
    age_ns
});

/// Bytes of a [`SampleHeader`].
pub const SAMPLE_HEADER_BYTES: usize = 24;

/// A sample on the link: its header, then the message (or a frame's header and pixels).
pub fn encode_sample<T: Wire>(header: &SampleHeader, message: &T, tail: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(SAMPLE_HEADER_BYTES + 512 + tail.len());
    header.put(&mut out);
    message.put(&mut out);
    out.extend_from_slice(tail);
    out
}

/// Splits a sample into its header, its message and whatever follows the message (a
/// camera frame's pixels; empty, and checked to be, for every other message).
pub fn decode_sample<'a, T: Wire>(
    what: &'static str,
    bytes: &'a [u8],
    with_tail: bool,
) -> Result<(SampleHeader, T, &'a [u8]), WireError> {
    let mut r = Reader::new(what, bytes);
    let header = SampleHeader::get(&mut r)?;
    let message = T::get(&mut r)?;
    if with_tail {
        Ok((header, message, r.rest()))
    } else {
        r.finish()?;
        Ok((header, message, &[]))
    }
}

/// A stop command's byte on the link.
const STOP: u8 = 1;
const RELEASE: u8 = 2;

/// A stop command on the link: the sample header (its origin and age), then one byte.
pub fn encode_stop(header: &SampleHeader, command: StopCommand) -> Vec<u8> {
    let byte = match command {
        StopCommand::Stop => STOP,
        StopCommand::Release => RELEASE,
    };
    encode_sample(header, &byte, &[])
}

/// Reads a stop command; anything but a stop or a release is refused whole.
pub fn decode_stop(bytes: &[u8]) -> Result<(SampleHeader, StopCommand), WireError> {
    let what = "gesticulate/stop";
    let (header, byte, _) = decode_sample::<u8>(what, bytes, false)?;
    let command = match byte {
        STOP => StopCommand::Stop,
        RELEASE => StopCommand::Release,
        value => return Err(WireError::Unknown { what, value }),
    };
    Ok((header, command))
}

fn fnv1a(hash: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(hash, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// A fingerprint of every message's encoding: the wire format's number and each type's
/// encoded size. Two bridges whose fingerprints differ would misread each other's
/// samples, so the handshake refuses the peer.
pub fn layout_fingerprint() -> u64 {
    let sizes: [(&str, usize); 9] = [
        ("Skeleton", encode(&Skeleton::untracked()).len()),
        ("Hands", encode(&Hands::default()).len()),
        ("Pose", encode(&Pose::default()).len()),
        ("RobotCommand", encode(&RobotCommand::default()).len()),
        ("CameraHeader", encode(&CameraHeader::default()).len()),
        ("UnitsRequest", encode(&UnitsRequest::default()).len()),
        ("Unit", encode(&Unit::default()).len()),
        (
            "SpeechRequest",
            encode(&SpeechRequest::new("", None, None).expect("empty text fits")).len(),
        ),
        ("SpeechResponse", encode(&SpeechResponse::refused("")).len()),
    ];
    sizes.iter().fold(
        fnv1a(0xcbf2_9ce4_8422_2325, &WIRE_FORMAT.to_le_bytes()),
        |h, (name, size)| fnv1a(fnv1a(h, name.as_bytes()), &(*size as u64).to_le_bytes()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn skeleton() -> Skeleton {
        let mut s = Skeleton::untracked();
        s.header = Header {
            seq: 7,
            capture_ns: 123_456_789,
            publish_ns: 123_456_999,
        };
        s.tracked = 1;
        s.position[0] = [2.0, -0.5, 1.7];
        s.confidence[0] = 0.9;
        s.source_time = 1.25;
        s
    }

    #[test]
    fn every_message_round_trips() {
        let s = skeleton();
        let back: Skeleton = decode("skeleton", &encode(&s)).unwrap();
        // NaN fields make `==` false; compare the bytes of both encodings instead.
        assert_eq!(encode(&back), encode(&s));
        assert_eq!(back.position[0], [2.0, -0.5, 1.7]);
        let mut p = Pose::default();
        p.joints[3] = 0.25;
        assert_eq!(decode::<Pose>("pose", &encode(&p)).unwrap(), p);
        let r = RobotCommand {
            utterance_id: 42,
            kind: 2,
            ..Default::default()
        };
        assert_eq!(decode::<RobotCommand>("robot", &encode(&r)).unwrap(), r);
        let q = SpeechRequest::new("hola", Some(1.5), Some("/a.wav")).unwrap();
        let back: SpeechRequest = decode("speech", &encode(&q)).unwrap();
        assert_eq!((back.text(), back.wav_path()), ("hola", Some("/a.wav")));
        let a = SpeechResponse::refused("no sink");
        assert_eq!(
            decode::<SpeechResponse>("speech", &encode(&a))
                .unwrap()
                .reason(),
            "no sink"
        );
    }

    #[test]
    fn a_message_of_the_wrong_length_is_refused() {
        let bytes = encode(&Pose::default());
        let short = decode::<Pose>("pose", &bytes[..bytes.len() - 1]).unwrap_err();
        assert!(short.to_string().starts_with("pose:"), "{short}");
        let mut long = bytes.clone();
        long.push(0);
        assert!(decode::<Pose>("pose", &long).is_err());
    }

    #[test]
    fn samples_carry_their_header_and_a_frame_its_pixels() {
        let h = SampleHeader {
            origin: 9,
            sent_ns: 1_000,
            age_ns: 250,
        };
        let bytes = encode_sample(&h, &Pose::default(), &[]);
        let (back, _, tail): (_, Pose, _) = decode_sample("pose", &bytes, false).unwrap();
        assert_eq!((back, tail.len()), (h, 0));
        let frame = CameraHeader {
            width: 2,
            height: 1,
            stride: 6,
            ..Default::default()
        };
        let bytes = encode_sample(&h, &frame, &[1, 2, 3, 4, 5, 6]);
        let (_, back, pixels): (_, CameraHeader, _) =
            decode_sample("camera", &bytes, true).unwrap();
        assert_eq!((back, pixels), (frame, &[1u8, 2, 3, 4, 5, 6][..]));
    }

    #[test]
    fn stop_commands_cross_and_nothing_else_reads_as_one() {
        let h = SampleHeader {
            origin: 3,
            sent_ns: 10,
            age_ns: 0,
        };
        for command in [StopCommand::Stop, StopCommand::Release] {
            assert_eq!(
                decode_stop(&encode_stop(&h, command)).unwrap(),
                (h, command)
            );
        }
        let mut bytes = encode_stop(&h, StopCommand::Stop);
        *bytes.last_mut().unwrap() = 7;
        let e = decode_stop(&bytes).unwrap_err().to_string();
        assert!(e.contains("gesticulate/stop") && e.contains('7'), "{e}");
        assert!(decode_stop(&bytes[..SAMPLE_HEADER_BYTES]).is_err());
        let r = RobotCommand {
            kind: 2,
            status: 1,
            ..Default::default()
        };
        assert_eq!(decode::<RobotCommand>("robot", &encode(&r)).unwrap(), r);
    }

    #[test]
    fn units_responses_are_whole_units_within_the_limit() {
        let mut u = Unit::default();
        u.poses[3][13] = 1.0;
        let bytes = encode_units(&[u, u, u]);
        assert_eq!(bytes.len(), 3 * UNIT_BYTES);
        assert_eq!(decode_units(&bytes, 256).unwrap(), vec![u, u, u]);
        assert!(decode_units(&bytes[1..], 256).is_err());
        assert!(matches!(
            decode_units(&bytes, 2),
            Err(WireError::TooLong { len: 3, max: 2, .. })
        ));
    }

    #[test]
    fn the_fingerprint_is_stable_and_names_the_sizes() {
        assert_eq!(layout_fingerprint(), layout_fingerprint());
        assert_eq!(encode(&Pose::default()).len(), 24 + 14 * 4);
        assert_eq!(encode(&Unit::default()).len(), UNIT_BYTES);
    }
}
