pub mod mps;
pub mod case;
