//! The CSV reader of `lumpkit fit`: a header row whose cells carry their unit in brackets
//! (`t [s]`, `T_case [degF]`, `Q_cd [gpm]`, `q [BTU/hr]`, `p [psig]`), converted once to SI.
//! A name without brackets that ends in lumpkit's SI suffixes (`time_s`, `lp.pressure_pa`,
//! `tank.temperature_k`, `_w`, `_kg_per_s`, ...: the header `simulate` writes) is read in that
//! SI unit, so one run's results.csv can drive another.
//!
//! Cells are separated by commas (no quoting of commas inside a cell; surrounding quotes are
//! stripped), CRLF line ends and a UTF-8 byte-order mark are accepted. Blank lines and lines
//! starting with `#` are skipped anywhere (the `#` lines are kept as
//! [`Table::comments`]); the first other line is the header. Columns are asked for by their
//! header name without the bracketed unit, each with the dimensions it may have, so a
//! temperature unit on a flow column is an error that names the column. Only the requested
//! columns are parsed. Every error carries the file, and where it has one, the line (1-based,
//! counting every line of the file) and the column (1-based).
//!
//! ```no_run
//! use lumpkit::fit::csv::{read, Request};
//! use lumpkit::units::Dimension;
//! let t = read("fits/data/case_drain.csv".as_ref(), &[
//!     Request::time("t"),
//!     Request::new("T_in", "temperature", &[Dimension::TEMPERATURE]),
//! ]).unwrap();
//! let kelvin: &[f64] = &t.column("T_in").unwrap().values;
//! ```

use crate::units::{parse_unit, Dimension, Unit, UnitError};
use std::path::{Path, PathBuf};

/// A column the caller needs.
#[derive(Debug, Clone)]
pub struct Request {
    /// Header name without the bracketed unit.
    pub name: String,
    /// What the column is, for messages ("case-drain flow").
    pub what: String,
    /// Dimensions the unit may have (several: a heat column may be a rate or an energy).
    pub dimensions: Vec<Dimension>,
    /// Values must increase strictly from row to row (a time column).
    pub increasing: bool,
}

impl Request {
    /// A column of one of `dimensions`.
    pub fn new(name: &str, what: &str, dimensions: &[Dimension]) -> Self {
        Self {
            name: name.to_string(),
            what: what.to_string(),
            dimensions: dimensions.to_vec(),
            increasing: false,
        }
    }
    /// A time column (s, min, h; strictly increasing).
    pub fn time(name: &str) -> Self {
        Self {
            increasing: true,
            ..Self::new(name, "time", &[Dimension::TIME])
        }
    }
}

/// One column in SI.
#[derive(Debug, Clone)]
pub struct Column {
    /// Header name.
    pub name: String,
    /// The unit as written in the header (empty when none).
    pub unit_text: String,
    /// The parsed unit.
    pub unit: Unit,
    /// 1-based column index in the file.
    pub index: usize,
    /// Values in SI.
    pub values: Vec<f64>,
}

impl Column {
    /// True when the header unit is affine (degC, degF, psig, barg), i.e. the values were
    /// converted with an offset.
    pub fn is_affine(&self) -> bool {
        self.unit.offset != 0.0
    }
}

/// The requested columns of a CSV file, in SI.
#[derive(Debug, Clone)]
pub struct Table {
    /// File read.
    pub file: PathBuf,
    /// 1-based line of the header.
    pub header_line: usize,
    /// 1-based file line of each data row.
    pub lines: Vec<usize>,
    /// Requested columns, in request order.
    pub columns: Vec<Column>,
    /// `#` comment lines (without the `#`), e.g. the "synthetic: truth ..." label.
    pub comments: Vec<String>,
}

impl Table {
    /// The column of that header name.
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|c| c.name == name)
    }
    /// Number of data rows.
    pub fn rows(&self) -> usize {
        self.lines.len()
    }
}

