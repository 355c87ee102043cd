//! Makes a robot say a sentence.
//!
//! ```text
//! cargo run -p gesticulate-qi --example say -- tcp://pepper.local:9559 "Hello, I am Pepper."
//! QI_PASSWORD=... QI_FINGERPRINT=sha256:... cargo run -p gesticulate-qi --example say -- tcps://nao@pepper.local:9503 "Hello"
//! ```
//!
//! NAOqi 2.5 listens on `tcp://HOST:9559`; NAOqi 2.9 on `tcps://HOST:9503` and asks for a
//! login (user `nao` unless the URL names another, the password from `QI_PASSWORD`), sent
//! only to the robot whose certificate `QI_FINGERPRINT` names (see `common/mod.rs`).

use std::time::Duration;

#[path = "common/mod.rs"]
mod common;

use gesticulate_qi::Value;

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(url), Some(sentence)) = (args.next(), args.next()) else {
        return Err("usage: say ROBOT_URL SENTENCE".into());
    };
    let session = common::robot_session(&url)?;
    let tts = session.service("ALTextToSpeech")?;
    // The method is picked by name and signature from the service's metaObject; `say`
    // returns when the robot has finished the sentence.
    tts.call(
        "say",
        Some("(s)"),
        &[Value::String(sentence)],
        Duration::from_secs(60),
    )?;
    Ok(())
}
