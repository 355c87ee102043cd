//! Config files: TOML, one section a role (`[retarget]`, `[sink]`, …). Flags override
//! the file. Unknown keys are rejected, and every error names the file and the key.
//!
//! A role's config is a `#[serde(deny_unknown_fields, default)]` struct; the role loads
//! its section with [`load_section`] and then applies its flags over it.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// What was wrong with a config file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: unknown section [{section}] (known: {known})")]
    UnknownSection {
        path: PathBuf,
        section: String,
        known: String,
    },
}

/// The sections this process's binary knows, installed once at start from its role
/// registry ([`crate::launch::Registry::install_config_sections`]). The runtime lists no
/// role itself.
static KNOWN_SECTIONS: std::sync::OnceLock<Vec<&'static str>> = std::sync::OnceLock::new();

/// Sets the sections a config file may hold (the first call wins).
pub fn set_known_sections(sections: Vec<&'static str>) {
    let _ = KNOWN_SECTIONS.set(sections);
}

/// The sections installed, if any; without them (a library used on its own) any section
/// is accepted and only the role's own is read.
pub fn known_sections() -> Option<&'static [&'static str]> {
    KNOWN_SECTIONS.get().map(Vec::as_slice)
}

/// Loads section `section` of `path` into `T`; with no file, `T::default()`. The file
/// may hold other roles' sections (one file for a whole graph), but no unknown ones.
pub fn load_section<T: DeserializeOwned + Default>(
    path: Option<&Path>,
    section: &str,
) -> Result<T, ConfigError> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
        path: path.to_path_buf(),
        cause,
    })?;
    parse_section(&text, path, section, known_sections())
}

/// [`load_section`] over text already read (`path` is only for messages), with the
/// sections a file may hold (`None`: any).
pub fn parse_section<T: DeserializeOwned + Default>(
    text: &str,
    path: &Path,
    section: &str,
    known: Option<&[&str]>,
) -> Result<T, ConfigError> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: one_line(&e.to_string()),
    })?;
    if let Some(known) = known {
        if let Some(unknown) = table.keys().find(|k| !known.contains(&k.as_str())) {
            return Err(ConfigError::UnknownSection {
                path: path.to_path_buf(),
                section: unknown.clone(),
                known: known.join(", "),
            });
        }
    }
    match table.remove(section) {
        None => Ok(T::default()),
        Some(value) => value
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse {
                path: path.to_path_buf(),
                message: format!("[{section}] {}", one_line(&e.to_string())),
            }),
    }
}

/// toml's messages span lines (with a snippet of the file); keep the essential line.
pub fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with('|') && !l.chars().all(|c| c == '^' || c == ' ')
        })
        .collect::<Vec<_>>()
        .join(": ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Retarget {
        method: String,
        gain: f32,
    }

    fn parse(text: &str) -> Result<Retarget, ConfigError> {
        parse_section(
            text,
            Path::new("graph.toml"),
            "retarget",
            Some(&["retarget", "sink"]),
        )
    }

    #[test]
    fn reads_its_section_and_ignores_other_roles() {
        let r = parse("[retarget]\nmethod = \"paper\"\n[sink]\nrobot = \"sim\"\n").unwrap();
        assert_eq!(r.method, "paper");
        assert_eq!(r.gain, 0.0);
    }

    #[test]
    fn unknown_key_names_key_and_file() {
        let e = parse("[retarget]\nmethdo = \"paper\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("graph.toml") && e.contains("methdo"), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }

    #[test]
    fn unknown_section_is_rejected() {
        let e = parse("[retargetr]\n").unwrap_err().to_string();
        assert!(e.contains("retargetr") && e.contains("graph.toml"), "{e}");
    }

    #[test]
    fn wrong_type_names_the_key() {
        let e = parse("[retarget]\ngain = \"high\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("gain"), "{e}");
    }

    #[test]
    fn missing_file_is_an_error_naming_it() {
        let e = load_section::<Retarget>(Some(Path::new("/nonexistent/x.toml")), "retarget")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/x.toml"), "{e}");
    }
}
