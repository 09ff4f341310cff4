//! The model of a study: the per-subject variables, the model formula, the design matrix and the
//! contrasts.
//!
//! # Variables
//! A CSV table with a header row and an `id` column (case-insensitive); every other column is a
//! variable. A column whose every value parses as a number is continuous, any other column is a
//! factor (its levels sorted as text). A variable the model uses must have a value for every
//! subject: an empty cell is an error naming the subject and the column, never a silent
//! exclusion.
//!
//! # Formula
//! Terms joined by `+`: a variable (`age`), an interaction (`group:age`) or a crossing
//! (`group*age` = `group + age + group:age`). The intercept is always in the model; the formula
//! `1` is the intercept alone (a one-sample design). Factors enter with treatment coding: one
//! indicator column per level except the first (the reference). Columns are named
//! `(Intercept)`, `age`, `group[patient]`, `group[patient]:age`.
//!
//! # Contrasts
//! - A term of the model (`group`, `age`, `group:age`) tests all its columns at once: a t-test
//!   when it has one column, an F-test otherwise.
//! - A linear combination of columns: `group[patient] - group[control]`, `2*age`, where a
//!   factor's reference level names a zero column: a t-test.
//! - Several combinations separated by `;`: an F-test of them jointly.
//! - `NAME=SPEC` names the contrast (the name of its output folder); otherwise the name is the
//!   specification with every character other than letters, digits, `-` and `_` replaced by `_`.
//!
//! Without contrasts, every term of the model but the intercept is tested (the intercept-only
//! model tests the intercept).

use std::collections::BTreeMap;
use std::path::Path;

use lapshape::error::{Error, Result};

/// One variable of the table.
#[derive(Debug, Clone, PartialEq)]
pub enum Variable {
    /// Numbers, one per subject.
    Continuous(Vec<f64>),
    /// Level index per subject into `levels` (sorted).
    Factor {
        /// The levels, sorted as text.
        levels: Vec<String>,
        /// Each subject's level.
        codes: Vec<usize>,
    },
}

/// The variables of the subjects of a study, in subject order.
#[derive(Debug, Clone, Default)]
pub struct Variables {
    /// Subject ids.
    pub ids: Vec<String>,
    /// Raw text values per column name (header order), one per subject ("" when missing).
    pub columns: Vec<(String, Vec<String>)>,
}

