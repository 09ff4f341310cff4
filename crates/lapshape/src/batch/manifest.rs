//! The cohort manifest: a CSV file with a header row.
//!
//! | column | required | meaning |
//! |---|---|---|
//! | `id` | yes | subject id: the name of its output folder (`[A-Za-z0-9._-]`, not starting with `.`) |
//! | `image` | yes | the segmented image; a relative path resolves against the manifest's folder |
//! | `label` | no | the label selector of this subject (`16`, `nonzero`, `>=0.5`); empty = the batch default |
//! | `group` | no | a group name, copied to the summary |
//! | any other | no | covariates, copied to the summary in manifest order |
//!
//! Fields follow RFC 4180 (quoted fields may hold commas, quotes doubled, line breaks); blank
//! lines are ignored, surrounding spaces of unquoted fields are trimmed. [`Manifest::read`]
//! validates the whole file before returning and reports every problem at once (one
//! [`ErrorKind::InvalidInput`] error naming the manifest and each line): a missing or repeated
//! column, empty ids, ids unsafe as folder names, duplicate ids (also ids differing only in
//! case, which collide on case-insensitive file systems), empty image paths and invalid label
//! selectors. Missing image files are listed by [`Manifest::missing_images`] and turned into
//! one such error by [`Manifest::require_images`]; the batch runner instead records them as
//! failed subjects so that the rest of the cohort still runs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, ErrorKind, Result};
use crate::image::label::LabelSelector;

/// Longest accepted subject id, in bytes.
pub const MAX_ID_LEN: usize = 128;

/// One row of the manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Subject {
    /// Line of the row in the manifest file (1-based; the header is line 1).
    pub line: usize,
    /// Subject id (safe as a folder name).
    pub id: String,
    /// The image path as written in the manifest.
    pub image_field: String,
    /// The image path resolved against the manifest's folder.
    pub image: PathBuf,
    /// The label selector of the `label` column, if the row has one.
    pub label: Option<LabelSelector>,
    /// The `group` column ("" when absent).
    pub group: String,
    /// Covariate columns (name, value) in manifest order.
    pub covariates: Vec<(String, String)>,
}

/// A validated manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The manifest file.
    pub path: PathBuf,
    /// Names of the covariate columns, in manifest order.
    pub covariate_names: Vec<String>,
    /// Subjects in manifest order.
    pub subjects: Vec<Subject>,
}

