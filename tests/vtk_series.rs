//! VTK snapshots: read back by outside readers (`vtkio` for the VTU files,
//! `roxmltree` for the `.pvd` time index); and a new run's snapshots in the
//! same folder (the sandbox after a reset or a drop) are numbered after the
//! earlier run's, which stay as they were, with a time index of their own.

use mps_lab::case::CaseFile;
use mps_lab::run::Run;

fn short_run() -> Run {
    let case = CaseFile::load(
        "cases/hydrostatic.toml".as_ref(),
        &["case.end_time=0.004".to_string()],
    )
    .expect("case loads");
    Run::new(case, "cases/hydrostatic.toml").expect("scene builds")
}

fn snapshots(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("folder")
        .map(|e| e.expect("entry").file_name().into_string().expect("utf-8"))
        .filter(|n| n.ends_with(".vtu"))
        .collect();
    names.sort();
    names
}

#[test]
fn a_second_run_continues_the_numbering_and_keeps_the_first_series() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path();

    let mut first = short_run();
    first.append_vtk_to(dir, 0.002).expect("vtk starts");
    while !first.finished() {
        first.step().expect("step");
    }
    let written = snapshots(dir);
    assert_eq!(
        written,
        [
            "particles_00000.vtu",
            "particles_00001.vtu",
            "particles_00002.vtu"
        ],
        "t = 0, 2 and 4 ms"
    );
    let before = std::fs::read(dir.join("particles_00000.vtu")).expect("first snapshot");

    let mut second = short_run();
    second.append_vtk_to(dir, 0.002).expect("vtk starts");
    second.step().expect("step");
    let after = snapshots(dir);
    assert_eq!(after.len(), 4, "{after:?}");
    assert_eq!(after[3], "particles_00003.vtu");
    assert_eq!(
        std::fs::read(dir.join("particles_00000.vtu")).expect("first snapshot"),
        before,
        "the first run's snapshot was overwritten"
    );
    assert_eq!(second.vtk_files(), 1);

    // The headless runner's plain form starts its own series at 0.
    let mut third = short_run();
    third
        .write_vtk_to(&dir.join("fresh"), 0.002)
        .expect("vtk starts");
    assert_eq!(snapshots(&dir.join("fresh")), ["particles_00000.vtu"]);
    // Each series has its own time index.
    assert!(dir.join("particles.pvd").is_file());
    assert!(dir.join("particles_from_00003.pvd").is_file());
    assert!(dir.join("fresh/particles.pvd").is_file());
}

#[test]
fn outside_readers_read_the_snapshots_and_their_time_index() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path();
    let mut run = short_run();
    run.write_vtk_to(dir, 0.002).expect("vtk starts");
    while !run.finished() {
        run.step().expect("step");
    }
    let sim = run.sim();
    let p = sim.particles();

    // The .pvd lists the three snapshots with ascending times.
    let text = std::fs::read_to_string(dir.join("particles.pvd")).expect("pvd");
    let doc = roxmltree::Document::parse(&text).expect("the .pvd is XML");
    let sets: Vec<(f64, String)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("DataSet"))
        .map(|n| {
            (
                n.attribute("timestep")
                    .expect("timestep")
                    .parse()
                    .expect("number"),
                n.attribute("file").expect("file").to_string(),
            )
        })
        .collect();
    assert_eq!(sets.len(), 3, "{sets:?}");
    assert!(sets.windows(2).all(|w| w[0].0 < w[1].0), "{sets:?}");
    assert!((sets[2].0 - sim.time()).abs() < 1e-9);

    // The last snapshot holds every particle with its pressure and kind.
    let vtk = vtkio::Vtk::import(dir.join(&sets[2].1)).expect("vtkio reads the VTU file");
    let vtkio::model::DataSet::UnstructuredGrid { pieces, .. } = vtk.data else {
        panic!("not an unstructured grid");
    };
    let piece = match &pieces[0] {
        vtkio::model::Piece::Inline(piece) => piece,
        _ => panic!("piece not inline"),
    };
    assert_eq!(piece.num_points(), p.len());
    let points: Vec<f64> = piece.points.clone().cast_into().expect("f64 points");
    for (k, x) in p.position.iter().enumerate() {
        assert_eq!([points[3 * k], points[3 * k + 1]], [x.x, x.y]);
    }
    let array = |name: &str| -> vtkio::model::IOBuffer {
        piece
            .data
            .point
            .iter()
            .find_map(|a| match a {
                vtkio::model::Attribute::DataArray(d) if d.name == name => Some(d.data.clone()),
                _ => None,
            })
            .unwrap_or_else(|| panic!("no {name} array"))
    };
    let pressure: Vec<f64> = array("pressure").cast_into().expect("f64");
    assert_eq!(pressure, p.pressure);
    let kind: Vec<i32> = array("kind").cast_into().expect("i32");
    let codes: Vec<i32> = p.kind.iter().map(|k| i32::from(k.code())).collect();
    assert_eq!(kind, codes);
    assert!(
        p.pressure.iter().any(|v| *v > 0.0),
        "the water has pressure"
    );
}