impl Variables {
    /// Read a CSV table with an `id` column.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = lapshape::io::read_file(path)?;
        Self::parse(&bytes).map_err(|e| e.with_path(path))
    }

    /// Parse CSV text with an `id` column.
    pub fn parse(bytes: &[u8]) -> Result<Self> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .flexible(false)
            .from_reader(bytes);
        let headers = reader
            .headers()
            .map_err(|e| Error::format(format!("the variables table's header row: {e}")))?
            .clone();
        let id_col = headers
            .iter()
            .position(|h| h.eq_ignore_ascii_case("id"))
            .ok_or_else(|| {
                Error::format(format!(
                    "the variables table has no `id` column (its columns: {})",
                    headers.iter().collect::<Vec<_>>().join(", ")
                ))
            })?;
        let mut names: Vec<String> = Vec::new();
        for (i, h) in headers.iter().enumerate() {
            if i == id_col {
                continue;
            }
            if h.is_empty() {
                return Err(Error::format(format!(
                    "column {} of the variables table has an empty name",
                    i + 1
                )));
            }
            if names.iter().any(|n| n == h) {
                return Err(Error::format(format!(
                    "the variables table has two columns named `{h}`"
                )));
            }
            names.push(h.to_string());
        }
        let mut ids = Vec::new();
        let mut columns: Vec<(String, Vec<String>)> =
            names.into_iter().map(|n| (n, Vec::new())).collect();
        for (row, rec) in reader.records().enumerate() {
            let rec = rec
                .map_err(|e| Error::format(format!("the variables table, row {}: {e}", row + 2)))?;
            let id = rec.get(id_col).unwrap_or("").to_string();
            if id.is_empty() {
                return Err(Error::format(format!(
                    "the variables table, row {}: empty id",
                    row + 2
                )));
            }
            if ids.contains(&id) {
                return Err(Error::format(format!(
                    "the variables table lists subject `{id}` twice"
                )));
            }
            ids.push(id);
            let mut c = 0;
            for (i, v) in rec.iter().enumerate() {
                if i != id_col {
                    columns[c].1.push(v.to_string());
                    c += 1;
                }
            }
        }
        Ok(Variables { ids, columns })
    }

    /// The rows for `subjects` (in that order): every subject must be in the table.
    pub fn select(&self, subjects: &[String]) -> Result<Variables> {
        let index: BTreeMap<&str, usize> = self
            .ids
            .iter()
            .enumerate()
            .map(|(i, id)| (id.as_str(), i))
            .collect();
        let missing: Vec<&str> = subjects
            .iter()
            .filter(|s| !index.contains_key(s.as_str()))
            .map(String::as_str)
            .collect();
        if !missing.is_empty() {
            return Err(Error::invalid_input(format!(
                "{} subject(s) have no row in the variables table: {}",
                missing.len(),
                preview(&missing)
            )));
        }
        let rows: Vec<usize> = subjects.iter().map(|s| index[s.as_str()]).collect();
        Ok(Variables {
            ids: subjects.to_vec(),
            columns: self
                .columns
                .iter()
                .map(|(n, v)| (n.clone(), rows.iter().map(|&r| v[r].clone()).collect()))
                .collect(),
        })
    }

    /// The typed variable `name` (continuous when every value is a number, else a factor).
    pub fn variable(&self, name: &str) -> Result<Variable> {
        let (_, raw) = self.columns.iter().find(|(n, _)| n == name).ok_or_else(|| {
            Error::invalid_input(format!(
                "the model names `{name}`, which is not a variable (the variables: {}; give a table with --variables V.csv)",
                self.columns.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", ")
            ))
        })?;
        let empty: Vec<&str> = raw
            .iter()
            .zip(&self.ids)
            .filter(|(v, _)| v.is_empty())
            .map(|(_, id)| id.as_str())
            .collect();
        if !empty.is_empty() {
            return Err(Error::invalid_input(format!(
                "variable `{name}` has no value for {} subject(s): {} (fill them in or leave `{name}` out of the model)",
                empty.len(),
                preview(&empty)
            )));
        }
        let numbers: Option<Vec<f64>> = raw
            .iter()
            .map(|v| v.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect();
        if let Some(x) = numbers {
            return Ok(Variable::Continuous(x));
        }
        let mut levels: Vec<String> = raw.clone();
        levels.sort();
        levels.dedup();
        let codes = raw
            .iter()
            .map(|v| levels.binary_search(v).expect("level listed"))
            .collect();
        Ok(Variable::Factor { levels, codes })
    }
}

fn preview(items: &[&str]) -> String {
    let mut s = items.iter().take(8).copied().collect::<Vec<_>>().join(", ");
    if items.len() > 8 {
        s.push_str(&format!(", … ({} more)", items.len() - 8));
    }
    s
}

/// A term of the formula: the variables it multiplies (one for a main effect).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Term {
    /// Variable names, in formula order.
    pub factors: Vec<String>,
}

impl Term {
    /// `a:b` notation.
    pub fn name(&self) -> String {
        self.factors.join(":")
    }
}

