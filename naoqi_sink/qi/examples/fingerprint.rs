//! Prints the fingerprint of the certificate a NAOqi 2.9 robot presents, without logging
//! in: compare it with the robot's own certificate before trusting it.
//!
//! ```text
//! cargo run -p gesticulate-qi --example fingerprint -- tcps://pepper.local:9503
//! ```

use gesticulate_qi::{presented_certificate, Endpoint};

fn main() -> std::process::ExitCode {
    let Some(url) = std::env::args().nth(1) else {
        eprintln!("usage: fingerprint tcps://HOST:9503");
        return std::process::ExitCode::FAILURE;
    };
    match Endpoint::parse(&url).and_then(|e| presented_certificate(&e)) {
        Ok(fingerprint) => {
            println!("{fingerprint}");
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
