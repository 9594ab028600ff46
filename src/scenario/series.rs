//! A torque time series from CSV: a header row naming the columns (units
//! in the names), strictly increasing times, linear interpolation between
//! rows, the end values held outside them.

use std::path::{Path, PathBuf};

/// What can be wrong with a series file (wrapped with the entry by the caller).
#[derive(Debug, thiserror::Error)]
pub enum SeriesError {
    #[error("cannot read torque series {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("torque series {}: line {line}: {message}", path.display())]
    Line { path: PathBuf, line: u64, message: String },
    #[error("torque series {}: no column `{column}` (columns: {columns})", path.display())]
    NoColumn {
        path: PathBuf,
        column: String,
        columns: String,
    },
    #[error("torque series {}: no data rows", path.display())]
    Empty { path: PathBuf },
}

/// Samples `(t_s, torque_n_m)`, times relative to the entry's start.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub t_secs: Vec<f64>,
    pub torque_n_m: Vec<f64>,
}

impl Series {
    /// Reads `path`; `text` gets the file's bytes (recorded with the run).
    pub fn read(path: &Path, time_column: &str, torque_column: &str) -> Result<(Self, Vec<u8>), SeriesError> {
        let bytes = std::fs::read(path).map_err(|source| SeriesError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let series = Self::parse(&bytes, path, time_column, torque_column)?;
        Ok((series, bytes))
    }

    fn parse(bytes: &[u8], path: &Path, time_column: &str, torque_column: &str) -> Result<Self, SeriesError> {
        let line_err = |line: u64, message: String| SeriesError::Line {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut r = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(bytes);
        let headers = r.headers().map_err(|e| line_err(1, e.to_string()))?.clone();
        let col = |name: &str| {
            headers
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| SeriesError::NoColumn {
                    path: path.to_path_buf(),
                    column: name.into(),
                    columns: headers.iter().collect::<Vec<_>>().join(", "),
                })
        };
        let (ti, qi) = (col(time_column)?, col(torque_column)?);
        let mut s = Series {
            t_secs: Vec::new(),
            torque_n_m: Vec::new(),
        };
        for rec in r.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                line_err(line, e.to_string())
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            let num = |i: usize, name: &str| -> Result<f64, SeriesError> {
                let v = rec.get(i).unwrap_or_default();
                let x: f64 = v
                    .parse()
                    .map_err(|_| line_err(line, format!("{name} = `{v}` is not a number")))?;
                if !x.is_finite() {
                    return Err(line_err(line, format!("{name} = {v}: must be a finite number")));
                }
                Ok(x)
            };
            let (t, q) = (num(ti, time_column)?, num(qi, torque_column)?);
            if t < 0.0 {
                return Err(line_err(line, format!("{time_column} = {t}: must be >= 0")));
            }
            if let Some(&prev) = s.t_secs.last() {
                if t <= prev {
                    return Err(line_err(
                        line,
                        format!("{time_column} = {t} is not after the previous row's {prev} (times must increase)"),
                    ));
                }
            }
            s.t_secs.push(t);
            s.torque_n_m.push(q);
        }
        if s.t_secs.is_empty() {
            return Err(SeriesError::Empty {
                path: path.to_path_buf(),
            });
        }
        Ok(s)
    }

    /// The last sample time (s, relative).
    pub fn end_secs(&self) -> f64 {
        *self.t_secs.last().expect("a series has a row")
    }

    /// Torque at relative time `t`, starting the search at `*cursor` (times
    /// only increase within a run, so lookups are amortised O(1)).
    pub fn at(&self, t: f64, cursor: &mut usize) -> f64 {
        let (ts, qs) = (&self.t_secs, &self.torque_n_m);
        if *cursor >= ts.len() || ts[*cursor] > t {
            *cursor = 0;
        }
        while *cursor + 1 < ts.len() && ts[*cursor + 1] <= t {
            *cursor += 1;
        }
        let i = *cursor;
        if t <= ts[0] {
            return qs[0];
        }
        if i + 1 >= ts.len() {
            return qs[i];
        }
        let w = (t - ts[i]) / (ts[i + 1] - ts[i]);
        qs[i] + w * (qs[i + 1] - qs[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Series, SeriesError> {
        Series::parse(text.as_bytes(), Path::new("s.csv"), "t_s", "torque_n_m")
    }

    #[test]
    fn interpolates_linearly_and_holds_the_ends() {
        let s = parse("# gust\nt_s, torque_n_m\n0.5, 100\n1.5, 300\n2.0, 0\n").unwrap();
        let mut c = 0;
        assert_eq!(s.at(0.0, &mut c), 100.0);
        assert_eq!(s.at(1.0, &mut c), 200.0);
        assert_eq!(s.at(1.75, &mut c), 150.0);
        assert_eq!(s.at(9.0, &mut c), 0.0);
        // Backwards (after a reset) restarts the search.
        assert_eq!(s.at(0.5, &mut c), 100.0);
    }

    #[test]
    fn errors_name_the_line_and_the_constraint() {
        let e = parse("t_s,torque_n_m\n0,1\n0.2,x\n").unwrap_err().to_string();
        assert_eq!(e, "torque series s.csv: line 3: torque_n_m = `x` is not a number");
        let e = parse("t_s,torque_n_m\n0,1\n0,2\n").unwrap_err().to_string();
        assert!(e.contains("line 3: t_s = 0 is not after the previous row's 0"), "{e}");
        let e = parse("time,torque_n_m\n0,1\n").unwrap_err().to_string();
        assert!(e.contains("no column `t_s` (columns: time, torque_n_m)"), "{e}");
        let e = parse("t_s,torque_n_m\n").unwrap_err().to_string();
        assert!(e.contains("no data rows"), "{e}");
    }
}
