//! The `.npy` format for float32 arrays (NumPy format version 1.0), written and read here
//! because the format is tiny and a crate for it would bring more than it saves.
//!
//! Only little-endian float32 in C order is supported: that is what the units datasets
//! hold (`[N, 4, 14]`) and what NumPy writes by default for `float32` arrays.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// Why an `.npy` file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    // The cause is shown in the message, so it is not also a `source` (which `{:#}`
    // would print a second time).
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: not an .npy file (no \\x93NUMPY magic)")]
    NotNpy { path: PathBuf },
    #[error("{path}: unsupported .npy header: {why}")]
    Header { path: PathBuf, why: String },
    #[error("{path}: shape {shape:?} needs {expected} bytes of data, the file has {actual}")]
    Truncated {
        path: PathBuf,
        shape: Vec<usize>,
        expected: usize,
        actual: usize,
    },
    #[error("{path}: shape {shape:?} needs {expected} bytes of data, the file has {extra} more")]
    TrailingBytes {
        path: PathBuf,
        shape: Vec<usize>,
        expected: usize,
        extra: usize,
    },
}

/// A float32 array with its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// Encodes a float32 array as `.npy` bytes.
pub fn encode(shape: &[usize], data: &[f32]) -> Vec<u8> {
    assert_eq!(
        shape.iter().product::<usize>(),
        data.len(),
        "shape does not match data"
    );
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_text}, }}");
    // The whole preamble (magic 6 + version 2 + length 2 + header + '\n') is a multiple of 64.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Writes a float32 array to an `.npy` file.
pub fn write(path: &Path, shape: &[usize], data: &[f32]) -> Result<(), NpyError> {
    let io = |cause| NpyError::Io {
        path: path.to_owned(),
        cause,
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(&encode(shape, data)).map_err(io)
}

/// Reads a float32 `.npy` file.
pub fn read(path: &Path) -> Result<NpyArray, NpyError> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|cause| NpyError::Io {
            path: path.to_owned(),
            cause,
        })?;
    decode(&bytes, path)
}

/// Decodes `.npy` bytes; `path` only names the source in errors.
pub fn decode(bytes: &[u8], path: &Path) -> Result<NpyArray, NpyError> {
    let header_err = |why: String| NpyError::Header {
        path: path.to_owned(),
        why,
    };
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(NpyError::NotNpy {
            path: path.to_owned(),
        });
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(header_err(format!("format version {v}"))),
    };
    let header = bytes
        .get(start..start + header_len)
        .ok_or_else(|| header_err("header runs past the end of the file".into()))?;
    let header =
        std::str::from_utf8(header).map_err(|_| header_err("header is not text".into()))?;
    let descr = dict_value(header, "descr").ok_or_else(|| header_err("no 'descr'".into()))?;
    if !matches!(
        descr.trim_matches(|c| c == '\'' || c == '"'),
        "<f4" | "=f4" | "f4"
    ) {
        return Err(header_err(format!(
            "dtype {descr} (only little-endian float32 '<f4' is supported)"
        )));
    }
    let fortran = dict_value(header, "fortran_order")
        .ok_or_else(|| header_err("no 'fortran_order'".into()))?;
    match fortran.trim() {
        "False" => {}
        "True" => {
            return Err(header_err(
                "Fortran order (only C order is supported)".into(),
            ))
        }
        other => {
            return Err(header_err(format!(
                "'fortran_order': `{}` is not a Python literal (False or True)",
                other.chars().take(40).collect::<String>()
            )))
        }
    }
    let shape_text = dict_value(header, "shape").ok_or_else(|| header_err("no 'shape'".into()))?;
    let shape: Vec<usize> = shape_text
        .trim()
        .trim_start_matches('(')
        .trim_end_matches(')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| header_err(format!("shape {shape_text}")))?;
    let data = &bytes[start + header_len..];
    // A shape whose size overflows needs more bytes than any file has.
    let expected = shape
        .iter()
        .try_fold(4usize, |n, &d| n.checked_mul(d))
        .unwrap_or(usize::MAX);
    if data.len() < expected {
        return Err(NpyError::Truncated {
            path: path.to_owned(),
            shape,
            expected,
            actual: data.len(),
        });
    }
    if data.len() > expected {
        return Err(NpyError::TrailingBytes {
            path: path.to_owned(),
            shape,
            expected,
            extra: data.len() - expected,
        });
    }
    let data = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(NpyArray { shape, data })
}

