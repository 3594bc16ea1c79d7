//! The ODIN paper manoeuvre's time-optimal reference alone, for profiling (e.g. under
//! `valgrind --tool=callgrind`): prints T*, the bracket, the iteration counts and a checksum of
//! the control values' bits (equal checksums: bitwise-equal controls).
//!
//! `cargo run --release -p pwc-core --example odin_reference [JACOBIAN_SUBSTEPS [T_GUESS_S]]`:
//! without arguments the settings of [`odin_paper_reference`]; with them its settings but
//! `jacobian_substeps` (0: `None`) and the first guess (s).

use pwc_core::models::odin::Odin;
use pwc_core::reference::{odin_paper_reference, odin_paper_settings};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| {
            a.parse()
                .expect("numbers: jacobian substeps, first guess (s)")
        })
        .collect();
    let settings = (!args.is_empty()).then(|| {
        let mut s = odin_paper_settings();
        s.jacobian_substeps = (args[0] >= 1.0).then_some(args[0] as usize);
        if let Some(&t) = args.get(1) {
            s.t_guess_s = t;
        }
        s
    });
    let odin = Odin::default();
    let r = odin_paper_reference(&odin, settings, &|s| eprintln!("{s}")).expect("reference");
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
