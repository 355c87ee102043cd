//! Trust on first use for a NAOqi 2.9 robot's TLS certificate, as SSH does with
//! `known_hosts`: the first connection to a `HOST:PORT` records its certificate's SHA-256
//! fingerprint in `known_robots` (and says so in the log); a later connection whose
//! certificate differs is refused inside the TLS handshake, before the password is sent.
//!
//! The file (`$XDG_CONFIG_HOME/gesticulate/known_robots`, `~/.config/...` without it, or
//! `--known-robots FILE`) has one robot a line, `HOST:PORT sha256:HEX`; blank lines and
//! lines starting with `#` are ignored. The core ([`KnownRobots::parse`],
//! [`KnownRobots::judge`], [`KnownRobots::recorded`]) is pure; [`TrustOnFirstUse`] is the
//! policy the qi client asks during the handshake, reading the file each time and writing
//! it atomically (a temporary file renamed over it).

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

use gesticulate_qi::{CertificatePolicy, Endpoint, Fingerprint};

/// The file's name in the configuration folder.
pub const FILE_NAME: &str = "known_robots";

/// The first line of a file this program creates.
const HEADER: &str = "# Robots whose TLS certificate gesticulate trusts, one `HOST:PORT sha256:FINGERPRINT` a line,\n# recorded at the first connection. A robot whose certificate changed (a reinstall) is refused\n# until its line is removed.\n";

/// What is wrong with a known_robots file, or with reading or writing it.
#[derive(Debug, thiserror::Error)]
pub enum KnownRobotsError {
    #[error("{file}:{line}: {why} (expected `HOST:PORT sha256:HEX`; `#` starts a comment)")]
    Malformed {
        file: PathBuf,
        line: usize,
        why: String,
    },
    #[error("{file}: {cause}")]
    Io {
        file: PathBuf,
        cause: std::io::Error,
    },
    #[error("no place for known_robots: neither XDG_CONFIG_HOME nor HOME is set (give --known-robots FILE)")]
    NoConfigDir,
}

/// One recorded robot.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Entry {
    key: String,
    fingerprint: Fingerprint,
    /// Its line in the file, from 1.
    line: usize,
}

/// The robots a known_robots file records.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct KnownRobots {
    entries: Vec<Entry>,
}

/// What to do with the certificate a robot presents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The one recorded for this robot: go on.
    Known,
    /// None recorded for this robot: go on, and record it.
    New,
    /// Another one was recorded, on `line`: refuse.
    Changed { recorded: Fingerprint, line: usize },
}

/// The key of a robot in the file: `HOST:PORT` as the URL names it (`[ADDR]:PORT` for an
/// IPv6 address), so two names of one robot are two entries, as in SSH.
pub fn key(endpoint: &Endpoint) -> String {
    if endpoint.host.contains(':') {
        format!("[{}]:{}", endpoint.host, endpoint.port)
    } else {
        format!("{}:{}", endpoint.host, endpoint.port)
    }
}

impl KnownRobots {
    /// Parses a file's text; `file` only names it in errors. A robot listed twice is an
    /// error too (which line would count?).
    pub fn parse(text: &str, file: &Path) -> Result<KnownRobots, KnownRobotsError> {
        let mut entries: Vec<Entry> = Vec::new();
        for (index, raw) in text.lines().enumerate() {
            let line = index + 1;
            let malformed = |why: String| KnownRobotsError::Malformed {
                file: file.to_path_buf(),
                line,
                why,
            };
            let content = raw.trim();
            if content.is_empty() || content.starts_with('#') {
                continue;
            }
            let fields: Vec<&str> = content.split_whitespace().collect();
            let [key, fingerprint] = fields[..] else {
                return Err(malformed(format!("{} fields, not 2", fields.len())));
            };
            let valid_key = key
                .rsplit_once(':')
                .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
            if !valid_key {
                return Err(malformed(format!("{key:?} is not HOST:PORT")));
            }
            let fingerprint: Fingerprint =
                fingerprint.parse().map_err(|e| malformed(format!("{e}")))?;
            if let Some(first) = entries.iter().find(|e| e.key == key) {
                return Err(malformed(format!(
                    "{key} is already on line {}",
                    first.line
                )));
            }
            entries.push(Entry {
                key: key.to_string(),
                fingerprint,
                line,
            });
        }
        Ok(KnownRobots { entries })
    }