/// Whether `id` is usable as a folder name on every common file system.
pub fn id_is_safe(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= MAX_ID_LEN
        && !id.starts_with('.')
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

impl Manifest {
    /// Read and validate a manifest file.
    pub fn read(path: &Path) -> Result<Manifest> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let base = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        Manifest::parse(&bytes, base)
            .map_err(|e| e.with_path(path))
            .map(|mut m| {
                m.path = path.to_path_buf();
                m
            })
    }

    /// Parse and validate manifest bytes; relative image paths resolve against `base`. The
    /// returned manifest's `path` is empty ([`Manifest::read`] sets it).
    pub fn parse(bytes: &[u8], base: &Path) -> Result<Manifest> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(bytes);
        let mut records = Vec::new();
        let (mut line_count, mut counted) = (0usize, 0usize);
        for rec in reader.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map(|p| p.line()).unwrap_or(0);
                Error::invalid_input(format!("line {line}: not valid CSV: {e}"))
            })?;
            // The line from the byte offset (csv's own line count skips blank lines).
            let mut byte = rec
                .position()
                .map_or(0, |p| p.byte() as usize)
                .min(bytes.len());
            // The position may precede blank lines the reader skipped.
            while byte < bytes.len() && matches!(bytes[byte], b'\n' | b'\r') {
                byte += 1;
            }
            line_count += bytes[counted..byte].iter().filter(|&&b| b == b'\n').count();
            counted = byte;
            let line = line_count + 1;
            if rec.iter().all(|f| f.is_empty()) {
                continue;
            }
            records.push((line, rec));
        }
        let Some((header_line, header)) = records.first().cloned() else {
            return Err(Error::invalid_input(
                "the manifest is empty; it needs a header row with at least the columns id,image",
            ));
        };
        // A header of one field holding a tab, semicolon or space between column names is
        // another delimiter, not missing columns.
        if header.len() == 1 {
            for (sep, what) in [('\t', "tab"), (';', "semicolon"), (' ', "space")] {
                if header[0].split(sep).filter(|f| !f.is_empty()).count() >= 2 {
                    return Err(Error::invalid_input(format!(
                        "line {header_line}: the manifest is not comma-separated (its header is \
                         {what}-separated: {:?}); write it as CSV with the columns \
                         id,image[,label,group,covariates...]",
                        &header[0]
                    )));
                }
            }
        }
        let mut problems: Vec<String> = Vec::new();
        let names: Vec<String> = header.iter().map(|h| h.to_ascii_lowercase()).collect();
        let mut seen_cols: BTreeMap<&str, usize> = BTreeMap::new();
        for (i, n) in names.iter().enumerate() {
            if n.is_empty() {
                problems.push(format!("line {header_line}: column {} has no name", i + 1));
            } else if let Some(&j) = seen_cols.get(n.as_str()) {
                problems.push(format!(
                    "line {header_line}: column \"{n}\" appears twice (columns {} and {})",
                    j + 1,
                    i + 1
                ));
            } else {
                seen_cols.insert(n.as_str(), i);
            }
        }
        let col = |name: &str| names.iter().position(|n| n == name);
        let (id_col, image_col) = (col("id"), col("image"));
        for (name, c) in [("id", id_col), ("image", image_col)] {
            if c.is_none() {
                problems.push(format!(
                    "line {header_line}: the header has no \"{name}\" column (required: id,image; optional: label, group, covariates)"
                ));
            }
        }
        let (Some(id_col), Some(image_col)) = (id_col, image_col) else {
            return Err(listed(problems));
        };
        let label_col = col("label");
        let group_col = col("group");
        let cov_cols: Vec<usize> = (0..names.len())
            .filter(|&i| ![Some(id_col), Some(image_col), label_col, group_col].contains(&Some(i)))
            .collect();
        let covariate_names: Vec<String> =
            cov_cols.iter().map(|&i| header[i].to_string()).collect();

        let mut subjects = Vec::new();
        let mut first_line: BTreeMap<String, (usize, String)> = BTreeMap::new();
        for (line, rec) in records.iter().skip(1) {
            let line = *line;
            if rec.len() != names.len() {
                problems.push(format!(
                    "line {line}: {} fields, but the header has {}",
                    rec.len(),
                    names.len()
                ));
                continue;
            }
            let id = rec[id_col].to_string();
            if id.is_empty() {
                problems.push(format!("line {line}: empty id"));
            } else if !id_is_safe(&id) {
                problems.push(format!(
                    "line {line}: id \"{id}\" is unsafe as a folder name (use letters, digits, '.', '_' and '-', not starting with '.', at most {MAX_ID_LEN} bytes)"
                ));
            } else {
                match first_line.get(&id.to_ascii_lowercase()) {
                    Some((l, other)) if *other == id => {
                        problems.push(format!("line {line}: duplicate id \"{id}\" (first on line {l})"))
                    }
                    Some((l, other)) => problems.push(format!(
                        "line {line}: id \"{id}\" differs from \"{other}\" (line {l}) only in case; the two would share a folder on case-insensitive file systems"
                    )),
                    None => {
                        first_line.insert(id.to_ascii_lowercase(), (line, id.clone()));
                    }
                }
            }
            let image_field = rec[image_col].to_string();
            if image_field.is_empty() {
                problems.push(format!("line {line}: empty image path"));
            }
            let label = match label_col.map(|c| &rec[c]) {
                None | Some("") => None,
                Some(text) => match text.parse::<LabelSelector>() {
                    Ok(s) => Some(s),
                    Err(e) => {
                        problems.push(format!("line {line}: {}", e.message()));
                        None
                    }
                },
            };
            let p = Path::new(&image_field);
            let image = if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            };
            subjects.push(Subject {
                line,
                id,
                image_field,
                image,
                label,
                group: group_col.map(|c| rec[c].to_string()).unwrap_or_default(),
                covariates: cov_cols
                    .iter()
                    .zip(&covariate_names)
                    .map(|(&c, n)| (n.clone(), rec[c].to_string()))
                    .collect(),
            });
        }
        if subjects.is_empty() && problems.is_empty() {
            problems.push("the manifest has a header but no subject rows".to_string());
        }
        if !problems.is_empty() {
            return Err(listed(problems));
        }
        Ok(Manifest {
            path: PathBuf::new(),
            covariate_names,
            subjects,
        })
    }

    /// Subjects whose image file does not exist or is not a file, with a message each.
    pub fn missing_images(&self) -> Vec<(&Subject, String)> {
        self.subjects
            .iter()
            .filter(|s| !s.image.is_file())
            .map(|s| {
                (
                    s,
                    format!(
                        "line {}: subject \"{}\": image \"{}\" not found (resolved to {})",
                        s.line,
                        s.id,
                        s.image_field,
                        s.image.display()
                    ),
                )
            })
            .collect()
    }

    /// Fail with one error listing every subject whose image is missing.
    pub fn require_images(&self) -> Result<()> {
        let missing: Vec<String> = self.missing_images().into_iter().map(|(_, m)| m).collect();
        if missing.is_empty() {
            Ok(())
        } else {
            Err(listed(missing).with_path(&self.path))
        }
    }

    /// The subject with this id.
    pub fn subject(&self, id: &str) -> Option<&Subject> {
        self.subjects.iter().find(|s| s.id == id)
    }
}

