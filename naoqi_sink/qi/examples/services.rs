//! Lists the services a robot's ServiceDirectory knows, with their ids and endpoints.
//!
//! ```text
//! cargo run -p gesticulate-qi --example services -- tcp://pepper.local:9559
//! QI_PASSWORD=... QI_FINGERPRINT=sha256:... cargo run -p gesticulate-qi --example services -- tcps://nao@pepper.local:9503
//! ```

#[path = "common/mod.rs"]
mod common;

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
    let Some(url) = std::env::args().nth(1) else {
        return Err("usage: services ROBOT_URL".into());
    };
    let session = common::robot_session(&url)?;
    for service in session.services()? {
        println!(
            "{:4}  {:32}  {}",
            service.service_id,
            service.name,
            service.endpoints.join(" ")
        );
    }
    Ok(())
}
