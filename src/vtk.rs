//! Particle snapshots as legacy-ASCII VTK poly data, the format SPH and MPS
//! users open in ParaView (File → Open `particles_*.vtk`, a time series).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::mps::Simulation;

/// Writes every particle's position (m), velocity (m/s), pressure (Pa),
/// number density and kind code (see `ParticleKind::code`) to `path`.
pub fn write_particles(path: &Path, sim: &Simulation) -> std::io::Result<()> {
    let p = sim.particles();
    let n = p.len();
    let mut out = BufWriter::new(File::create(path)?);
    writeln!(out, "# vtk DataFile Version 3.0")?;
    writeln!(out, "mps-lab particles t = {:.6} s", sim.time())?;
    writeln!(out, "ASCII")?;
    writeln!(out, "DATASET POLYDATA")?;
    writeln!(out, "POINTS {n} double")?;
    for x in &p.position {
        writeln!(out, "{} {} 0", x.x, x.y)?;
    }
    writeln!(out, "VERTICES {n} {}", 2 * n)?;
    for i in 0..n {
        writeln!(out, "1 {i}")?;
    }
    writeln!(out, "POINT_DATA {n}")?;
    writeln!(out, "VECTORS velocity double")?;
    for v in &p.velocity {
        writeln!(out, "{} {} 0", v.x, v.y)?;
    }
    writeln!(out, "SCALARS pressure double 1")?;
    writeln!(out, "LOOKUP_TABLE default")?;
    for v in &p.pressure {
        writeln!(out, "{v}")?;
    }
    writeln!(out, "SCALARS number_density double 1")?;
    writeln!(out, "LOOKUP_TABLE default")?;
    for v in &p.number_density {
        writeln!(out, "{v}")?;
    }
    writeln!(out, "SCALARS kind int 1")?;
    writeln!(out, "LOOKUP_TABLE default")?;
    for k in &p.kind {
        writeln!(out, "{}", k.code())?;
    }
    out.flush()
}
