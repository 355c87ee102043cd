//! The JSON Schema of each message's JSON form (Foxglove renders JSON channels with it).

use serde_json::{json, Value};

use crate::msg::UNIT_POSES;
use crate::pepper::JOINT_NAMES as PEPPER_JOINT_NAMES;
use crate::skeleton::SKELETON_JOINT_NAMES;

pub(super) fn titled(title: &str, mut schema: Value) -> Value {
    if let Value::Object(map) = &mut schema {
        map.insert("title".into(), Value::String(title.into()));
        map.insert(
            "$schema".into(),
            Value::String("https://json-schema.org/draft/2020-12/schema".into()),
        );
    }
    schema
}

fn object(properties: &[(&str, Value)]) -> Value {
    let props: serde_json::Map<String, Value> = properties
        .iter()
        .map(|(k, v)| ((*k).to_string(), v.clone()))
        .collect();
    let required: Vec<&str> = properties.iter().map(|(k, _)| *k).collect();
    json!({"type": "object", "properties": props, "required": required, "additionalProperties": false})
}

fn number_or_null() -> Value {
    json!({"type": ["number", "null"]})
}

fn unsigned() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn boolean() -> Value {
    json!({"type": "boolean"})
}

fn string() -> Value {
    json!({"type": "string"})
}

fn array(item: Value, len: usize) -> Value {
    json!({"type": "array", "items": item, "minItems": len, "maxItems": len})
}

fn named_or_raw(names: &[&str]) -> Value {
    json!({"anyOf": [{"type": "string", "enum": names}, {"type": "integer", "minimum": 0}]})
}

fn named(names: &[&str], item: Value) -> Value {
    let props: Vec<(&str, Value)> = names.iter().map(|n| (*n, item.clone())).collect();
    object(&props)
}

pub(super) fn header_schema() -> Value {
    object(&[
        ("seq", unsigned()),
        ("capture_ns", unsigned()),
        ("publish_ns", unsigned()),
    ])
}

pub(super) fn skeleton_schema() -> Value {
    let joint = object(&[
        ("position", array(number_or_null(), 3)),
        ("confidence", number_or_null()),
        ("pixel", array(number_or_null(), 2)),
    ]);
    object(&[
        ("header", header_schema()),
        ("tracked", boolean()),
        ("source_time", number_or_null()),
        (
            "head_orientation",
            named(&["yaw", "pitch", "roll"], number_or_null()),
        ),
        ("joints", named(&SKELETON_JOINT_NAMES, joint)),
    ])
}

pub(super) fn hands_schema() -> Value {
    let hand = object(&[
        ("wrist_yaw", number_or_null()),
        ("confidence", number_or_null()),
        ("pixel_count", unsigned()),
        ("palm_pixels", unsigned()),
        ("back_pixels", unsigned()),
        ("window_area", unsigned()),
        ("dominant", named_or_raw(&["none", "palm", "back"])),
        ("palm_up", boolean()),
        (
            "source",
            named_or_raw(&["gloves", "landmarks", "hand_joints"]),
        ),
    ]);
    object(&[
        ("header", header_schema()),
        ("left", hand.clone()),
        ("right", hand),
    ])
}

pub(super) fn pepper_joints_schema() -> Value {
    named(&PEPPER_JOINT_NAMES, number_or_null())
}

pub(super) fn pose_schema() -> Value {
    object(&[
        ("header", header_schema()),
        ("joints", pepper_joints_schema()),
    ])
}

pub(super) fn robot_schema() -> Value {
    object(&[
        ("header", header_schema()),
        (
            "kind",
            named_or_raw(&["command", "utterance_started", "utterance_done"]),
        ),
        ("status", named_or_raw(&["finished", "stopped"])),
        ("send_ns", unsigned()),
        ("utterance_id", unsigned()),
        ("joints", pepper_joints_schema()),
        ("clamped", unsigned()),
    ])
}

pub(super) fn camera_header_schema() -> Value {
    object(&[
        ("header", header_schema()),
        ("width", unsigned()),
        ("height", unsigned()),
        ("stride", unsigned()),
        ("pixel_format", named_or_raw(&["bgr8"])),
        (
            "intrinsics",
            named(&["fx", "fy", "cx", "cy"], number_or_null()),
        ),
    ])
}

pub(super) fn units_request_schema() -> Value {
    object(&[("count", unsigned()), ("seed", unsigned())])
}

pub(super) fn unit_schema() -> Value {
    object(&[("poses", array(pepper_joints_schema(), UNIT_POSES))])
}

pub(super) fn speech_request_schema() -> Value {
    object(&[
        ("text", string()),
        ("wav_path", json!({"type": ["string", "null"]})),
        ("duration_s", number_or_null()),
    ])
}

pub(super) fn speech_response_schema() -> Value {
    object(&[
        ("accepted", boolean()),
        ("id", unsigned()),
        ("duration_s", number_or_null()),
        ("units", unsigned()),
        ("reason", string()),
    ])
}
