//! Leaves the vector registers clean after tract has run.
//!
//! tract's hand-written x86 kernels (FMA / AVX-512) return with the upper halves of the
//! vector registers still set. Until something clears them, every legacy-SSE instruction
//! the CPU runs (all our own Rust code, built for baseline x86-64, and tract's own Rust
//! between its kernels) carries a false dependency on those bits: on this host (an
//! AVX-512 Xeon) a fixed f32 product ran 4x slower after a decision than before it,
//! 5.1 ms against 1.25 ms (`untangle bench perception`'s machine reference), and 1.25 ms
//! again after one `vzeroupper`, and the decision's contour stage (our Rust, after the
//! previous decision's inference) took 3.6 ms instead of 5.0. Compilers emit `vzeroupper`
//! at the end of every function that uses 256-bit registers; the kernels' assembly does
//! not. `TractModel` clears the state after every node of its plan.

/// Clears the upper halves of the AVX registers (`vzeroupper`) when the CPU has AVX;
/// a no-op elsewhere.
#[allow(unsafe_code)]
pub fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU supports AVX (checked above), the intrinsic's only requirement.
        // `vzeroupper` zeroes bits 128 and up of the vector registers, and the compiler
        // treats the intrinsic as clobbering them, so no value is kept there across it.
        unsafe { std::arch::x86_64::_mm256_zeroupper() }
    }
}