/// Parse a model formula into its terms (without the intercept), in order, duplicates removed.
pub fn parse_formula(formula: &str) -> Result<Vec<Term>> {
    let bad = |why: &str| {
        Error::invalid_input(format!(
            "--model \"{formula}\": {why} (write terms joined by +, e.g. \"group + age\", \"group*age\", or \"1\")"
        ))
    };
    let mut terms: Vec<Term> = Vec::new();
    let push = |t: Term, terms: &mut Vec<Term>| {
        if !terms.contains(&t) {
            terms.push(t);
        }
    };
    if formula.trim().is_empty() {
        return Err(bad("the formula is empty"));
    }
    for part in formula.split('+') {
        let part = part.trim();
        if part.is_empty() {
            return Err(bad("an empty term"));
        }
        if part == "1" {
            continue;
        }
        let names = |s: &str| -> Result<Vec<String>> {
            s.split(':')
                .map(|v| {
                    let v = v.trim();
                    if v.is_empty()
                        || !v
                            .chars()
                            .all(|c| c.is_alphanumeric() || c == '_' || c == '.' || c == '-')
                    {
                        Err(bad(&format!("`{v}` is not a variable name")))
                    } else {
                        Ok(v.to_string())
                    }
                })
                .collect()
        };
        if part.contains('*') {
            let vars: Vec<Vec<String>> = part.split('*').map(names).collect::<Result<_>>()?;
            if vars.iter().any(|v| v.len() != 1) {
                return Err(bad("`*` joins plain variables"));
            }
            let vars: Vec<String> = vars.into_iter().map(|mut v| v.remove(0)).collect();
            // All non-empty subsets in order of size, then formula order.
            let k = vars.len();
            let mut subsets: Vec<Vec<usize>> = (1u32..(1 << k))
                .map(|m| (0..k).filter(|i| m & (1 << i) != 0).collect())
                .collect();
            subsets.sort_by_key(|s| (s.len(), s.clone()));
            for s in subsets {
                push(
                    Term {
                        factors: s.iter().map(|&i| vars[i].clone()).collect(),
                    },
                    &mut terms,
                );
            }
        } else {
            let f = names(part)?;
            let mut seen = f.clone();
            seen.sort();
            seen.dedup();
            if seen.len() != f.len() {
                return Err(bad(&format!("`{part}` repeats a variable")));
            }
            push(Term { factors: f }, &mut terms);
        }
    }
    Ok(terms)
}

/// The design matrix of a model.
#[derive(Debug, Clone)]
pub struct Design {
    /// The formula as given.
    pub formula: String,
    /// Column names.
    pub columns: Vec<String>,
    /// n × p, row-major: `x[i * p + j]`.
    pub x: Vec<f64>,
    /// Number of subjects.
    pub n: usize,
    /// The model's terms with the columns each spans (the intercept first, as term "1").
    pub terms: Vec<(String, Vec<usize>)>,
    /// Factor levels by variable (for reference-level names in contrasts).
    pub factor_levels: BTreeMap<String, Vec<String>>,
}

impl Design {
    /// Build the design of `formula` on `variables` (subjects in the table's order).
    pub fn new(formula: &str, variables: &Variables) -> Result<Self> {
        let terms = parse_formula(formula)?;
        let n = variables.ids.len();
        let mut typed: BTreeMap<String, Variable> = BTreeMap::new();
        for t in &terms {
            for f in &t.factors {
                if !typed.contains_key(f) {
                    typed.insert(f.clone(), variables.variable(f)?);
                }
            }
        }
        let mut factor_levels = BTreeMap::new();
        for (name, v) in &typed {
            if let Variable::Factor { levels, .. } = v {
                if levels.len() < 2 {
                    return Err(Error::invalid_input(format!(
                        "factor `{name}` has a single level (`{}`) among these subjects: it cannot enter the model",
                        levels[0]
                    )));
                }
                factor_levels.insert(name.clone(), levels.clone());
            }
        }
        let mut columns = vec!["(Intercept)".to_string()];
        let mut cols: Vec<Vec<f64>> = vec![vec![1.0; n]];
        let mut term_cols = vec![("1".to_string(), vec![0])];
        for t in &terms {
            // Each factor contributes its parts: (name suffix, values).
            let mut parts: Vec<(String, Vec<f64>)> = vec![(String::new(), vec![1.0; n])];
            for f in &t.factors {
                let pieces: Vec<(String, Vec<f64>)> = match &typed[f] {
                    Variable::Continuous(x) => vec![(f.clone(), x.clone())],
                    Variable::Factor { levels, codes } => levels
                        .iter()
                        .enumerate()
                        .skip(1)
                        .map(|(l, name)| {
                            (
                                format!("{f}[{name}]"),
                                codes.iter().map(|&c| f64::from(u8::from(c == l))).collect(),
                            )
                        })
                        .collect(),
                };
                let mut next = Vec::new();
                for (pn, pv) in &parts {
                    for (qn, qv) in &pieces {
                        let name = if pn.is_empty() {
                            qn.clone()
                        } else {
                            format!("{pn}:{qn}")
                        };
                        next.push((name, pv.iter().zip(qv).map(|(a, b)| a * b).collect()));
                    }
                }
                parts = next;
            }
            let mut idx = Vec::new();
            for (name, v) in parts {
                idx.push(columns.len());
                columns.push(name);
                cols.push(v);
            }
            term_cols.push((t.name(), idx));
        }
        let p = columns.len();
        if n <= p {
            return Err(Error::invalid_input(format!(
                "the model \"{formula}\" has {p} columns but only {n} subjects: a model needs more subjects than columns"
            )));
        }
        let mut x = vec![0.0; n * p];
        for (j, c) in cols.iter().enumerate() {
            for i in 0..n {
                x[i * p + j] = c[i];
            }
        }
        let design = Design {
            formula: formula.to_string(),
            columns,
            x,
            n,
            terms: term_cols,
            factor_levels,
        };
        design.check_rank()?;
        Ok(design)
    }

