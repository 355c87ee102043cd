//! Targets that fail on purpose, run only when named: they show the runner sees a panic,
//! an abort (an allocation past the address-space limit) and a hang, and names the input.
//! Of their three seeds (inputs 0, 1 and 2, unmutated) the first is accepted and the
//! other two fail their way.

use super::{SeedInput, Target};

fn seeds() -> Vec<SeedInput> {
    ["ok", "bad", "bad"]
        .map(|s| SeedInput::binary(s.as_bytes().to_vec()))
        .into()
}

pub fn targets() -> Vec<Target> {
    vec![
        Target {
            name: "selftest-panic",
            extension: "bin",
            seeds: |_| seeds(),
            run: |path| {
                if std::fs::read(path)? == b"bad" {
                    panic!("a panic on purpose");
                }
                Ok(())
            },
        },
        Target {
            name: "selftest-abort",
            extension: "bin",
            seeds: |_| seeds(),
            run: |path| {
                if std::fs::read(path)? == b"bad" {
                    // 64 GiB, past any address-space limit the runner sets.
                    let huge: Vec<u8> = vec![1; 64 << 30];
                    std::hint::black_box(&huge);
                }
                Ok(())
            },
        },
        Target {
            name: "selftest-hang",
            extension: "bin",
            seeds: |_| seeds(),
            run: |path| {
                if std::fs::read(path)? == b"bad" {
                    std::thread::sleep(std::time::Duration::from_secs(3600));
                }
                Ok(())
            },
        },
    ]
}
