//! Particle snapshots as VTK XML unstructured grids (`.vtu`, arrays
//! base64-encoded: VTK's "binary" format) with a ParaView time index
//! (`.pvd`) per series, the files SPH and MPS users open in ParaView and
//! read with `meshio` or `vtkio`.

use std::io::Write;
use std::path::Path;

use base64::Engine;
use base64::engine::general_purpose::STANDARD;

use crate::mps::Simulation;
use crate::run::write_atomically;

/// The file name of snapshot number `index`: `particles_00042.vtu`.
pub fn snapshot_name(index: usize) -> String {
    format!("particles_{index:05}.vtu")
}

/// The time index of a series whose first snapshot is `first_index`:
/// `particles.pvd` for a series from 0, `particles_from_00042.pvd` for one
/// appended after an earlier series in the same folder (each series its own
/// clock, from its own t = 0).
pub fn series_name(first_index: usize) -> String {
    if first_index == 0 {
        "particles.pvd".to_string()
    } else {
        format!("particles_from_{first_index:05}.pvd")
    }
}

/// One past the highest snapshot number among the `particles_N.vtu` files in
/// `dir`; 0 when there are none (or `dir` cannot be read).
pub fn next_free_index(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .filter_map(|e| {
            let name = e.ok()?.file_name();
            let digits = name
                .to_str()?
                .strip_prefix("particles_")?
                .strip_suffix(".vtu")?;
            digits.parse::<usize>().ok().map(|n| n + 1)
        })
        .max()
        .unwrap_or(0)
}

/// A `DataArray` element in VTK's "binary" format: base64 of a little-endian
/// `UInt32` byte count followed by the values' little-endian bytes.
fn data_array(out: &mut Vec<u8>, vtk_type: &str, name: &str, components: usize, bytes: &[u8]) {
    let mut raw = Vec::with_capacity(4 + bytes.len());
    raw.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
    raw.extend_from_slice(bytes);
    let name = if name.is_empty() {
        String::new()
    } else {
        format!(" Name=\"{name}\"")
    };
    let _ = writeln!(
        out,
        "        <DataArray type=\"{vtk_type}\"{name} NumberOfComponents=\"{components}\" format=\"binary\">"
    );
    out.extend_from_slice(STANDARD.encode(&raw).as_bytes());
    out.extend_from_slice(b"\n        </DataArray>\n");
}

fn f64_bytes(values: impl Iterator<Item = f64>) -> Vec<u8> {
    values.flat_map(f64::to_le_bytes).collect()
}

/// Writes every particle as a vertex cell with its velocity (m/s),
/// pressure (Pa), number density and kind code (see `ParticleKind::code`)
/// to `path`, a VTK XML unstructured grid (positions in m, z = 0).
pub fn write_particles(path: &Path, sim: &Simulation) -> std::io::Result<()> {
    let p = sim.particles();
    let n = p.len();
    let mut out = Vec::with_capacity(64 * n);
    let _ = write!(
        out,
        "<?xml version=\"1.0\"?>\n\
         <!-- mps-lab particles t = {:.9} s -->\n\
         <VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n\
         <UnstructuredGrid>\n\
         <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n\
         <Points>\n",
        sim.time()
    );
    let points = f64_bytes(p.position.iter().flat_map(|x| [x.x, x.y, 0.0]));
    data_array(&mut out, "Float64", "", 3, &points);
    out.extend_from_slice(b"</Points>\n<Cells>\n");
    let connectivity: Vec<u8> = (0..n as i64).flat_map(i64::to_le_bytes).collect();
    let offsets: Vec<u8> = (1..=n as i64).flat_map(i64::to_le_bytes).collect();
    // VTK_VERTEX = 1.
    let types = vec![1u8; n];
    data_array(&mut out, "Int64", "connectivity", 1, &connectivity);
    data_array(&mut out, "Int64", "offsets", 1, &offsets);
    data_array(&mut out, "UInt8", "types", 1, &types);
    out.extend_from_slice(b"</Cells>\n<PointData Scalars=\"pressure\" Vectors=\"velocity\">\n");
    let velocity = f64_bytes(p.velocity.iter().flat_map(|v| [v.x, v.y, 0.0]));
    data_array(&mut out, "Float64", "velocity", 3, &velocity);
    data_array(
        &mut out,
        "Float64",
        "pressure",
        1,
        &f64_bytes(p.pressure.iter().copied()),
    );
    data_array(
        &mut out,
        "Float64",
        "number_density",
        1,
        &f64_bytes(p.number_density.iter().copied()),
    );
    let kinds: Vec<u8> = p
        .kind
        .iter()
        .flat_map(|k| i32::from(k.code()).to_le_bytes())
        .collect();
    data_array(&mut out, "Int32", "kind", 1, &kinds);
    out.extend_from_slice(b"</PointData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    std::fs::write(path, out)
}

/// Writes the ParaView collection `path` listing `(time in s, file name)`
/// snapshots, atomically (a reader never sees a half-written index).
pub fn write_series(path: &Path, snapshots: &[(f64, String)]) -> std::io::Result<()> {
    let mut out = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n",
    );
    for (time, file) in snapshots {
        out += &format!("  <DataSet timestep=\"{time:.9}\" part=\"0\" file=\"{file}\"/>\n");
    }
    out += "</Collection>\n</VTKFile>\n";
    write_atomically(path, out.as_bytes())
}