    /// Number of columns.
    pub fn p(&self) -> usize {
        self.columns.len()
    }

    /// Column `j`.
    pub fn column(&self, j: usize) -> Vec<f64> {
        (0..self.n).map(|i| self.x[i * self.p() + j]).collect()
    }

    fn check_rank(&self) -> Result<()> {
        let cols: Vec<Vec<f64>> = (0..self.p()).map(|j| self.column(j)).collect();
        let rank = crate::linalg::orthonormal_basis(&cols, &[]).len();
        if rank < self.p() {
            return Err(Error::invalid_input(format!(
                "the design of \"{}\" is rank deficient ({} of {} columns independent: {}): a variable is constant or a combination of others among these subjects",
                self.formula,
                rank,
                self.p(),
                self.columns.join(", ")
            )));
        }
        Ok(())
    }

    /// Parse a contrast specification (see the module docs).
    pub fn contrast(&self, spec: &str) -> Result<Contrast> {
        let (name, body) = match spec.split_once('=') {
            Some((n, b))
                if !n.trim().is_empty()
                    && n.trim()
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') =>
            {
                (n.trim().to_string(), b.trim())
            }
            _ => (safe_name(spec.trim()), spec.trim()),
        };
        let p = self.p();
        let bad = |why: String| {
            Error::invalid_input(format!(
                "--contrast \"{spec}\": {why}. The model's terms: {}; its columns: {}",
                self.terms
                    .iter()
                    .skip(1)
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                self.columns.join(", ")
            ))
        };
        if body.is_empty() {
            return Err(bad("the contrast is empty".into()));
        }
        let term_key = if body == "1" || body == "(Intercept)" {
            "1"
        } else {
            body
        };
        if let Some((_, idx)) = self.terms.iter().find(|(n, _)| n == term_key) {
            let rows = idx
                .iter()
                .map(|&j| {
                    let mut r = vec![0.0; p];
                    r[j] = 1.0;
                    r
                })
                .collect();
            return Ok(Contrast {
                name,
                spec: body.to_string(),
                rows,
            });
        }
        let mut rows = Vec::new();
        for part in body.split(';') {
            let row = self.combination(part.trim()).map_err(bad)?;
            if row.iter().all(|&c| c == 0.0) {
                return Err(bad(format!("`{}` is zero", part.trim())));
            }
            rows.push(row);
        }
        if crate::linalg::orthonormal_basis(&rows, &[]).len() < rows.len() {
            return Err(bad("its rows are linearly dependent".into()));
        }
        Ok(Contrast {
            name,
            spec: body.to_string(),
            rows,
        })
    }

