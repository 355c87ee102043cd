//! Writing a message into loaned shared memory without a pass of zeroes first, and without
//! `unsafe` at the caller: a [`ByteWriter`] owns the uninitialised loan, lets the caller
//! append bytes only, and counts them, so the bus sends a loan only once every byte of it
//! was written (and refuses it otherwise).
//!
//! The written bytes form a prefix of the loan, so what has been written can also be
//! reread and rewritten in place ([`ByteWriter::written_mut`]), e.g. to draw over a
//! background or to stamp a header last.

use std::mem::MaybeUninit;

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use super::{BusError, Ipc};

/// More bytes were given than the message has room for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{given} more bytes do not fit a message of {len} bytes of which {written} are written")]
pub struct Overflow {
    pub given: usize,
    pub written: usize,
    pub len: usize,
}

/// Writes a message front to back into memory that may be uninitialised (a loaned sample),
/// tracking how much of it is initialised.
pub struct ByteWriter<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    /// `buf[..written]` is initialised.
    written: usize,
}

impl<'a> ByteWriter<'a> {
    /// A writer over possibly uninitialised memory, nothing written yet.
    pub fn new(buf: &'a mut [MaybeUninit<u8>]) -> Self {
        Self { buf, written: 0 }
    }

    /// A writer over an initialised buffer (a socket's, a test's). Its bytes count as
    /// unwritten until written again; the writer only ever stores initialised bytes, so
    /// the buffer stays initialised.
    pub fn over_bytes(buf: &'a mut [u8]) -> Self {
        let len = buf.len();
        // SAFETY: `MaybeUninit<u8>` has the size, alignment and validity of `u8` plus
        // uninitialised values; the pointer and length come from a live `&mut [u8]`
        // borrowed for 'a. No uninitialised byte can be written back through this view:
        // `ByteWriter` never hands it out and writes only `u8` values.
        let buf = unsafe { std::slice::from_raw_parts_mut(buf.as_mut_ptr().cast(), len) };
        Self::new(buf)
    }

    /// Bytes of the whole message.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Bytes written so far (from the start).
    pub fn written(&self) -> usize {
        self.written
    }

    /// Whether every byte of the message has been written.
    pub fn is_complete(&self) -> bool {
        self.written == self.buf.len()
    }

    /// Appends `bytes`; refuses (writing nothing) if they do not fit.
    pub fn put(&mut self, bytes: &[u8]) -> Result<(), Overflow> {
        let rest = &mut self.buf[self.written..];
        if bytes.len() > rest.len() {
            return Err(Overflow {
                given: bytes.len(),
                written: self.written,
                len: self.buf.len(),
            });
        }
        // SAFETY: `rest` has room for `bytes.len()` bytes (checked above); `bytes` is a
        // shared borrow and `rest` an exclusive one, so they cannot overlap; `MaybeUninit<u8>`
        // has the layout of `u8`.
        unsafe {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), rest.as_mut_ptr().cast(), bytes.len())
        };
        self.written += bytes.len();
        Ok(())
    }

    /// Writes `byte` into every byte not yet written; the message is then complete.
    pub fn fill(&mut self, byte: u8) {
        let rest = &mut self.buf[self.written..];
        // SAFETY: writes exactly `rest.len()` bytes into memory `rest` borrows exclusively;
        // writing never reads the old, possibly uninitialised, contents.
        unsafe { std::ptr::write_bytes(rest.as_mut_ptr(), byte, rest.len()) };
        self.written = self.buf.len();
    }

    /// The bytes written so far, to reread or rewrite in place.
    pub fn written_mut(&mut self) -> &mut [u8] {
        let written = &mut self.buf[..self.written];
        // SAFETY: `buf[..written]` is initialised (every method that advances `written`
        // first writes those bytes), and `MaybeUninit<u8>` has the layout of `u8`; the
        // borrow of `self` keeps the writer from changing `buf` meanwhile.
        unsafe { std::slice::from_raw_parts_mut(written.as_mut_ptr().cast(), written.len()) }
    }

    /// The bytes not yet written, as uninitialised memory: for a writer outside Rust (a
    /// decoder in C++) that fills them in place, followed by [`ByteWriter::advance`].
    /// Safe, as nothing initialised can be de-initialised through it.
    pub fn rest_uninit(&mut self) -> &mut [MaybeUninit<u8>] {
        &mut self.buf[self.written..]
    }

    /// Counts the next `n` bytes of [`ByteWriter::rest_uninit`] as written.
    ///
    /// # Safety
    ///
    /// The caller promises that those `n` bytes (`rest_uninit()[..n]`, with
    /// `n <= rest_uninit().len()`) have all been initialised since the writer last moved on.
    pub unsafe fn advance(&mut self, n: usize) {
        debug_assert!(
            n <= self.buf.len() - self.written,
            "advance past the message"
        );
        self.written = (self.written + n).min(self.buf.len());
    }

    /// Zeroes what is not yet written and gives the whole message as bytes: for writers
    /// that need a `&mut [u8]` (a decoder writing a frame in place). Costs a pass over the
    /// unwritten part.
    pub fn zeroed_rest(&mut self) -> &mut [u8] {
        self.fill(0);
        self.written_mut()
    }
}

