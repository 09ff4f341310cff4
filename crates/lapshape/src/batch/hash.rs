//! Input hashes and the `done.json` record that makes a batch resumable.
//!
//! A subject's input hash is SHA-256 (the `sha2` crate) over, in this order, each part framed as
//! a tag, its length as a little-endian u64 and its bytes:
//!
//! 1. `"lapshape-batch-v1"` (the scheme), the lapshape version and the outputs generation
//!    ([`OUTPUTS_GENERATION`]);
//! 2. the template file's bytes;
//! 3. the image file's bytes;
//! 4. the label selector, as text (`label 16`, `nonzero`, `threshold >= 0.5`);
//! 5. the fit configuration as TOML ([`crate::fit::FitConfig::to_toml_string`]: every key, the
//!    defaults filled in, so a config file that only reformats or restates defaults hashes the
//!    same);
//! 6. the landmarks file's bytes, or a distinct "none" part.
//!
//! Framing makes the encoding injective: no two different input tuples give the same byte
//! stream. `done.json` records the input hash and the SHA-256 of each output file; a subject is
//! skipped only if both match, so an output replaced or truncated after the fact (or left from
//! an interrupted rerun) is noticed and the subject is fitted again.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{Error, ErrorKind, Result};

/// Version of the hash scheme (part of the hashed bytes).
pub const SCHEME: &str = "lapshape-batch-v1";

/// The generation of what a fit writes for given inputs (part of the hashed bytes), raised
/// whenever the same template, image, label, configuration and landmark file give different
/// outputs within one package version, so that a resumed batch refits its done subjects
/// instead of mixing two kinds of results. A change of a default is already seen by the hash
/// (the configuration is hashed with its defaults filled in); a change of what a file means is
/// not. Generation 2: landmarks given as points are template surface points (face and
/// barycentric weights) instead of their nearest vertices.
pub const OUTPUTS_GENERATION: &str = "2";

/// Lowercase hex of SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::with_capacity(64), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// SHA-256 of a file's bytes, as hex.
pub fn file_sha256(path: &Path) -> Result<String> {
    Ok(sha256_hex(&crate::io::read_file(path)?))
}

/// Builder of a framed SHA-256 over named parts.
#[derive(Clone)]
pub struct InputHasher {
    h: Sha256,
}

impl Default for InputHasher {
    fn default() -> Self {
        Self::new()
    }
}

impl InputHasher {
    /// A hasher that has absorbed the scheme, the lapshape version and the outputs generation.
    pub fn new() -> Self {
        let mut h = InputHasher { h: Sha256::new() };
        h.part("scheme", SCHEME.as_bytes());
        h.part("version", env!("CARGO_PKG_VERSION").as_bytes());
        h.part("outputs", OUTPUTS_GENERATION.as_bytes());
        h
    }

    /// Absorb one part: tag, length and bytes.
    pub fn part(&mut self, tag: &str, bytes: &[u8]) -> &mut Self {
        for b in [tag.as_bytes(), bytes] {
            self.h.update((b.len() as u64).to_le_bytes());
            self.h.update(b);
        }
        self
    }

    /// Absorb an optional part; `None` is distinct from every byte string.
    pub fn optional(&mut self, tag: &str, bytes: Option<&[u8]>) -> &mut Self {
        match bytes {
            Some(b) => self.part(tag, b).part("present", b"1"),
            None => self.part(tag, b"").part("present", b"0"),
        }
    }

    /// The hash, as hex.
    pub fn finish(self) -> String {
        hex(&self.h.finalize())
    }
}

/// The record written last into a subject's folder: the subject is complete and its outputs
/// belong to these inputs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DoneRecord {
    /// Subject id.
    pub id: String,
    /// The input hash (see the module documentation).
    pub input_hash: String,
    /// lapshape version that wrote the outputs.
    pub lapshape_version: String,
    /// Output file name → SHA-256 of its bytes, in name order.
    pub outputs: std::collections::BTreeMap<String, String>,
}

impl DoneRecord {
    /// Read `done.json`; `None` if it does not exist or does not parse (an unknown or
    /// damaged record means "not done").
    pub fn read(path: &Path) -> Option<DoneRecord> {
        let text = std::fs::read_to_string(path).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Whether the record is for `input_hash` and every listed output in `dir` still has its
    /// recorded hash.
    pub fn is_valid(&self, dir: &Path, input_hash: &str) -> bool {
        self.input_hash == input_hash
            && !self.outputs.is_empty()
            && self
                .outputs
                .iter()
                .all(|(name, h)| file_sha256(&dir.join(name)).is_ok_and(|x| &x == h))
    }

    /// Write the record atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::new(ErrorKind::Io, e.to_string()))?;
        crate::io::write_atomic(path, |w| {
            w.write_all(text.as_bytes())
                .and_then(|_| w.write_all(b"\n"))
                .map_err(crate::io::write_err)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_known_vectors() {
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn a_new_hasher_holds_the_scheme_version_and_outputs_generation_framed() {
        // The documented encoding, built by hand: tag and bytes, each with its length first.
        let mut by_hand = Sha256::new();
        for (tag, bytes) in [
            ("scheme", SCHEME),
            ("version", env!("CARGO_PKG_VERSION")),
            ("outputs", OUTPUTS_GENERATION),
        ] {
            for b in [tag.as_bytes(), bytes.as_bytes()] {
                by_hand.update((b.len() as u64).to_le_bytes());
                by_hand.update(b);
            }
        }
        let want: String = by_hand
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(InputHasher::new().finish(), want);
    }

    #[test]
    fn framing_separates_parts() {
        let h = |parts: &[(&str, &[u8])]| {
            let mut x = InputHasher::new();
            for (t, b) in parts {
                x.part(t, b);
            }
            x.finish()
        };
        assert_ne!(
            h(&[("a", b"xy"), ("b", b"z")]),
            h(&[("a", b"x"), ("b", b"yz")])
        );
        assert_eq!(h(&[("a", b"xy")]), h(&[("a", b"xy")]));
        let mut none = InputHasher::new();
        none.optional("lm", None);
        let mut empty = InputHasher::new();
        empty.optional("lm", Some(b""));
        assert_ne!(none.finish(), empty.finish());
    }

    #[test]
    fn done_record_checks_outputs() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("fit.vtk"), b"mesh").unwrap();
        let rec = DoneRecord {
            id: "s".into(),
            input_hash: "h1".into(),
            lapshape_version: "0".into(),
            outputs: [("fit.vtk".to_string(), sha256_hex(b"mesh"))].into(),
        };
        let p = dir.path().join("done.json");
        rec.write(&p).unwrap();
        let back = DoneRecord::read(&p).unwrap();
        assert_eq!(back, rec);
        assert!(back.is_valid(dir.path(), "h1"));
        assert!(!back.is_valid(dir.path(), "h2"));
        std::fs::write(dir.path().join("fit.vtk"), b"mesh!").unwrap();
        assert!(!back.is_valid(dir.path(), "h1"));
        std::fs::write(&p, b"{ truncated").unwrap();
        assert!(DoneRecord::read(&p).is_none());
    }
}