    fn combination(&self, s: &str) -> std::result::Result<Vec<f64>, String> {
        let p = self.p();
        let mut row = vec![0.0; p];
        let mut rest = s.trim();
        if rest.is_empty() {
            return Err("an empty combination".into());
        }
        let mut first = true;
        while !rest.is_empty() {
            let mut sign = 1.0;
            if let Some(r) = rest.strip_prefix('+') {
                rest = r.trim_start();
            } else if let Some(r) = rest.strip_prefix('-') {
                sign = -1.0;
                rest = r.trim_start();
            } else if !first {
                return Err(format!("expected + or - before `{rest}`"));
            }
            first = false;
            // The next item runs to the next + or - outside brackets.
            let mut depth = 0;
            let mut end = rest.len();
            for (i, ch) in rest.char_indices() {
                match ch {
                    '[' => depth += 1,
                    ']' => depth -= 1,
                    '+' | '-' if depth == 0 && i > 0 => {
                        // A minus right after `e`/`E` in a number is an exponent.
                        let prev = rest[..i].trim_end();
                        let is_exp = (prev.ends_with('e') || prev.ends_with('E'))
                            && prev[..prev.len() - 1].parse::<f64>().is_ok();
                        if !is_exp {
                            end = i;
                            break;
                        }
                    }
                    _ => {}
                }
            }
            let item = rest[..end].trim();
            rest = rest[end..].trim_start();
            let (coef, col) = match item.split_once('*') {
                Some((c, n)) => (
                    c.trim()
                        .parse::<f64>()
                        .map_err(|_| format!("`{}` is not a number", c.trim()))?,
                    n.trim(),
                ),
                None => (1.0, item),
            };
            if col.is_empty() {
                return Err("a coefficient without a column".into());
            }
            match self.columns.iter().position(|c| c == col) {
                Some(j) => row[j] += sign * coef,
                None if self.is_reference_level(col) => {}
                None => return Err(format!("`{col}` is not a column of the design")),
            }
        }
        Ok(row)
    }

    /// Whether `col` names a factor's reference level, e.g. `group[control]`.
    fn is_reference_level(&self, col: &str) -> bool {
        col.split_once('[')
            .and_then(|(var, rest)| Some((var, rest.strip_suffix(']')?)))
            .and_then(|(var, level)| Some(self.factor_levels.get(var)?.first()? == level))
            .unwrap_or(false)
    }

    /// The default contrasts: every term but the intercept (the intercept alone for `1`).
    pub fn default_contrasts(&self) -> Vec<Contrast> {
        let terms: Vec<&String> = if self.terms.len() == 1 {
            vec![&self.terms[0].0]
        } else {
            self.terms.iter().skip(1).map(|(n, _)| n).collect()
        };
        terms
            .into_iter()
            .map(|t| self.contrast(t).expect("a model term is a valid contrast"))
            .collect()
    }
}

/// A contrast: q rows of p coefficients (a t-test for q = 1, an F-test for q > 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Contrast {
    /// Name (output folder): letters, digits, `-`, `_`.
    pub name: String,
    /// The specification as given.
    pub spec: String,
    /// The rows.
    pub rows: Vec<Vec<f64>>,
}

impl Contrast {
    /// Number of rows (the numerator degrees of freedom).
    pub fn rank(&self) -> usize {
        self.rows.len()
    }
}

/// `s` as a file or array name: letters, digits, `-` and `_`, every other run of characters one
/// `_`, none at either end (`contrast` when nothing is left).
pub fn safe_name(s: &str) -> String {
    let out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let mut collapsed = String::with_capacity(out.len());
    for c in out.chars() {
        if !(c == '_' && collapsed.ends_with('_')) {
            collapsed.push(c);
        }
    }
    let out = collapsed.trim_matches('_').to_string();
    if out.is_empty() {
        "contrast".into()
    } else {
        out
    }
}