fn listed(problems: Vec<String>) -> Error {
    let n = problems.len();
    let mut msg = format!(
        "invalid manifest: {n} problem{}",
        if n == 1 { "" } else { "s" }
    );
    for p in problems {
        msg.push_str("\n  ");
        msg.push_str(&p);
    }
    Error::new(ErrorKind::InvalidInput, msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_fields_covariates_and_relative_paths() {
        let text = "id,image,label,group,age,\"note, free\"\n\
                    s1,a.nii.gz,16,ctl,61,\"has, comma\"\n\
                    \n\
                    s-2 ,\"/abs/b.nii\",,pat,70,\"say \"\"hi\"\"\nnext line\"\n";
        let m = Manifest::parse(text.as_bytes(), Path::new("/data/cohort")).unwrap();
        assert_eq!(m.covariate_names, vec!["age", "note, free"]);
        assert_eq!(m.subjects.len(), 2);
        let (a, b) = (&m.subjects[0], &m.subjects[1]);
        assert_eq!(a.id, "s1");
        assert_eq!(a.line, 2);
        assert_eq!(a.image, PathBuf::from("/data/cohort/a.nii.gz"));
        assert_eq!(a.label, Some(LabelSelector::Label(16.0)));
        assert_eq!(a.group, "ctl");
        assert_eq!(a.covariates[1], ("note, free".into(), "has, comma".into()));
        assert_eq!(b.id, "s-2");
        assert_eq!(b.line, 4);
        assert_eq!(b.image, PathBuf::from("/abs/b.nii"));
        assert_eq!(b.label, None);
        assert_eq!(b.covariates[1].1, "say \"hi\"\nnext line");
    }

    #[test]
    fn every_problem_is_listed_with_its_line() {
        let text = "ID,Image,label\n\
                    a,x.nii,1\n\
                    ,y.nii,1\n\
                    a,z.nii,1\n\
                    ../up,w.nii,1\n\
                    A,v.nii,1\n\
                    b,,1\n\
                    c,u.nii,sixteen\n\
                    d,t.nii\n";
        let e = Manifest::parse(text.as_bytes(), Path::new(".")).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput);
        let m = e.message();
        assert!(m.starts_with("invalid manifest: 7 problems"), "{m}");
        for needle in [
            "line 3: empty id",
            "line 4: duplicate id \"a\" (first on line 2)",
            "line 5: id \"../up\" is unsafe",
            "line 6: id \"A\" differs from \"a\" (line 2) only in case",
            "line 7: empty image path",
            "line 8: label selector 'sixteen'",
            "line 9: 2 fields, but the header has 3",
        ] {
            assert!(m.contains(needle), "missing {needle:?} in\n{m}");
        }
    }

    #[test]
    fn other_delimiters_are_named() {
        for (text, what) in [
            (&b"id\timage\nx\ty\n"[..], "tab-separated"),
            (&b"id;image;label\nx;y;1\n"[..], "semicolon-separated"),
        ] {
            let e = Manifest::parse(text, Path::new(".")).unwrap_err();
            assert!(
                e.message().contains("not comma-separated"),
                "{}",
                e.message()
            );
            assert!(e.message().contains(what), "{}", e.message());
        }
        // One column is still reported as a missing column.
        let e = Manifest::parse(b"id\nx\n", Path::new(".")).unwrap_err();
        assert!(
            e.message().contains("no \"image\" column"),
            "{}",
            e.message()
        );
    }

    #[test]
    fn header_problems() {
        let e = Manifest::parse(b"subject,image\nx,y\n", Path::new(".")).unwrap_err();
        assert!(e.message().contains("no \"id\" column"), "{}", e.message());
        let e = Manifest::parse(b"id,image,id\nx,y,z\n", Path::new(".")).unwrap_err();
        assert!(
            e.message().contains("\"id\" appears twice"),
            "{}",
            e.message()
        );
        let e = Manifest::parse(b"", Path::new(".")).unwrap_err();
        assert!(e.message().contains("empty"));
        let e = Manifest::parse(b"id,image\n", Path::new(".")).unwrap_err();
        assert!(e.message().contains("no subject rows"));
    }

    #[test]
    fn safe_ids() {
        for ok in ["sub-01", "a.b_c", "X9"] {
            assert!(id_is_safe(ok), "{ok}");
        }
        for bad in ["", ".", "..", ".hidden", "a/b", "a\\b", "a b", "é", "con:x"] {
            assert!(!id_is_safe(bad), "{bad}");
        }
        assert!(!id_is_safe(&"x".repeat(MAX_ID_LEN + 1)));
    }

    #[test]
    fn missing_images_are_listed_together() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("here.nii"), b"x").unwrap();
        let path = dir.path().join("m.csv");
        std::fs::write(&path, "id,image\na,here.nii\nb,gone.nii\nc,also-gone.nii\n").unwrap();
        let m = Manifest::read(&path).unwrap();
        let missing = m.missing_images();
        assert_eq!(
            missing
                .iter()
                .map(|(s, _)| s.id.as_str())
                .collect::<Vec<_>>(),
            ["b", "c"]
        );
        let e = m.require_images().unwrap_err();
        assert_eq!(e.path(), Some(path.as_path()));
        assert!(e.message().contains("2 problems"));
        assert!(e
            .message()
            .contains("line 3: subject \"b\": image \"gone.nii\" not found"));
        assert!(e.message().contains("line 4: subject \"c\""));
    }
}