/// The text of one value of the header's Python dict literal (`'key': value`); a tuple
/// value is returned with its parentheses.
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header
        .find(&format!("'{key}'"))
        .or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = &header[at + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?.trim_start();
    let end = if rest.starts_with('(') {
        rest.find(')')? + 1
    } else {
        rest.find([',', '}']).unwrap_or(rest.len())
    };
    Some(&rest[..end])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_shape_and_values() {
        let data: Vec<f32> = (0..2 * 4 * 14).map(|i| i as f32 * 0.5 - 3.0).collect();
        let bytes = encode(&[2, 4, 14], &data);
        assert_eq!(&bytes[..6], MAGIC);
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0, "preamble aligned to 64");
        let back = decode(&bytes, Path::new("x.npy")).unwrap();
        assert_eq!(back.shape, vec![2, 4, 14]);
        assert_eq!(back.data, data);
    }

    #[test]
    fn one_dimensional_shape_has_trailing_comma() {
        let bytes = encode(&[3], &[1.0, 2.0, 3.0]);
        let text = String::from_utf8_lossy(&bytes[10..]);
        assert!(text.contains("'shape': (3,)"), "{text}");
        assert_eq!(decode(&bytes, Path::new("x")).unwrap().shape, vec![3]);
    }

    #[test]
    fn wrong_dtype_and_truncation_are_reported() {
        let mut bytes = encode(&[2, 2], &[1.0, 2.0, 3.0, 4.0]);
        let e = decode(&bytes[..bytes.len() - 4], Path::new("a.npy")).unwrap_err();
        assert!(
            matches!(
                e,
                NpyError::Truncated {
                    expected: 16,
                    actual: 12,
                    ..
                }
            ),
            "{e}"
        );
        let at = bytes.windows(3).position(|w| w == b"<f4").unwrap();
        bytes[at + 2] = b'8';
        let e = decode(&bytes, Path::new("a.npy")).unwrap_err();
        assert!(e.to_string().contains("float32"), "{e}");
        assert!(matches!(
            decode(b"PK\x03\x04 not npy", Path::new("a.npy")),
            Err(NpyError::NotNpy { .. })
        ));
    }

    #[test]
    fn trailing_bytes_a_lowercase_false_and_a_huge_shape_are_refused() {
        let mut bytes = encode(&[2, 2], &[1.0, 2.0, 3.0, 4.0]);
        let good = bytes.clone();
        bytes.extend_from_slice(&[0; 100 * 1024]);
        let e = decode(&bytes, Path::new("t.npy")).unwrap_err();
        assert!(
            matches!(e, NpyError::TrailingBytes { extra: 102400, .. }),
            "{e}"
        );
        let mut lowercase = good.clone();
        let at = lowercase.windows(5).position(|w| w == b"False").unwrap();
        lowercase[at] = b'f';
        let e = decode(&lowercase, Path::new("f.npy"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`false` is not a Python literal") && !e.contains("Fortran"),
            "{e}"
        );
        let header = "{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296, 4294967296), }\n";
        let mut huge = MAGIC.to_vec();
        huge.extend_from_slice(&[1, 0]);
        huge.extend_from_slice(&(header.len() as u16).to_le_bytes());
        huge.extend_from_slice(header.as_bytes());
        huge.extend_from_slice(&[0; 64]);
        let e = decode(&huge, Path::new("h.npy")).unwrap_err();
        assert!(matches!(e, NpyError::Truncated { .. }), "{e}");
    }

    #[test]
    fn an_io_error_is_printed_once() {
        let e = read(Path::new("/nonexistent/u.npy")).unwrap_err();
        let all = format!("{:#}", anyhow::Error::from(e));
        assert_eq!(all.matches("No such file").count(), 1, "{all}");
    }
}
