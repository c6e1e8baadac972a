//! Broken CSV input to `lumpkit fit`: every case of issue 4 ("missing columns, non-numeric
//! cells, NaN/inf, non-increasing time, unknown or inconsistent units, too few points", plus
//! degC fed as K) gives a typed error from the library and, from the binary, a non-zero exit
//! with a message naming the file, the line and the column.

use lumpkit::fit::case_drain::{fit_file, CaseDrainConfig};
use lumpkit::fit::csv::CsvError;
use lumpkit::fit::FitError;
use std::path::{Path, PathBuf};
use std::process::Command;

const GOOD: &str = "# synthetic test file\n\nt [s],T [degF],Q [gpm]\n0,60,0.25\n1,100,0.35\n\n# a comment between rows\n2,150,0.52\n3,200,0.75\n4,250,1.0\n";

fn file(name: &str, text: &str) -> PathBuf {
    let p = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn cfg(p: &Path) -> CaseDrainConfig {
    let mut c = CaseDrainConfig::new(p.to_path_buf(), "T", "Q");
    c.time = Some("t".into());
    c
}

fn cli(p: &Path) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .args(["fit", "case-drain"])
        .arg(p)
        .args(["--temperature", "T", "--flow", "Q", "--time", "t"])
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn blank_lines_and_comments_are_tolerated() {
    let p = file("good.csv", GOOD);
    let f = fit_file(&cfg(&p)).unwrap();
    assert_eq!(f.quality.points, 5);
    assert_eq!(
        f.data_comments,
        vec!["synthetic test file", "a comment between rows"]
    );
    assert_eq!(cli(&p).0, 0);
}

/// (file name, contents, expected library error, substrings of the message: file, line, column, cause)
type Case = (&'static str, String, fn(&FitError) -> bool, Vec<&'static str>);

fn cases() -> Vec<Case> {
    vec![
        (
            "missing_column.csv",
            "t [s],T [degF],Qcd [gpm]\n0,60,0.25\n1,100,0.35\n2,150,0.5\n".into(),
            |e| matches!(e, FitError::Csv(CsvError::MissingColumn { .. })),
            vec!["missing_column.csv", "line 1", "no column 'Q'", "Qcd [gpm]"],
        ),
        (
            "non_numeric.csv",
            GOOD.replace("2,150,0.52", "2,150,abc"),
            |e| {
                matches!(
                    e,
                    FitError::Csv(CsvError::NonNumeric {
                        line: 8,
                        column: 3,
                        ..
                    })
                )
            },
            vec!["non_numeric.csv", "line 8", "column 3", "'abc' is not a number"],
        ),
        (
            "nan.csv",
            GOOD.replace("1,100,0.35", "1,NaN,0.35"),
            |e| {
                matches!(
                    e,
                    FitError::Csv(CsvError::NotFinite {
                        line: 5,
                        column: 2,
                        ..
                    })
                )
            },
            vec!["nan.csv", "line 5", "column 2", "not a finite number"],
        ),
        (
            "inf.csv",
            GOOD.replace("3,200,0.75", "3,200,inf"),
            |e| {
                matches!(
                    e,
                    FitError::Csv(CsvError::NotFinite {
                        line: 9,
                        column: 3,
                        ..
                    })
                )
            },
            vec!["inf.csv", "line 9", "column 3", "'inf'"],
        ),
        (
            "non_increasing_time.csv",
            GOOD.replace("3,200,0.75", "1.5,200,0.75"),
            |e| {
                matches!(
                    e,
                    FitError::Csv(CsvError::NonIncreasing {
                        line: 9,
                        column: 1,
                        ..
                    })
                )
            },
            vec![
                "non_increasing_time.csv",
                "line 9",
                "column 1",
                "time does not increase",
            ],
        ),
        (
            "unknown_unit.csv",
            GOOD.replace("Q [gpm]", "Q [furlong/fortnight]"),
            |e| {
                matches!(
                    e,
                    FitError::Csv(CsvError::BadUnit {
                        line: 3,
                        column: 3,
                        ..
                    })
                )
            },
            vec!["unknown_unit.csv", "line 3", "column 3", "unknown unit 'furlong'"],
        ),
        (
            "inconsistent_unit.csv",
            GOOD.replace("Q [gpm]", "Q [degF]"),
            |e| {
                matches!(
                    e,
                    FitError::Csv(CsvError::InconsistentUnit {
                        line: 3,
                        column: 3,
                        ..
                    })
                )
            },
            vec![
                "inconsistent_unit.csv",
                "line 3",
                "column 3",
                "'degF' is a temperature",
                "volume flow",
            ],
        ),
        (
            "no_unit.csv",
            GOOD.replace("T [degF]", "T"),
            |e| {
                matches!(
                    e,
                    FitError::Csv(CsvError::NoUnit {
                        line: 3,
                        column: 2,
                        ..
                    })
                )
            },
            vec!["no_unit.csv", "line 3", "column 2", "has no unit"],
        ),
        (
            "short_row.csv",
            GOOD.replace("2,150,0.52", "2,150"),
            |e| matches!(e, FitError::Csv(CsvError::ShortRow { line: 8, .. })),
            vec!["short_row.csv", "line 8", "column 3"],
        ),
        (
            "too_few_points.csv",
            "t [s],T [degF],Q [gpm]\n0,60,0.25\n1,100,0.35\n".into(),
            |e| {
                matches!(
                    e,
                    FitError::TooFewPoints {
                        points: 2,
                        parameters: 2,
                        needed: 3,
                        ..
                    }
                )
            },
            vec!["too_few_points.csv", "too few points", "2 rows", "2 parameters"],
        ),
        (
            "celsius_as_kelvin.csv",
            GOOD.replace("T [degF]", "T [K]"),
            |e| matches!(e, FitError::NotAbsoluteTemperature { column: 2, .. }),
            vec![
                "celsius_as_kelvin.csv",
                "column 2",
                "degC or degF labelled as an absolute unit",
            ],
        ),
        (
            "fahrenheit_as_rankine.csv",
            GOOD.replace("T [degF]", "T [degR]"),
            |e| matches!(e, FitError::NotAbsoluteTemperature { column: 2, .. }),
            vec!["fahrenheit_as_rankine.csv", "column 2", "degR"],
        ),
        (
            "negative_flow.csv",
            GOOD.replace("1,100,0.35", "1,100,-0.35"),
            |e| {
                matches!(
                    e,
                    FitError::BadValue {
                        line: 5,
                        column: 3,
                        ..
                    }
                )
            },
            vec!["negative_flow.csv", "line 5", "column 3", "must be > 0"],
        ),
        (
            "empty.csv",
            "# only a comment\n\n".into(),
            |e| matches!(e, FitError::Csv(CsvError::NoHeader { .. })),
            vec!["empty.csv", "no header row"],
        ),
    ]
}

#[test]
fn every_broken_case_is_a_typed_error_naming_file_line_and_column() {
    for (name, text, is_expected, needles) in cases() {
        let p = file(name, &text);
        let e = fit_file(&cfg(&p)).unwrap_err();
        assert!(is_expected(&e), "{name}: unexpected error {e:?}");
        let msg = e.to_string();
        for n in &needles {
            assert!(msg.contains(n), "{name}: '{n}' not in: {msg}");
        }
        let (code, err) = cli(&p);
        assert_ne!(code, 0, "{name}");
        for n in &needles {
            assert!(err.contains(n), "{name} (CLI): '{n}' not in: {err}");
        }
    }
}

#[test]
fn a_missing_file_names_itself() {
    let p = PathBuf::from("no/such/file.csv");
    let e = fit_file(&cfg(&p)).unwrap_err();
    assert!(e.to_string().contains("no/such/file.csv"));
    assert_ne!(cli(&p).0, 0);
}

#[test]
fn units_of_the_issue_are_known() {
    // Issue 4 units table: K, degC, degF, degR; Pa, bar, psi, psig; m3/s, L/min, gpm, in3/s;
    // W, BTU/hr; kg, lb; J, kJ, BTU. Values from PHYSICS.md 0.2 conversions.
    use lumpkit::units::{parse_quantity, Dimension as D};
    let cases: [(&str, D, f64); 18] = [
        ("300K", D::TEMPERATURE, 300.0),
        ("26.85degC", D::TEMPERATURE, 300.0),
        ("80.33degF", D::TEMPERATURE, 300.0),
        ("540degR", D::TEMPERATURE, 300.0),
        ("2Pa", D::PRESSURE, 2.0),
        ("1bar", D::PRESSURE, 1e5),
        ("1psi", D::PRESSURE, 6894.757),
        ("0psig", D::PRESSURE, 101_325.0),
        ("1m3/s", D::VOLUME_FLOW, 1.0),
        ("60L/min", D::VOLUME_FLOW, 1e-3),
        ("1gpm", D::VOLUME_FLOW, 6.30902e-5),
        ("1in3/s", D::VOLUME_FLOW, 1.638_706_4e-5),
        ("1W", D::POWER, 1.0),
        ("3412.14BTU/hr", D::POWER, 1000.0),
        ("1lb", D::MASS, 0.453_592_37),
        ("1kJ", D::ENERGY, 1e3),
        ("1BTU", D::ENERGY, 1055.056),
        ("1kg", D::MASS, 1.0),
    ];
    for (q, d, v) in cases {
        let x = parse_quantity(q, d).unwrap();
        assert!((x / v - 1.0).abs() < 1e-5, "{q}: {x} vs {v}");
    }
}