    /// What to do with `presented` from the robot `key`.
    pub fn judge(&self, key: &str, presented: &Fingerprint) -> Verdict {
        match self.entries.iter().find(|e| e.key == key) {
            None => Verdict::New,
            Some(e) if e.fingerprint == *presented => Verdict::Known,
            Some(e) => Verdict::Changed {
                recorded: e.fingerprint,
                line: e.line,
            },
        }
    }

    /// The text of the file `text` with `key` recorded as `fingerprint` (one line added at
    /// the end; a new file starts with a header saying what it is), and that line's number.
    pub fn recorded(text: &str, key: &str, fingerprint: &Fingerprint) -> (String, usize) {
        let mut out = if text.is_empty() {
            HEADER.to_string()
        } else {
            text.to_string()
        };
        if !out.ends_with('\n') {
            out.push('\n');
        }
        let line = out.lines().count() + 1;
        out.push_str(&format!("{key} {fingerprint}\n"));
        (out, line)
    }
}

/// Why a robot's changed certificate is refused, and what to do about it.
pub fn changed_message(
    key: &str,
    presented: &Fingerprint,
    recorded: &Fingerprint,
    file: &Path,
    line: usize,
) -> String {
    format!(
        "the robot at {key} presented the certificate {presented}, but {file}:{line} records {recorded} for it. \
         Someone may be answering in the robot's place; if the robot's certificate was changed on purpose \
         (a reinstall), check the new one (`gesticulate robot-fingerprint tcps://{key}`, and on the robot) \
         and remove line {line} from {file}",
        file = file.display()
    )
}

/// Where known_robots lives by default, from `XDG_CONFIG_HOME` and `HOME` (as the XDG base
/// directory spec says: a relative or empty `XDG_CONFIG_HOME` counts as unset).
pub fn default_path(
    xdg_config_home: Option<OsString>,
    home: Option<OsString>,
) -> Result<PathBuf, KnownRobotsError> {
    let absolute = |v: Option<OsString>| v.map(PathBuf::from).filter(|p| p.is_absolute());
    let config = absolute(xdg_config_home)
        .or_else(|| absolute(home).map(|h| h.join(".config")))
        .ok_or(KnownRobotsError::NoConfigDir)?;
    Ok(config.join("gesticulate").join(FILE_NAME))
}

/// [`default_path`] from this process's environment.
pub fn default_path_from_env() -> Result<PathBuf, KnownRobotsError> {
    default_path(
        std::env::var_os("XDG_CONFIG_HOME"),
        std::env::var_os("HOME"),
    )
}

/// The file's text and robots (none when it does not exist yet).
pub fn load(file: &Path) -> Result<(String, KnownRobots), KnownRobotsError> {
    let text = match std::fs::read_to_string(file) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(cause) => {
            return Err(KnownRobotsError::Io {
                file: file.to_path_buf(),
                cause,
            })
        }
    };
    let known = KnownRobots::parse(&text, file)?;
    Ok((text, known))
}

/// Writes `text` to `file` atomically: a temporary file in the same folder, flushed to
/// disk, then renamed over it (a crash leaves the old file or the new, never half).
fn write_atomically(file: &Path, text: &str) -> Result<(), KnownRobotsError> {
    let io = |cause| KnownRobotsError::Io {
        file: file.to_path_buf(),
        cause,
    };
    let dir = file
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
    let mut temp = tempfile::NamedTempFile::new_in(dir).map_err(io)?;
    temp.write_all(text.as_bytes()).map_err(io)?;
    temp.as_file().sync_all().map_err(io)?;
    temp.persist(file).map_err(|e| io(e.error))?;
    Ok(())
}