/// Errors reading a CSV file; each names the file and, where it applies, the line and column.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// Cannot read the file.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// file
        file: PathBuf,
        /// cause
        source: std::io::Error,
    },
    /// No header row.
    #[error("{file}: no header row (only blank lines and # comments)")]
    NoHeader {
        /// file
        file: PathBuf,
    },
    /// A header cell is empty or malformed.
    #[error("{file}: line {line}, column {column}: header cell '{cell}' is not 'name [unit]'")]
    BadHeader {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// cell text
        cell: String,
    },
    /// A requested column is not in the header.
    #[error("{file}: line {line}: no column '{name}' ({what}) in the header; the columns are: {available}")]
    MissingColumn {
        /// file
        file: PathBuf,
        /// header line
        line: usize,
        /// requested name
        name: String,
        /// role
        what: String,
        /// header names
        available: String,
    },
    /// Two header cells have the same name.
    #[error(
        "{file}: line {line}: column '{name}' appears twice in the header (columns {first} and {second})"
    )]
    DuplicateColumn {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// name
        name: String,
        /// first column
        first: usize,
        /// second column
        second: usize,
    },
    /// The column has no unit but needs one.
    #[error("{file}: line {line}, column {column}: column '{name}' ({what}) has no unit; write it in brackets, e.g. '{name} [{example}]'")]
    NoUnit {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// name
        name: String,
        /// role
        what: String,
        /// example unit
        example: String,
    },
    /// The unit cannot be parsed.
    #[error("{file}: line {line}, column {column}: column '{name}': {source}")]
    BadUnit {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// name
        name: String,
        /// cause
        source: UnitError,
    },
    /// The unit has a dimension the column cannot have.
    #[error("{file}: line {line}, column {column}: column '{name}' is used as {what} but its unit '{unit}' is a {found_name} ({found}); expected {expected}")]
    InconsistentUnit {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// name
        name: String,
        /// role
        what: String,
        /// unit text
        unit: String,
        /// dimension found
        found: Dimension,
        /// its name
        found_name: String,
        /// expected dimensions
        expected: String,
    },
    /// A row has fewer cells than the header needs.
    #[error("{file}: line {line}: {found} cells, but column '{name}' is column {column}")]
    ShortRow {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// cells found
        found: usize,
        /// column needed
        column: usize,
        /// its name
        name: String,
    },
    /// A cell is not a number.
    #[error("{file}: line {line}, column {column} ('{name}'): '{value}' is not a number")]
    NonNumeric {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// name
        name: String,
        /// cell
        value: String,
    },
    /// A cell is NaN or infinite.
    #[error("{file}: line {line}, column {column} ('{name}'): '{value}' is not a finite number (NaN and inf are not data)")]
    NotFinite {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// name
        name: String,
        /// cell
        value: String,
    },
    /// Time does not increase.
    #[error("{file}: line {line}, column {column} ('{name}'): time does not increase ({value} after {previous}, in the file's unit)")]
    NonIncreasing {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// name
        name: String,
        /// previous value
        previous: f64,
        /// this value
        value: f64,
    },
    /// No data rows.
    #[error("{file}: a header but no data rows")]
    NoRows {
        /// file
        file: PathBuf,
    },
}

/// A name for a dimension in messages.
pub fn dimension_name(d: Dimension) -> &'static str {
    match d {
        x if x == Dimension::NONE => "dimensionless number",
        x if x == Dimension::TIME => "time",
        x if x == Dimension::TEMPERATURE => "temperature",
        x if x == Dimension::PRESSURE => "pressure",
        x if x == Dimension::VOLUME_FLOW => "volume flow",
        x if x == Dimension::MASS_FLOW => "mass flow",
        x if x == Dimension::POWER => "power (heat rate)",
        x if x == Dimension::ENERGY => "energy",
        x if x == Dimension::MASS => "mass",
        x if x == Dimension::VOLUME => "volume",
        x if x == Dimension::LENGTH => "length",
        _ => "quantity",
    }
}

