//! Numeric CSV tables named in a spec: a header, then rows of finite
//! numbers whose first column, time, increases (measured wrenches, timed
//! target poses). Reading them needs the cargo feature `csv-files` (on by
//! default); a build without it refuses such a spec with a located error.

use crate::load::{LoadedSpec, SpecError};

/// The rows of the CSV file `path` (relative to the spec's folder), which
/// must have exactly the header `header`; `what` names the table in errors.
pub fn read_table(
    loaded: &LoadedSpec,
    path: &str,
    what: &str,
    header: &[&str],
) -> Result<Vec<Vec<f64>>, SpecError> {
    let file = loaded.resolve(path);
    let here = format!("\"{path}\"");
    let bad = |m: String| {
        loaded.error(
            &here,
            format!("{what} file `{}`: {m}", file.display()),
            None,
        )
    };
    read(&file, header).map_err(bad)
}

#[cfg(feature = "csv-files")]
fn read(file: &std::path::Path, expected: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    let text = std::fs::read(file).map_err(|e| e.to_string())?;
    // The line a record starts on: the reader's position is where it began
    // reading, before the blank lines it skipped.
    let line_at = |p: &csv::Position| {
        let start = usize::try_from(p.byte())
            .unwrap_or(usize::MAX)
            .min(text.len());
        let skipped = text[start..]
            .iter()
            .take_while(|b| matches!(b, b'\n' | b'\r'))
            .count();
        text[..start + skipped]
            .iter()
            .filter(|b| **b == b'\n')
            .count()
            + 1
    };
    let mut reader = csv::Reader::from_reader(text.as_slice());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| e.to_string())?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    if header != expected {
        return Err(format!(
            "the header must be `{}`, got `{}`",
            expected.join(","),
            header.join(",")
        ));
    }
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| match (e.kind(), e.position()) {
            (
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                },
                Some(p),
            ) => format!(
                "line {}: {len} entries where the header has {expected_len}",
                line_at(p)
            ),
            (csv::ErrorKind::Utf8 { .. }, Some(p)) => {
                format!("line {}: the text is not UTF-8", line_at(p))
            }
            (_, Some(p)) => format!("line {}: {e}", line_at(p)),
            (_, None) => e.to_string(),
        })?;
        let line = record.position().map_or(0, line_at);
        let values: Vec<f64> = record
            .iter()
            .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| format!("line {line}: every entry must be a finite number"))?;
        if let (Some(t), Some(previous)) = (values.first(), rows.last().and_then(|r| r.first())) {
            if t <= previous {
                return Err(format!("line {line}: times must increase"));
            }
        }
        rows.push(values);
    }
    if rows.is_empty() {
        return Err("no samples".into());
    }
    Ok(rows)
}

#[cfg(not(feature = "csv-files"))]
fn read(_file: &std::path::Path, _expected: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    Err(
        "this build reads no CSV files: enable the cargo feature `csv-files` of qpstack-specs"
            .into(),
    )
}

#[cfg(all(test, feature = "csv-files"))]
mod tests {
    use super::read;

    #[test]
    fn errors_name_the_file_s_line_blank_lines_counted() {
        let path = std::env::temp_dir().join(format!("qpstack-table-{}.csv", std::process::id()));
        for (text, line) in [
            // The bad row is on line 5: blank lines 2 and 4 count.
            ("t,x\n\n0,1\n\n1,nan\n", 5),
            ("t,x\n0,1\n\n\n0,2\n", 5),
            ("t,x\n0,1\n\n1,2,3\n", 4),
        ] {
            std::fs::write(&path, text).unwrap();
            let err = read(&path, &["t", "x"]).unwrap_err();
            assert!(err.starts_with(&format!("line {line}:")), "{text:?}: {err}");
            assert!(!err.contains("record"), "{err}");
        }
        std::fs::write(&path, "t,x\n\n0,1\n\n1,2\n").unwrap();
        assert_eq!(read(&path, &["t", "x"]).unwrap(), [[0.0, 1.0], [1.0, 2.0]]);
        let _ = std::fs::remove_file(&path);
    }
}
