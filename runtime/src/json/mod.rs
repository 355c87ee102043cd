//! JSON forms of the messages, and a JSON Schema for each: what `echo` prints and what
//! recordings hold (Foxglove renders JSON channels with a `jsonschema` schema).
//!
//! Joints are keyed by name (`right_elbow`, `RShoulderPitch`) so a line reads on its own.
//! Unknown floats (NaN) are `null`, and `null` reads back as NaN. Floats are written in
//! their shortest form that reads back to the same `f32`, so message → JSON → message is
//! exact. (An infinite value, which no node sends, would read back as NaN.)

//!
//! One job per file: [`mirror`] (the serde mirrors of the messages), [`schema`] (their
//! JSON Schemas), [`image`] (camera frames as Foxglove's CompressedImage), [`base64`].

use serde::de::{DeserializeOwned, Error as _};
use serde::Serialize;
use serde_json::Value;

use crate::msg::{
    CameraHeader, Hands, Pose, RobotCommand, Skeleton, SpeechRequest, SpeechResponse, Unit,
    UnitsRequest,
};

mod base64;
mod image;
mod mirror;
mod schema;

pub use self::base64::{base64, base64_decode};
pub use image::{
    compressed_image_json, compressed_image_schema, parse_compressed_image, RecordedImage,
    CAMERA_FRAME_ID, COMPRESSED_IMAGE_SCHEMA_NAME,
};
use mirror::*;
use schema::*;

/// A JSON text that is not a valid message of the type asked for.
#[derive(Debug, thiserror::Error)]
#[error("not a valid {what} message: {cause}")]
pub struct JsonError {
    pub what: &'static str,
    pub cause: serde_json::Error,
}

/// A message with a JSON form and a JSON Schema of it.
pub trait JsonMessage: Sized {
    /// Name of the schema (MCAP schema name, Foxglove's title).
    const SCHEMA_NAME: &'static str;
    /// The message as one line of JSON.
    fn to_json(&self) -> String;
    /// The message back from its JSON form.
    fn from_json(value: &Value) -> Result<Self, JsonError>;
    /// The JSON Schema its JSON form follows.
    fn json_schema() -> Value;
}
fn parse<J: DeserializeOwned>(what: &'static str, value: &Value) -> Result<J, JsonError> {
    J::deserialize(value).map_err(|cause| JsonError { what, cause })
}

