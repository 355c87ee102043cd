//! Camera frames in recordings as Foxglove's `foxglove.CompressedImage` (JPEG, base64).

use serde_json::{json, Value};

use super::base64::{base64, base64_decode};
use super::schema::titled;
use super::write;

/// Schema name of camera frames in recordings (Foxglove's image message).
pub const COMPRESSED_IMAGE_SCHEMA_NAME: &str = "foxglove.CompressedImage";
/// Frame id of the camera's frames.
pub const CAMERA_FRAME_ID: &str = "camera";

/// Foxglove's JSON Schema of `foxglove.CompressedImage`.
pub fn compressed_image_schema() -> Value {
    let time = json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        },
        "required": ["sec", "nsec"]
    });
    titled(
        COMPRESSED_IMAGE_SCHEMA_NAME,
        json!({
            "type": "object",
            "properties": {
                "timestamp": time,
                "frame_id": {"type": "string"},
                "data": {"type": "string", "contentEncoding": "base64"},
                "format": {"type": "string"},
                "intrinsics": {
                    "description": "gesticulate's addition: the camera's pinhole model in pixels, so `play` publishes frames with it (viewers ignore it)",
                    "type": "object",
                    "properties": {
                        "fx": {"type": "number"}, "fy": {"type": "number"},
                        "cx": {"type": "number"}, "cy": {"type": "number"}
                    },
                    "required": ["fx", "fy", "cx", "cy"]
                }
            },
            "required": ["timestamp", "frame_id", "data", "format"]
        }),
    )
}

/// A JPEG camera frame in `foxglove.CompressedImage`'s JSON form, stamped with its
/// capture time, with the camera's intrinsics beside (when known).
pub fn compressed_image_json(
    capture_ns: u64,
    jpeg: &[u8],
    intrinsics: &crate::msg::Intrinsics,
) -> String {
    let mut v = json!({
        "timestamp": {"sec": capture_ns / 1_000_000_000, "nsec": capture_ns % 1_000_000_000},
        "frame_id": CAMERA_FRAME_ID,
        "data": base64(jpeg),
        "format": "jpeg",
    });
    if intrinsics.is_known() {
        v["intrinsics"] = json!({
            "fx": intrinsics.fx, "fy": intrinsics.fy, "cx": intrinsics.cx, "cy": intrinsics.cy
        });
    }
    write(&v)
}

/// A recorded camera frame: its JPEG bytes and the intrinsics stored beside them.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedImage {
    pub jpeg: Vec<u8>,
    pub intrinsics: Option<crate::msg::Intrinsics>,
}

/// A camera frame back from [`compressed_image_json`]'s form.
pub fn parse_compressed_image(value: &Value) -> Result<RecordedImage, String> {
    let format = value["format"].as_str().unwrap_or("");
    if format != "jpeg" {
        return Err(format!("image format `{format}`, not jpeg"));
    }
    let data = value["data"].as_str().ok_or("no base64 `data` string")?;
    let jpeg = base64_decode(data).ok_or("`data` is not valid base64")?;
    let intrinsics = match &value["intrinsics"] {
        Value::Null => None,
        v => {
            let get = |k: &str| v[k].as_f64().map(|x| x as f32);
            match (get("fx"), get("fy"), get("cx"), get("cy")) {
                (Some(fx), Some(fy), Some(cx), Some(cy)) => {
                    Some(crate::msg::Intrinsics { fx, fy, cx, cy })
                }
                _ => return Err("`intrinsics` needs numbers fx, fy, cx, cy".into()),
            }
        }
    };
    Ok(RecordedImage { jpeg, intrinsics })
}
