//! `PROBLEM.json` of `qpstack solve-qp`: `{"P", "q", "A", "l", "u"}` with
//! `null` for an infinite bound, read into a validated [`QpProblem`].

use nalgebra::{DMatrix, DVector};
use qpstack_core::{QpError, QpProblem};
use serde::{Deserialize, Serialize};
use thiserror::Error;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProblemFile {
    #[serde(rename = "P")]
    p: Vec<Vec<f64>>,
    q: Vec<f64>,
    #[serde(rename = "A", default)]
    a: Vec<Vec<f64>>,
    #[serde(default)]
    l: Vec<Option<f64>>,
    #[serde(default)]
    u: Vec<Option<f64>>,
}

/// Why a problem file was rejected.
#[derive(Debug, Error)]
pub enum ProblemFileError {
    /// Not JSON of the expected shape.
    #[error("{origin}:{line}:{column}: {message}")]
    Json {
        /// File name.
        origin: String,
        /// Line (1-based).
        line: usize,
        /// Column (1-based).
        column: usize,
        /// What serde expected.
        message: String,
    },
    /// A matrix row of the wrong length.
    #[error("{origin}: {matrix} row {row} has {found} entries, expected {expected}")]
    Ragged {
        /// File name.
        origin: String,
        /// `P` or `A`.
        matrix: &'static str,
        /// The row.
        row: usize,
        /// Its length.
        found: usize,
        /// The length of `q`.
        expected: usize,
    },
    /// The numbers do not make a convex QP.
    #[error("{origin}: {source}")]
    Invalid {
        /// File name.
        origin: String,
        /// What is wrong.
        source: QpError,
    },
}

/// Parses the JSON text of a problem file; `origin` names it in errors.
pub fn parse_problem(text: &str, origin: &str) -> Result<QpProblem, ProblemFileError> {
    let file: ProblemFile = serde_json::from_str(text).map_err(|e| ProblemFileError::Json {
        origin: origin.to_string(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let n = file.q.len();
    let matrix =
        |rows: &[Vec<f64>], name: &'static str| -> Result<DMatrix<f64>, ProblemFileError> {
            if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != n) {
                return Err(ProblemFileError::Ragged {
                    origin: origin.to_string(),
                    matrix: name,
                    row,
                    found: r.len(),
                    expected: n,
                });
            }
            Ok(DMatrix::from_fn(rows.len(), n, |r, c| rows[r][c]))
        };
    let p = matrix(&file.p, "P")?;
    let a = matrix(&file.a, "A")?;
    let bound = |v: &[Option<f64>], infinity: f64| {
        DVector::from_iterator(v.len(), v.iter().map(|b| b.unwrap_or(infinity)))
    };
    QpProblem::new(
        p,
        DVector::from_vec(file.q),
        a,
        bound(&file.l, f64::NEG_INFINITY),
        bound(&file.u, f64::INFINITY),
    )
    .map_err(|source| ProblemFileError::Invalid {
        origin: origin.to_string(),
        source,
    })
}

/// A problem as `PROBLEM.json` text (infinite bounds as `null`), so a stage's
/// QP can be dumped and replayed with `qpstack solve-qp`.
pub fn problem_to_json(qp: &QpProblem) -> String {
    let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|r| m.row(r).iter().copied().collect())
            .collect()
    };
    let bound = |v: &DVector<f64>| -> Vec<Option<f64>> {
        v.iter().map(|x| x.is_finite().then_some(*x)).collect()
    };
    let file = ProblemFile {
        p: rows(qp.p()),
        q: qp.q().iter().copied().collect(),
        a: rows(qp.a()),
        l: bound(qp.l()),
        u: bound(qp.u()),
    };
    // Plain numbers and vectors always serialise.
    serde_json::to_string(&file).unwrap_or_default()
}