fn example_unit(d: Dimension) -> &'static str {
    match d {
        x if x == Dimension::TIME => "s",
        x if x == Dimension::TEMPERATURE => "degF",
        x if x == Dimension::PRESSURE => "psig",
        x if x == Dimension::VOLUME_FLOW => "gpm",
        x if x == Dimension::POWER => "W",
        x if x == Dimension::ENERGY => "kJ",
        x if x == Dimension::MASS => "lb",
        _ => "unit",
    }
}

/// The SI unit a column name without brackets names in lumpkit's suffix convention (the
/// header of `simulate`'s results.csv: `time_s`, `lp.pressure_pa`, `tank.temperature_k`), if
/// the suffix is one and its dimension is one the caller accepts.
fn si_suffix_unit(name: &str, dimensions: &[Dimension]) -> Option<&'static str> {
    const SUFFIXES: [(&str, &str, Dimension); 11] = [
        ("_kg_per_s", "kg/s", Dimension::MASS_FLOW),
        ("_m3_per_s", "m3/s", Dimension::VOLUME_FLOW),
        ("_rad_per_s", "rad/s", Dimension::FREQUENCY),
        ("_pa", "Pa", Dimension::PRESSURE),
        ("_k", "K", Dimension::TEMPERATURE),
        ("_w", "W", Dimension::POWER),
        ("_j", "J", Dimension::ENERGY),
        ("_m3", "m3", Dimension::VOLUME),
        ("_kg", "kg", Dimension::MASS),
        ("_m", "m", Dimension::LENGTH),
        ("_s", "s", Dimension::TIME),
    ];
    let last = name.rsplit('.').next().unwrap_or(name);
    // the longest suffix that matches names the unit (`_kg_per_s` is not seconds)
    SUFFIXES
        .iter()
        .find(|(suffix, _, _)| last.ends_with(suffix) && last.len() > suffix.len())
        .filter(|(_, _, d)| dimensions.contains(d))
        .map(|(_, unit, _)| *unit)
}

fn split_header(cell: &str) -> Option<(String, String)> {
    let c = cell.trim().trim_matches('"').trim();
    if c.is_empty() {
        return None;
    }
    match c.find('[') {
        Some(open) => {
            let rest = &c[open + 1..];
            let close = rest.rfind(']')?;
            if !rest[close + 1..].trim().is_empty() {
                return None;
            }
            let name = c[..open].trim();
            if name.is_empty() {
                return None;
            }
            Some((name.to_string(), rest[..close].trim().to_string()))
        }
        None => {
            if c.contains(']') {
                return None;
            }
            Some((c.to_string(), String::new()))
        }
    }
}

/// Read the requested columns of a CSV file.
pub fn read(path: &Path, requests: &[Request]) -> Result<Table, CsvError> {
    let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse(&text, path, requests)
}

