//! `cargo bench`: the solver benchmark, the same as `mps-lab --bench`.

fn main() {
    if let Err(e) = mps_lab::bench::run_all(|line| println!("{line}")) {
        eprintln!("benchmark failed: {e}");
        std::process::exit(1);
    }
}
