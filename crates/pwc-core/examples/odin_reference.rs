//! The ODIN paper manoeuvre's time-optimal reference alone, for profiling (e.g. under
//! `valgrind --tool=callgrind`): prints T*, the bracket, the iteration counts and a checksum of
//! the control values' bits (equal checksums: bitwise-equal controls).
//!
//! `cargo run --release -p pwc-core --example odin_reference`

use pwc_core::models::odin::Odin;
use pwc_core::reference::odin_paper_reference;

fn main() {
    let odin = Odin::default();
    let r = odin_paper_reference(&odin, None, &|s| eprintln!("{s}")).expect("reference");
    let checksum = r
        .signal
        .values
        .iter()
        .flatten()
        .fold(0u64, |h, v| h.rotate_left(5) ^ v.to_bits());
    println!(
        "T* {:?} s, lower bound {:?} s, {} solves, {} LM iterations, miss {:e}, values checksum {checksum:016x}",
        r.t_min_s, r.lower_bound_s, r.iterations, r.lsq_iterations, r.miss
    );
}
