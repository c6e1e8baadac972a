//! Shared test fixtures: structured tetrahedral box meshes with named faces.
#![allow(dead_code)]

use lumpkit::mesh::{Mesh, PhysicalGroup};

/// A box [0,lx]x[0,ly]x[0,lz] split into nx*ny*nz hexes of 6 tets each (Kuhn split, positive
/// orientation). Volume group "body"; surface groups "x0", "x1", "y0", "y1", "z0", "z1".
pub fn box_mesh(n: [usize; 3], l: [f64; 3]) -> Mesh {
    let [nx, ny, nz] = n;
    let id = |i: usize, j: usize, k: usize| (i + (nx + 1) * (j + (ny + 1) * k)) as u32;
    let mut m = Mesh::default();
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                m.nodes.push([
                    l[0] * i as f64 / nx as f64,
                    l[1] * j as f64 / ny as f64,
                    l[2] * k as f64 / nz as f64,
                ]);
                m.node_tags.push(m.nodes.len() as u64);
            }
        }
    }
    // Kuhn split: the six paths from corner 0 to corner 7 of the unit cube.
    let perms = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                for p in perms {
                    let mut c = [i, j, k];
                    let mut t = [id(c[0], c[1], c[2]); 4];
                    for (s, &axis) in p.iter().enumerate() {
                        c[axis] += 1;
                        t[s + 1] = id(c[0], c[1], c[2]);
                    }
                    let pts = [0, 1, 2, 3].map(|a| m.nodes[t[a] as usize]);
                    if lumpkit::mesh::tet_signed_volume(&pts) < 0.0 {
                        t.swap(2, 3);
                    }
                    m.tets.push(t);
                    m.tet_group.push(0);
                    m.tet_tags.push(m.tets.len() as u64);
                }
            }
        }
    }
    m.volume_groups.push(PhysicalGroup {
        dim: 3,
        tag: 1,
        name: "body".into(),
    });
    let names = ["x0", "x1", "y0", "y1", "z0", "z1"];
    for (g, name) in names.iter().enumerate() {
        m.surface_groups.push(PhysicalGroup {
            dim: 2,
            tag: g as i32 + 1,
            name: name.to_string(),
        });
    }
    // Boundary faces: each quad split into 2 triangles consistent with the Kuhn split diagonal
    // (the diagonal from the lower corner to the upper corner of the face).
    let push = |m: &mut Mesh, g: u32, a: u32, b: u32, c: u32, d: u32| {
        // quad a-b-c-d with diagonal a-c
        m.tris.push([a, b, c]);
        m.tris.push([a, c, d]);
        for _ in 0..2 {
            m.tri_group.push(g);
            m.tri_tags.push(0);
        }
    };
    for k in 0..nz {
        for j in 0..ny {
            push(
                &mut m,
                0,
                id(0, j, k),
                id(0, j + 1, k),
                id(0, j + 1, k + 1),
                id(0, j, k + 1),
            );
            push(
                &mut m,
                1,
                id(nx, j, k),
                id(nx, j + 1, k),
                id(nx, j + 1, k + 1),
                id(nx, j, k + 1),
            );
        }
    }
    for k in 0..nz {
        for i in 0..nx {
            push(
                &mut m,
                2,
                id(i, 0, k),
                id(i + 1, 0, k),
                id(i + 1, 0, k + 1),
                id(i, 0, k + 1),
            );
            push(
                &mut m,
                3,
                id(i, ny, k),
                id(i + 1, ny, k),
                id(i + 1, ny, k + 1),
                id(i, ny, k + 1),
            );
        }
    }
    for j in 0..ny {
        for i in 0..nx {
            push(
                &mut m,
                4,
                id(i, j, 0),
                id(i + 1, j, 0),
                id(i + 1, j + 1, 0),
                id(i, j + 1, 0),
            );
            push(
                &mut m,
                5,
                id(i, j, nz),
                id(i + 1, j, nz),
                id(i + 1, j + 1, nz),
                id(i, j + 1, nz),
            );
        }
    }
    m.validate().expect("box mesh is valid");
    m
}

/// The recorded values of a golden run that its result misses: `(column, time in s, value)`,
/// tolerance `tol_pa` for columns in Pa and `tol` otherwise; one line per miss. Panics if a
/// column or an output time is missing (the circuit changed shape, not value).
pub fn golden_misses(
    r: &lumpkit::network::run::RunResult,
    golden: &[(&str, f64, f64)],
    tol: f64,
    tol_pa: f64,
) -> Vec<String> {
    let mut misses = Vec::new();
    for &(name, t, expected) in golden {
        let k = r.column(name).unwrap_or_else(|| panic!("no column {name}"));
        let row = r
            .rows
            .iter()
            .find(|row| (row[0] - t).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no row at {t} s"));
        let tol = if name.ends_with("_pa") { tol_pa } else { tol };
        if (row[k] - expected).abs() > tol {
            misses.push(format!(
                "{name} at {t} s: {} against {expected} (tolerance {tol})",
                row[k]
            ));
        }
    }
    misses
}