/// The qi client's certificate policy for one robot: trust on first use in `file`.
#[derive(Debug, Clone)]
pub struct TrustOnFirstUse {
    file: PathBuf,
    key: String,
}

impl TrustOnFirstUse {
    pub fn new(file: PathBuf, endpoint: &Endpoint) -> TrustOnFirstUse {
        TrustOnFirstUse {
            file,
            key: key(endpoint),
        }
    }

    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The verdict on `presented` by the file as it is now.
    pub fn judge(&self, presented: &Fingerprint) -> Result<Verdict, KnownRobotsError> {
        Ok(load(&self.file)?.1.judge(&self.key, presented))
    }

    fn refusal(&self, verdict: Verdict, presented: &Fingerprint) -> Result<(), String> {
        match verdict {
            Verdict::Known | Verdict::New => Ok(()),
            Verdict::Changed { recorded, line } => Err(changed_message(
                &self.key, presented, &recorded, &self.file, line,
            )),
        }
    }
}

impl CertificatePolicy for TrustOnFirstUse {
    fn check(&self, presented: &Fingerprint) -> Result<(), String> {
        let verdict = self.judge(presented).map_err(|e| e.to_string())?;
        self.refusal(verdict, presented)
    }

    /// Records a first use (read again: another sink may have recorded it meanwhile).
    fn accepted(&self, presented: &Fingerprint) -> Result<(), String> {
        let (text, known) = load(&self.file).map_err(|e| e.to_string())?;
        let verdict = known.judge(&self.key, presented);
        if verdict != Verdict::New {
            return self.refusal(verdict, presented);
        }
        let (text, line) = KnownRobots::recorded(&text, &self.key, presented);
        write_atomically(&self.file, &text).map_err(|e| {
            format!("{e}: cannot record the robot's certificate (give a writable --known-robots FILE, or --robot-fingerprint)")
        })?;
        tracing::info!(
            robot = %self.key,
            certificate = %presented,
            known_robots = %format!("{}:{line}", self.file.display()),
            "first connection to this robot: its certificate is trusted from now on, recorded in known_robots; a robot presenting another one will be refused"
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fp(seed: &str) -> Fingerprint {
        Fingerprint::of(seed.as_bytes())
    }

    #[test]
    fn new_known_and_changed() {
        let file = Path::new("known_robots");
        let (text, line) = KnownRobots::recorded("", "pepper.local:9503", &fp("a"));
        assert!(text.starts_with('#'));
        let known = KnownRobots::parse(&text, file).unwrap();
        assert_eq!(known.judge("pepper.local:9503", &fp("a")), Verdict::Known);
        assert_eq!(known.judge("10.0.0.5:9503", &fp("a")), Verdict::New);
        assert_eq!(
            known.judge("pepper.local:9503", &fp("b")),
            Verdict::Changed {
                recorded: fp("a"),
                line
            }
        );
        assert_eq!(
            text.lines().nth(line - 1).unwrap().split(' ').next(),
            Some("pepper.local:9503")
        );
        // A second robot is added below, the first kept.
        let (text, second) = KnownRobots::recorded(&text, "[::1]:9503", &fp("c"));
        assert_eq!(second, line + 1);
        let known = KnownRobots::parse(&text, file).unwrap();
        assert_eq!(known.judge("[::1]:9503", &fp("c")), Verdict::Known);
        assert_eq!(known.judge("pepper.local:9503", &fp("a")), Verdict::Known);
        // A file without a final newline still gets a line of its own.
        let (text, _) = KnownRobots::recorded("a:1 sha256:00", "b:2", &fp("d"));
        assert!(text.contains("\nb:2 sha256:"), "{text}");
    }

    #[test]
    fn keys_are_host_and_port() {
        let e = Endpoint::parse("tcps://nao@pepper.local:9503").unwrap();
        assert_eq!(key(&e), "pepper.local:9503");
        let e = Endpoint::parse("tcps://[fe80::1]:9503").unwrap();
        assert_eq!(key(&e), "[fe80::1]:9503");
    }

    #[test]
    fn a_malformed_line_names_file_and_line() {
        let file = Path::new("/home/u/.config/gesticulate/known_robots");
        let good = format!("# robots\n\npepper:9503 {}\n", fp("a"));
        assert_eq!(KnownRobots::parse(&good, file).unwrap().entries.len(), 1);
        for (bad, why) in [
            ("pepper:9503\n".to_string(), "1 fields"),
            (format!("pepper {}\n", fp("a")), "HOST:PORT"),
            ("pepper:9503 sha256:abc\n".to_string(), "64 hex digits"),
            (
                format!("{good}pepper:9503 {}\n", fp("b")),
                "already on line 3",
            ),
        ] {
            let e = KnownRobots::parse(&bad, file).unwrap_err().to_string();
            let line = bad.lines().count();
            assert!(
                e.contains(&format!("{}:{line}:", file.display())) && e.contains(why),
                "{e}"
            );
        }
    }

    #[test]
    fn the_refusal_says_both_fingerprints_the_file_and_the_fix() {
        let m = changed_message(
            "pepper:9503",
            &fp("new"),
            &fp("old"),
            Path::new("/k/known_robots"),
            4,
        );
        for part in [
            fp("new").to_string(),
            fp("old").to_string(),
            "/k/known_robots:4".to_string(),
            "remove line 4".to_string(),
            "gesticulate robot-fingerprint tcps://pepper:9503".to_string(),
        ] {
            assert!(m.contains(&part), "{part} not in {m}");
        }
    }

    #[test]
    fn the_default_place_follows_xdg() {
        let p =
            |x: Option<&str>, h: Option<&str>| default_path(x.map(Into::into), h.map(Into::into));
        assert_eq!(
            p(Some("/x"), Some("/h")).unwrap(),
            Path::new("/x/gesticulate/known_robots")
        );
        assert_eq!(
            p(None, Some("/h")).unwrap(),
            Path::new("/h/.config/gesticulate/known_robots")
        );
        // Empty or relative XDG_CONFIG_HOME counts as unset.
        assert_eq!(
            p(Some(""), Some("/h")).unwrap(),
            Path::new("/h/.config/gesticulate/known_robots")
        );
        assert_eq!(
            p(Some("rel"), Some("/h")).unwrap(),
            Path::new("/h/.config/gesticulate/known_robots")
        );
        assert!(p(None, None)
            .unwrap_err()
            .to_string()
            .contains("--known-robots"));
    }

    #[test]
    fn the_policy_records_once_then_refuses_another_certificate() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("config/gesticulate/known_robots");
        let endpoint = Endpoint::parse("tcps://127.0.0.1:9503").unwrap();
        let policy = TrustOnFirstUse::new(file.clone(), &endpoint);
        policy.check(&fp("robot")).unwrap();
        assert!(!file.exists(), "nothing recorded before the handshake ends");
        policy.accepted(&fp("robot")).unwrap();
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(
            text.contains(&format!("127.0.0.1:9503 {}", fp("robot"))),
            "{text}"
        );
        policy.check(&fp("robot")).unwrap();
        policy.accepted(&fp("robot")).unwrap();
        assert_eq!(
            std::fs::read_to_string(&file).unwrap(),
            text,
            "recorded once"
        );
        let e = policy.check(&fp("impostor")).unwrap_err();
        assert!(
            e.contains(&fp("impostor").to_string()) && e.contains(&fp("robot").to_string()),
            "{e}"
        );
        // Only the temporary file's rename wrote there: nothing else is left in the folder.
        assert_eq!(
            std::fs::read_dir(file.parent().unwrap()).unwrap().count(),
            1
        );
        // A malformed file is an error naming it, not a first use.
        std::fs::write(&file, "garbage\n").unwrap();
        let e = policy.check(&fp("robot")).unwrap_err();
        assert!(e.contains("known_robots:1"), "{e}");
    }
}