/// Lets `fill` write a loaned byte sample of `service` through a [`ByteWriter`], and gives
/// the sample back initialised once every byte is written; a sample `fill` left
/// incomplete is dropped unsent ([`BusError::Incomplete`]). The one place the bus turns a
/// loan into an initialised sample.
pub(crate) fn write_loan<Header: ZeroCopySend + std::fmt::Debug, E: From<BusError>>(
    mut sample: SampleMutUninit<Ipc, [MaybeUninit<u8>], Header>,
    service: &str,
    fill: impl FnOnce(&mut ByteWriter) -> Result<(), E>,
) -> Result<SampleMut<Ipc, [u8], Header>, E> {
    let mut writer = ByteWriter::new(sample.payload_mut());
    fill(&mut writer)?;
    if !writer.is_complete() {
        return Err(BusError::Incomplete {
            service: service.to_string(),
            written: writer.written(),
            len: writer.len(),
        }
        .into());
    }
    // SAFETY: the writer over this payload is complete: it wrote every byte of it, and
    // nothing else wrote to the payload since (the writer's borrow of it has ended).
    Ok(unsafe { sample.assume_init() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uninit(len: usize) -> Vec<MaybeUninit<u8>> {
        (0..len).map(|_| MaybeUninit::uninit()).collect()
    }

    #[test]
    fn a_message_is_complete_only_once_every_byte_is_written() {
        let mut buf = uninit(6);
        let mut w = ByteWriter::new(&mut buf);
        assert!(!w.is_complete());
        w.put(&[1, 2]).unwrap();
        assert_eq!(w.written(), 2);
        assert!(!w.is_complete());
        w.put(&[3, 4, 5, 6]).unwrap();
        assert!(w.is_complete());
        assert_eq!(w.written_mut(), &[1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn bytes_that_do_not_fit_are_refused_and_nothing_is_written() {
        let mut buf = uninit(4);
        let mut w = ByteWriter::new(&mut buf);
        w.put(&[9, 9, 9]).unwrap();
        assert_eq!(
            w.put(&[1, 2]),
            Err(Overflow {
                given: 2,
                written: 3,
                len: 4
            })
        );
        assert_eq!(w.written(), 3);
    }

    #[test]
    fn fill_completes_the_rest_and_what_was_written_stays() {
        let mut buf = uninit(5);
        let mut w = ByteWriter::new(&mut buf);
        w.put(&[7]).unwrap();
        w.fill(0xAB);
        assert!(w.is_complete());
        assert_eq!(w.written_mut(), &[7, 0xAB, 0xAB, 0xAB, 0xAB]);
        // Written bytes can be rewritten in place (a stamp written last).
        w.written_mut()[..2].copy_from_slice(&[1, 2]);
        assert_eq!(w.written_mut(), &[1, 2, 0xAB, 0xAB, 0xAB]);
    }

    #[test]
    fn only_the_written_prefix_is_readable() {
        let mut buf = uninit(8);
        let mut w = ByteWriter::new(&mut buf);
        assert!(w.written_mut().is_empty());
        w.put(&[5, 6, 7]).unwrap();
        assert_eq!(w.written_mut(), &[5, 6, 7]);
        assert_eq!(w.zeroed_rest(), &[5, 6, 7, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn a_writer_over_an_initialised_buffer_leaves_it_initialised() {
        let mut bytes = vec![1u8; 4];
        let mut w = ByteWriter::over_bytes(&mut bytes);
        assert_eq!(w.written(), 0);
        w.put(&[2, 3]).unwrap();
        assert_eq!(bytes, [2, 3, 1, 1]);
    }

    #[test]
    fn bytes_written_in_place_count_once_advanced_over() {
        let mut buf = uninit(4);
        let mut w = ByteWriter::new(&mut buf);
        w.put(&[1]).unwrap();
        for (slot, byte) in w.rest_uninit()[..2].iter_mut().zip([2, 3]) {
            slot.write(byte);
        }
        // SAFETY: the two bytes after the written one were initialised just above.
        unsafe { w.advance(2) };
        assert_eq!(w.written_mut(), &[1, 2, 3]);
        assert_eq!(w.rest_uninit().len(), 1);
    }

    #[test]
    fn an_empty_message_is_complete_at_once() {
        let mut buf = uninit(0);
        let w = ByteWriter::new(&mut buf);
        assert!(w.is_complete() && w.is_empty());
    }
}
