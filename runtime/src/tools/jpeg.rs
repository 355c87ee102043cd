//! Camera frames to and from JPEG (recordings hold frames as JPEG).

use anyhow::Context;

use crate::msg::{CameraHeader, Header};

/// Encodes a BGR8 frame (rows `stride` bytes apart) as JPEG.
pub fn encode_jpeg(header: &CameraHeader, data: &[u8], quality: u8) -> anyhow::Result<Vec<u8>> {
    let (width, height, stride) = (
        header.width as usize,
        header.height as usize,
        header.stride as usize,
    );
    let row = width * 3;
    anyhow::ensure!(
        header.pixel_format == crate::msg::PixelFormat::Bgr8 as u32,
        "camera frame has pixel format {}, only BGR8 is encoded",
        header.pixel_format
    );
    anyhow::ensure!(
        stride >= row && data.len() >= stride * height.saturating_sub(1) + row,
        "camera frame of {width}x{height} (stride {stride}) has only {} bytes",
        data.len()
    );
    let (w, h) = (
        u16::try_from(width).context("frame too wide for JPEG")?,
        u16::try_from(height).context("frame too tall for JPEG")?,
    );
    let packed: Vec<u8>;
    let pixels = if stride == row {
        &data[..row * height]
    } else {
        packed = (0..height)
            .flat_map(|y| &data[y * stride..y * stride + row])
            .copied()
            .collect();
        &packed
    };
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100))
        .encode(pixels, w, h, jpeg_encoder::ColorType::Bgr)
        .context("cannot encode the camera frame as JPEG")?;
    Ok(out)
}

/// Decodes a JPEG into a BGR8 frame's header (no capture time: the publisher stamps
/// it) and its pixels, rows packed.
pub fn decode_jpeg(
    jpeg: &[u8],
    intrinsics: Option<crate::msg::Intrinsics>,
) -> anyhow::Result<(CameraHeader, Vec<u8>)> {
    let mut decoder = jpeg_decoder::Decoder::new(jpeg);
    let pixels = decoder.decode().context("cannot decode the JPEG frame")?;
    let info = decoder.info().context("the JPEG frame has no header")?;
    let bgr: Vec<u8> = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels
            .chunks_exact(3)
            .flat_map(|p| [p[2], p[1], p[0]])
            .collect(),
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&v| [v, v, v]).collect(),
        other => anyhow::bail!("JPEG pixel format {other:?} is not played back"),
    };
    let (width, height) = (u32::from(info.width), u32::from(info.height));
    let header = CameraHeader {
        header: Header::default(),
        width,
        height,
        stride: width * 3,
        pixel_format: crate::msg::PixelFormat::Bgr8 as u32,
        intrinsics: intrinsics.unwrap_or_default(),
    };
    Ok((header, bgr))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jpeg_of_a_strided_frame_is_a_jpeg() {
        let header = CameraHeader {
            width: 4,
            height: 2,
            stride: 16,
            pixel_format: crate::msg::PixelFormat::Bgr8 as u32,
            ..Default::default()
        };
        let data = vec![128u8; 32];
        let jpeg = encode_jpeg(&header, &data, 80).unwrap();
        assert_eq!(&jpeg[..2], &[0xff, 0xd8]);
        assert!(encode_jpeg(&header, &data[..20], 80).is_err());
    }
}