/// Parse CSV text (`file` is used in messages).
pub fn parse(text: &str, file: &Path, requests: &[Request]) -> Result<Table, CsvError> {
    let f = || file.to_path_buf();
    // A byte-order mark (spreadsheet exports) is not part of the first header name.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut comments = Vec::new();
    let mut lines = text.lines().enumerate();
    // Header: the first line that is not blank or a comment.
    let (header_line, header) = loop {
        let Some((i, l)) = lines.next() else {
            return Err(CsvError::NoHeader { file: f() });
        };
        let t = l.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(c) = t.strip_prefix('#') {
            comments.push(c.trim().to_string());
            continue;
        }
        break (i + 1, l);
    };
    let mut names: Vec<(String, String)> = Vec::new();
    for (j, cell) in header.split(',').enumerate() {
        let Some(nu) = split_header(cell) else {
            return Err(CsvError::BadHeader {
                file: f(),
                line: header_line,
                column: j + 1,
                cell: cell.trim().to_string(),
            });
        };
        if let Some(first) = names.iter().position(|(n, _)| *n == nu.0) {
            return Err(CsvError::DuplicateColumn {
                file: f(),
                line: header_line,
                name: nu.0,
                first: first + 1,
                second: j + 1,
            });
        }
        names.push(nu);
    }
    let available = names
        .iter()
        .map(|(n, u)| {
            if u.is_empty() {
                n.clone()
            } else {
                format!("{n} [{u}]")
            }
        })
        .collect::<Vec<_>>()
        .join(", ");
    let mut columns = Vec::with_capacity(requests.len());
    for r in requests {
        let Some(j) = names.iter().position(|(n, _)| *n == r.name) else {
            return Err(CsvError::MissingColumn {
                file: f(),
                line: header_line,
                name: r.name.clone(),
                what: r.what.clone(),
                available,
            });
        };
        let mut unit_text = names[j].1.clone();
        if unit_text.is_empty() {
            // lumpkit's own outputs name their SI unit in a suffix (`time_s`, `lp.pressure_pa`)
            if let Some(u) = si_suffix_unit(&r.name, &r.dimensions) {
                unit_text = u.to_string();
            }
        }
        if unit_text.is_empty() && !r.dimensions.contains(&Dimension::NONE) {
            return Err(CsvError::NoUnit {
                file: f(),
                line: header_line,
                column: j + 1,
                name: r.name.clone(),
                what: r.what.clone(),
                example: example_unit(r.dimensions.first().copied().unwrap_or(Dimension::NONE)).into(),
            });
        }
        let unit = parse_unit(&unit_text).map_err(|source| CsvError::BadUnit {
            file: f(),
            line: header_line,
            column: j + 1,
            name: r.name.clone(),
            source,
        })?;
        if !r.dimensions.contains(&unit.dimension) {
            return Err(CsvError::InconsistentUnit {
                file: f(),
                line: header_line,
                column: j + 1,
                name: r.name.clone(),
                what: r.what.clone(),
                unit: unit_text,
                found: unit.dimension,
                found_name: dimension_name(unit.dimension).into(),
                expected: r
                    .dimensions
                    .iter()
                    .map(|d| format!("a {} ({})", dimension_name(*d), d.si_name()))
                    .collect::<Vec<_>>()
                    .join(" or "),
            });
        }
        columns.push(Column {
            name: r.name.clone(),
            unit_text,
            unit,
            index: j + 1,
            values: Vec::new(),
        });
    }
    let max_index = columns.iter().map(|c| c.index).max().unwrap_or(0);
    let mut row_lines = Vec::new();
    let mut cells: Vec<&str> = Vec::with_capacity(names.len());
    let mut previous_raw: Vec<f64> = vec![f64::NEG_INFINITY; columns.len()];
    for (i, l) in lines {
        let t = l.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(c) = t.strip_prefix('#') {
            comments.push(c.trim().to_string());
            continue;
        }
        let line = i + 1;
        cells.clear();
        cells.extend(l.split(','));
        if cells.len() < max_index {
            let c = columns
                .iter()
                .find(|c| c.index > cells.len())
                .map(|c| (c.index, c.name.clone()))
                .unwrap_or_default();
            return Err(CsvError::ShortRow {
                file: f(),
                line,
                found: cells.len(),
                column: c.0,
                name: c.1,
            });
        }
        for (k, (col, r)) in columns.iter_mut().zip(requests).enumerate() {
            let cell = cells[col.index - 1].trim().trim_matches('"').trim();
            let v: f64 = cell.parse().map_err(|_| CsvError::NonNumeric {
                file: file.to_path_buf(),
                line,
                column: col.index,
                name: col.name.clone(),
                value: cell.to_string(),
            })?;
            if !v.is_finite() {
                return Err(CsvError::NotFinite {
                    file: file.to_path_buf(),
                    line,
                    column: col.index,
                    name: col.name.clone(),
                    value: cell.to_string(),
                });
            }
            if r.increasing {
                if !(v > previous_raw[k]) {
                    return Err(CsvError::NonIncreasing {
                        file: file.to_path_buf(),
                        line,
                        column: col.index,
                        name: col.name.clone(),
                        previous: previous_raw[k],
                        value: v,
                    });
                }
                previous_raw[k] = v;
            }
            col.values.push(col.unit.to_si(v));
        }
        row_lines.push(line);
    }
    if row_lines.is_empty() {
        return Err(CsvError::NoRows { file: f() });
    }
    Ok(Table {
        file: f(),
        header_line,
        lines: row_lines,
        columns,
        comments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// lumpkit's own results.csv header (`time_s`, `lp.pressure_pa`): SI by the name's suffix;
    /// a suffix of another dimension than asked for is still an error (no unit), and the longest
    /// suffix decides (`_kg_per_s` is not seconds).
    #[test]
    fn suffix_units_of_lumpkit_outputs_are_si() {
        let text =
            "time_s,lp.pressure_pa,lp.temperature_k,q.mass_flow_kg_per_s\n0,3.1e6,300,0.5\n2,3.2e6,301,0.6\n";
        let t = parse(
            text,
            Path::new("results.csv"),
            &[
                Request::time("time_s"),
                Request::new("lp.pressure_pa", "pressure", &[Dimension::PRESSURE]),
                Request::new("lp.temperature_k", "temperature", &[Dimension::TEMPERATURE]),
                Request::new("q.mass_flow_kg_per_s", "flow", &[Dimension::MASS_FLOW]),
            ],
        )
        .unwrap();
        assert_eq!(t.column("time_s").unwrap().values, vec![0.0, 2.0]);
        assert_eq!(t.column("lp.pressure_pa").unwrap().values, vec![3.1e6, 3.2e6]);
        assert_eq!(t.column("lp.temperature_k").unwrap().values, vec![300.0, 301.0]);
        assert_eq!(t.column("q.mass_flow_kg_per_s").unwrap().values, vec![0.5, 0.6]);
        let e = parse(
            text,
            Path::new("results.csv"),
            &[Request::time("q.mass_flow_kg_per_s")],
        )
        .unwrap_err();
        assert!(e.to_string().contains("has no unit"), "{e}");
        let e = parse(
            text,
            Path::new("results.csv"),
            &[Request::new(
                "lp.pressure_pa",
                "temperature",
                &[Dimension::TEMPERATURE],
            )],
        )
        .unwrap_err();
        assert!(e.to_string().contains("has no unit"), "{e}");
    }

    #[test]
    fn header_units_convert_to_si() {
        let text = "# synthetic\n\nt [s], T [degF], Q [gpm], q [BTU/hr], p [psig]\n0, 60, 1, 3412.14, 0\n\n# mid\n1, 250, 2, 0, 14.7\n";
        let t = parse(
            text,
            Path::new("x.csv"),
            &[
                Request::time("t"),
                Request::new("T", "temperature", &[Dimension::TEMPERATURE]),
                Request::new("Q", "flow", &[Dimension::VOLUME_FLOW]),
                Request::new("q", "heat", &[Dimension::POWER, Dimension::ENERGY]),
                Request::new("p", "pressure", &[Dimension::PRESSURE]),
            ],
        )
        .unwrap();
        assert_eq!(t.lines, vec![4, 7]);
        assert_eq!(t.comments, vec!["synthetic", "mid"]);
        let temp = &t.column("T").unwrap().values;
        assert!((temp[0] - 288.705_555_6).abs() < 1e-6 && (temp[1] - 394.261_111).abs() < 1e-5);
        assert!((t.column("Q").unwrap().values[1] - 2.0 * 6.309_02e-5).abs() < 1e-9);
        assert!((t.column("q").unwrap().values[0] - 1000.0).abs() < 0.01);
        assert!((t.column("p").unwrap().values[1] - (101_325.0 + 14.7 * 6894.757)).abs() < 0.01);
        // Byte-order mark and CRLF, as spreadsheets write them.
        let t = parse(
            "\u{feff}t [min],\"x [K]\"\r\n1,\"300\"\r\n",
            Path::new("b.csv"),
            &[Request::time("t")],
        )
        .unwrap();
        assert_eq!(t.column("t").unwrap().values, vec![60.0]);
    }
}
