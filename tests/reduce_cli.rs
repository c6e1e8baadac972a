//! `lumpkit reduce` input handling: bad specs and flags give errors that name the file and the
//! field, with a non-zero exit code; a small body reduces end to end with a closing ledger.

use std::process::Command;

const MESH: &str = "tests/data/meshes/small_cylinder_41_ascii.msh";

fn reduce(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .arg("reduce")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn bad_specs_name_the_file_and_field() {
    for (spec, needle) in [
        ("tests/data/reduce/unknown_group.toml", "no_such_group"),
        ("tests/data/reduce/negative_h.toml", "must be > 0, got -3"),
        ("tests/data/reduce/unknown_material.toml", "unobtainium"),
        ("tests/data/reduce/bad_node_count.toml", "network.nodes"),
        (
            "tests/data/reduce/bad_coupling_floor.toml",
            "must be in [0, 0.1), got 0.5",
        ),
    ] {
        let (code, _, err) = reduce(&[MESH, "--spec", spec]);
        assert_ne!(code, 0, "{spec}");
        assert!(err.contains(spec) && err.contains(needle), "{spec}: {err}");
    }
}

#[test]
fn a_film_is_required_without_a_spec() {
    let (code, _, err) = reduce(&[MESH, "--material", "steel"]);
    assert_ne!(code, 0);
    assert!(err.contains("--h is required"), "{err}");
    let (code, _, err) = reduce(&[MESH, "--material", "steel", "--h", "-5"]);
    assert_ne!(code, 0);
    assert!(err.contains("h_w_per_m2_k") && err.contains("-5"), "{err}");
    // The cube's volume group "block" is no library name, so a material must be given.
    let (code, _, err) = reduce(&["tests/data/meshes/cube_41.msh", "--h", "100"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("no material") && err.contains("--material") && err.contains("aluminium-6061"),
        "{err}"
    );
}

/// The small cylinder with films on all three groups: the FEM side of the reduction closes its
/// ledgers (energy residual; long-time check against the c = 0 field, PHYSICS.md 7.2) and
/// Method B is a Laplacian (zero row sums, positive diagonal, PHYSICS.md 7.1).
#[test]
fn small_body_reduces_with_closed_ledgers() {
    let (code, out, err) = reduce(&[
        MESH,
        "--material",
        "k=43,rho=7854,cp=434",
        "--h",
        "500W/m2/K",
        "--json",
    ]);
    // The fit may or may not meet its target on this coarse body; the FEM results must hold.
    let v: serde_json::Value =
        serde_json::from_str(&out).unwrap_or_else(|_| panic!("no JSON (exit {code}): {err}"));
    assert!(v["energy_residual_relative"].as_f64().unwrap() < 1e-9);
    assert!(v["long_time_check_relative"].as_f64().unwrap() < 1e-3);
    let l = v["terminal_conductance_w_per_k"].as_array().unwrap();
    for (i, row) in l.iter().enumerate() {
        let row: Vec<f64> = row
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let sum: f64 = row.iter().sum();
        assert!(sum.abs() < 1e-9 * row[i].abs(), "row {i} sums to {sum}");
        assert!(row[i] > 0.0);
    }
    assert_eq!(v["terminals"].as_array().unwrap().len(), 3);
}

/// The lump file `reduce --out` writes reads back and validates, with the result's nodes, links,
/// ties and effective masses (one record type serves the JSON and the file).
#[test]
fn lump_file_round_trips() {
    let dir = std::env::temp_dir().join(format!("lumpkit-reduce-{}", std::process::id()));
    let out = dir.join("manifold.lump.toml");
    let (code, json, err) = reduce(&["meshes/manifold.msh", "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let f = lumpkit::lumpfile::LumpFile::read(&out).unwrap();
    assert_eq!(f.nodes.len(), v["nodes"].as_array().unwrap().len());
    assert_eq!(f.links.len(), v["links"].as_array().unwrap().len());
    // One tie per (node, terminal); a terminal's ties share its wall: their areas sum to the
    // group's area and every one carries the terminal's h (the film is counted once).
    assert_eq!(f.ties.len(), v["ties"].as_array().unwrap().len());
    let terminals: Vec<&str> = v["terminals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    assert_eq!(terminals.len(), 9);
    for t in &terminals {
        let ties: Vec<_> = f.ties.iter().filter(|x| x.terminal == *t).collect();
        assert!(!ties.is_empty(), "terminal {t} has no tie");
        let area: f64 = ties.iter().map(|x| x.area_m2).sum();
        let film: f64 = ties.iter().map(|x| x.conductance_w_per_k).sum();
        let h = ties[0].h_w_per_m2_k;
        assert!(ties.iter().all(|x| x.h_w_per_m2_k == h));
        assert!(
            (film - h * area).abs() <= 1e-9 * film,
            "{t}: {film} vs {h} x {area}"
        );
    }
    assert!(f
        .ties
        .iter()
        .filter(|x| x.terminal == "passages_1_3")
        .all(|x| x.role == "passage"));
    assert_eq!(f.provenance.mesh_hash, v["mesh_hash"].as_str().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Acceptance of issue 3 on the shipped actuator: static and moving effective masses over the
/// paper's ramp (60 F to 250 F over 8 minutes), each with its fit's lag error, and a network
/// that meets its target by the judged metric (the two mounts' mutual coupling, 4e-6 of the main
/// response, is reported by the strict metric but judged against the coupling floor).
#[test]
fn actuator_gives_its_effective_masses() {
    let (code, json, err) = reduce(&["meshes/actuator.msh", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let em = v["effective_mass"].as_array().unwrap();
    let names: Vec<&str> = em.iter().map(|e| e["state"].as_str().unwrap()).collect();
    assert_eq!(names, ["static", "moving"]);
    for e in em {
        let f = e["fraction"].as_f64().unwrap();
        assert!(f > 0.0 && f <= 1.0, "{f}");
        assert_eq!(e["window_s"].as_f64().unwrap(), 480.0);
        let lag = e["lag_error_relative"].as_f64().unwrap();
        assert!(lag.is_finite() && lag < 0.05, "{lag}");
    }
    // Moving adds the cylinder flow path: more of the body takes part (paper: 10 % -> 25 %).
    assert!(em[1]["fraction"].as_f64().unwrap() > em[0]["fraction"].as_f64().unwrap());
    assert!(v["max_error_fitted_floored"].as_f64().unwrap() <= 0.02);
    assert!(v["max_error_held_out_floored"].as_f64().unwrap() <= 0.02);
}

/// A terminal film from the short-duct correlation: HLP32 at 40 °C (ρ 858.06 kg/m³, μ
/// 0.0274578 Pa s, c_p 1975.4 J/(kg K), k 0.13150 W/(m K), PHYSICS.md 3), 6 L/min in a 10 mm
/// bore 100 mm long: Re 397.89, Pr 412.48, Gz 16412, Hausen Nu 44.518, h = Nu k / D =
/// 585.398 W/(m² K) (hand calculation from PHYSICS.md 2.3).
#[test]
fn film_from_the_short_duct_correlation() {
    let lib = lumpkit::materials::Library::builtin().unwrap();
    let spec = lumpkit::reduce::spec::ReduceSpec::read(
        std::path::Path::new("tests/data/reduce/film_correlation.toml"),
        lib,
    )
    .unwrap();
    let mesh = lumpkit::mesh::read_gmsh(std::path::Path::new(MESH), 1.0).unwrap();
    let b = spec.bind(&mesh).unwrap();
    let t = &b.terminals[0];
    let f = t.film.as_ref().unwrap();
    assert!((f.reynolds / 397.8875 - 1.0).abs() < 1e-5, "{}", f.reynolds);
    assert!((f.prandtl / 412.4821 - 1.0).abs() < 1e-5, "{}", f.prandtl);
    assert!(
        (t.h_w_per_m2_k / 585.3981 - 1.0).abs() < 1e-5,
        "{}",
        t.h_w_per_m2_k
    );
    assert_eq!(b.terminals[1].h_w_per_m2_k, 5.0);
    for (spec, needle) in [
        ("tests/data/reduce/film_and_h.toml", "not both"),
        (
            "tests/data/reduce/film_bad_flow.toml",
            "flow_m3_per_s: must be > 0",
        ),
        ("tests/data/reduce/film_unknown_fluid.toml", "no fluid 'water'"),
    ] {
        let (code, _, err) = reduce(&[MESH, "--spec", spec]);
        assert_ne!(code, 0, "{spec}");
        assert!(err.contains(spec) && err.contains(needle), "{spec}: {err}");
    }
}