fn write<J: Serialize>(mirror: &J) -> String {
    // The mirrors hold only numbers, strings, bools and maps with string keys.
    serde_json::to_string(mirror).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// Implements [`JsonMessage`] through a mirror struct: `$mirror: From<&$t>`, and
/// `$t: From<$mirror>` (or `TryFrom`, with `try`).
macro_rules! json_message {
    ($t:ty, $mirror:ty, $name:literal, $schema:expr) => {
        impl JsonMessage for $t {
            const SCHEMA_NAME: &'static str = $name;
            fn to_json(&self) -> String {
                write(&<$mirror>::from(self))
            }
            fn from_json(value: &Value) -> Result<Self, JsonError> {
                parse::<$mirror>($name, value).map(Into::into)
            }
            fn json_schema() -> Value {
                titled($name, $schema)
            }
        }
    };
    (try $t:ty, $mirror:ty, $name:literal, $schema:expr) => {
        impl JsonMessage for $t {
            const SCHEMA_NAME: &'static str = $name;
            fn to_json(&self) -> String {
                write(&<$mirror>::from(self))
            }
            fn from_json(value: &Value) -> Result<Self, JsonError> {
                let mirror = parse::<$mirror>($name, value)?;
                <$t>::try_from(mirror).map_err(|e| JsonError {
                    what: $name,
                    cause: serde_json::Error::custom(e),
                })
            }
            fn json_schema() -> Value {
                titled($name, $schema)
            }
        }
    };
}

json_message!(
    Skeleton,
    SkeletonJson,
    "gesticulate.Skeleton",
    skeleton_schema()
);
json_message!(Hands, HandsJson, "gesticulate.Hands", hands_schema());
json_message!(Pose, PoseJson, "gesticulate.Pose", pose_schema());
json_message!(
    RobotCommand,
    RobotCommandJson,
    "gesticulate.RobotCommand",
    robot_schema()
);
json_message!(
    CameraHeader,
    CameraHeaderJson,
    "gesticulate.CameraHeader",
    camera_header_schema()
);
json_message!(
    UnitsRequest,
    UnitsRequestJson,
    "gesticulate.UnitsRequest",
    units_request_schema()
);
json_message!(Unit, UnitJson, "gesticulate.Unit", unit_schema());
json_message!(try SpeechRequest, SpeechRequestJson, "gesticulate.SpeechRequest", speech_request_schema());
json_message!(try SpeechResponse, SpeechResponseJson, "gesticulate.SpeechResponse", speech_response_schema());
/// Drops the `header` of a message's JSON form: what stays is the payload, which
/// record → play → record must reproduce.
pub fn without_header(mut value: Value) -> Value {
    if let Value::Object(map) = &mut value {
        map.remove("header");
        map.remove("timestamp");
    }
    value
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::*;
    use crate::skeleton::SkeletonJoint;
    use crate::skeleton::SKELETON_JOINTS;
    use serde_json::json;

    /// Checks `value` against the subset of JSON Schema the schemas here use; returns
    /// where it does not conform.
    fn conforms(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
        if let Some(options) = schema.get("anyOf").and_then(Value::as_array) {
            return options
                .iter()
                .any(|s| conforms(s, value, at).is_ok())
                .then_some(())
                .ok_or_else(|| format!("{at}: matches no option of anyOf"));
        }
        let types: Vec<&str> = match schema.get("type") {
            Some(Value::String(t)) => vec![t.as_str()],
            Some(Value::Array(ts)) => ts.iter().filter_map(Value::as_str).collect(),
            _ => vec![],
        };
        let type_ok = types.is_empty()
            || types.iter().any(|t| match *t {
                "object" => value.is_object(),
                "array" => value.is_array(),
                "number" => value.is_number(),
                "integer" => value.is_u64() || value.is_i64(),
                "string" => value.is_string(),
                "boolean" => value.is_boolean(),
                "null" => value.is_null(),
                _ => false,
            });
        if !type_ok {
            return Err(format!("{at}: {value} is not of type {types:?}"));
        }
        if let (Some(allowed), Some(s)) =
            (schema.get("enum").and_then(Value::as_array), value.as_str())
        {
            if !allowed.iter().any(|a| a.as_str() == Some(s)) {
                return Err(format!("{at}: `{s}` not in {allowed:?}"));
            }
        }
        if let (Some(props), Some(obj)) = (
            schema.get("properties").and_then(Value::as_object),
            value.as_object(),
        ) {
            for key in schema
                .get("required")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(Value::as_str)
            {
                if !obj.contains_key(key) {
                    return Err(format!("{at}: missing `{key}`"));
                }
            }
            for (key, v) in obj {
                match props.get(key) {
                    Some(s) => conforms(s, v, &format!("{at}.{key}"))?,
                    None if schema.get("additionalProperties") == Some(&Value::Bool(false)) => {
                        return Err(format!("{at}: unexpected `{key}`"))
                    }
                    None => {}
                }
            }
        }
        if let (Some(items), Some(arr)) = (schema.get("items"), value.as_array()) {
            if let Some(n) = schema.get("minItems").and_then(Value::as_u64) {
                if (arr.len() as u64) < n {
                    return Err(format!("{at}: fewer than {n} items"));
                }
            }
            if let Some(n) = schema.get("maxItems").and_then(Value::as_u64) {
                if (arr.len() as u64) > n {
                    return Err(format!("{at}: more than {n} items"));
                }
            }
            for (i, v) in arr.iter().enumerate() {
                conforms(items, v, &format!("{at}[{i}]"))?;
            }
        }
        Ok(())
    }

    fn header() -> Header {
        Header {
            seq: 7,
            capture_ns: 123_456_789_012,
            publish_ns: 123_456_999_000,
        }
    }

    fn skeleton() -> Skeleton {
        let mut s = Skeleton::untracked();
        s.header = header();
        s.tracked = 1;
        s.source_time = 1.25;
        s.set_joint(SkeletonJoint::RightElbow, Some([1.9, -0.3, 1.1]), 0.8);
        s.pixel[SkeletonJoint::RightElbow.index()] = [401.5, 230.25];
        s.head_orientation = [0.1, f32::NAN, 0.0];
        s
    }

    fn robot_command() -> RobotCommand {
        RobotCommand {
            header: header(),
            send_ns: 5,
            utterance_id: 3,
            joints: crate::pepper::REST_POSE,
            clamped: 2,
            kind: RobotEventKind::UtteranceDone as u8,
            status: crate::msg::UtteranceEnd::Stopped as u8,
            _pad: [0; 2],
        }
    }

    /// message → JSON text → Value → message is exact, and the JSON follows the schema.
    fn round_trip<T: JsonMessage + PartialEq + std::fmt::Debug>(m: T) -> Value {
        let text = m.to_json();
        assert!(!text.contains('\n'), "one line: {text}");
        let value: Value = serde_json::from_str(&text).unwrap();
        conforms(&T::json_schema(), &value, T::SCHEMA_NAME).unwrap();
        let back = T::from_json(&value).unwrap();
        // NaN != NaN: compare the JSON forms, which hold NaN as null.
        assert_eq!(back.to_json(), text);
        value
    }

    #[test]
    fn skeleton_reads_by_joint_name_and_nan_is_null() {
        let v = round_trip(skeleton());
        assert_eq!(
            v["joints"]["right_elbow"]["position"],
            json!([1.9, -0.3, 1.1])
        );
        assert_eq!(v["joints"]["head"]["position"], json!([null, null, null]));
        assert_eq!(v["head_orientation"]["pitch"], Value::Null);
        assert_eq!(v["header"]["seq"], json!(7));
        assert_eq!(v["tracked"], json!(true));
        let back = Skeleton::from_json(&v).unwrap();
        assert_eq!(
            back.joint(SkeletonJoint::RightElbow),
            Some([1.9, -0.3, 1.1])
        );
        assert!(back.position[0][0].is_nan());
        let keys: Vec<&String> = v["joints"].as_object().unwrap().keys().collect();
        assert_eq!(keys.len(), SKELETON_JOINTS);
    }

    #[test]
    fn every_message_type_round_trips_and_follows_its_schema() {
        round_trip(Skeleton::untracked());
        let mut hands = Hands {
            header: header(),
            ..Default::default()
        };
        hands.hands[0].wrist_yaw = -1.2;
        hands.hands[0].confidence = 0.9;
        hands.hands[0].dominant = DominantColour::Palm as u8;
        hands.hands[0].palm_up = 1;
        hands.hands[1].dominant = 9;
        hands.hands[1].source = HandSource::HandJoints as u8;
        let v = round_trip(hands);
        assert_eq!(v["left"]["dominant"], json!("palm"));
        assert_eq!(v["left"]["source"], json!("gloves"));
        assert_eq!(v["right"]["source"], json!("hand_joints"));
        assert_eq!(v["right"]["dominant"], json!(9));
        let v = round_trip(Pose {
            header: header(),
            joints: crate::pepper::REST_POSE,
        });
        assert!(v["joints"]["RShoulderPitch"].is_number());
        let v = round_trip(robot_command());
        assert_eq!(v["kind"], json!("utterance_done"));
        assert_eq!(v["status"], json!("stopped"));
        round_trip(CameraHeader {
            header: header(),
            width: 640,
            height: 480,
            stride: 1920,
            pixel_format: PixelFormat::Bgr8 as u32,
            intrinsics: Intrinsics::from_fov(640, 480, 1.0),
        });
        round_trip(UnitsRequest {
            count: 12,
            _pad: 0,
            seed: 99,
        });
        round_trip(Unit {
            poses: [crate::pepper::REST_POSE; UNIT_POSES],
        });
        round_trip(SpeechRequest::new("hola", Some(1.5), Some("/tmp/a.wav")).unwrap());
        round_trip(SpeechRequest::new("sin audio", None, None).unwrap());
        round_trip(SpeechResponse::refused("busy"));
        round_trip(SpeechResponse::accepted(4, 2.5, 38));
    }

    #[test]
    fn bad_json_is_an_error_naming_the_type_and_the_field() {
        let mut v: Value = serde_json::from_str(&skeleton().to_json()).unwrap();
        v["joints"].as_object_mut().unwrap().remove("neck");
        let e = Skeleton::from_json(&v).unwrap_err().to_string();
        assert!(
            e.contains("gesticulate.Skeleton") && e.contains("neck"),
            "{e}"
        );
        let e = Pose::from_json(&json!({"header": {"seq": 0, "capture_ns": 0, "publish_ns": 0}, "joints": {}, "extra": 1}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("gesticulate.Pose"), "{e}");
        let too_long = json!({"text": "a".repeat(crate::msg::MAX_SPEECH_TEXT + 1), "wav_path": null, "duration_s": null});
        assert!(SpeechRequest::from_json(&too_long).is_err());
    }

    #[test]
    fn compressed_image_follows_foxglove_schema() {
        let intrinsics = crate::msg::Intrinsics::from_fov(640, 480, 1.0);
        let text = compressed_image_json(3_000_000_007, b"\xff\xd8\xff", &intrinsics);
        let v: Value = serde_json::from_str(&text).unwrap();
        conforms(&compressed_image_schema(), &v, "image").unwrap();
        assert_eq!(v["timestamp"], json!({"sec": 3, "nsec": 7}));
        assert_eq!(v["format"], json!("jpeg"));
        assert_eq!(v["data"], json!("/9j/"));
        let back = parse_compressed_image(&v).unwrap();
        assert_eq!(back.jpeg, b"\xff\xd8\xff");
        assert_eq!(back.intrinsics, Some(intrinsics));
        let mut png = v.clone();
        png["format"] = json!("png");
        assert!(parse_compressed_image(&png).unwrap_err().contains("png"));
    }

    #[test]
    fn schema_check_catches_a_wrong_value() {
        let mut v: Value = serde_json::from_str(&robot_command().to_json()).unwrap();
        v["clamped"] = json!("two");
        assert!(conforms(&RobotCommand::json_schema(), &v, "robot").is_err());
    }

    #[test]
    fn without_header_keeps_the_payload_only() {
        let v: Value = serde_json::from_str(&skeleton().to_json()).unwrap();
        let payload = without_header(v.clone());
        assert!(payload.get("header").is_none());
        assert_eq!(payload["joints"], v["joints"]);
    }
}
