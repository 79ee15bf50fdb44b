//! Whether four-lane integrations on [`F64x4A`](super::F64x4A) run on code compiled for
//! AVX2, chosen once per process at run time.
//!
//! The driver of the four-lane solvers on `F64x4A`
//! ([`DormandPrince853x4A`](super::DormandPrince853x4A),
//! [`DormandPrince45x4A`](super::DormandPrince45x4A)) and the small models' right-hand
//! sides on `F64x4A` exist twice in an x86-64 binary: compiled for the baseline (every
//! `F64x4A` operation two SSE2 instructions) and for AVX2 (one). The AVX2 copy runs when the
//! processor has AVX2 ([`avx2_lanes`]). Both copies perform the same IEEE operations in the
//! same order (neither has fused multiply-add: Rust never contracts a product and a sum,
//! and `avx2` does not enable `fma`), so every lane gets the same bits on either; only the
//! speed differs. Setting the environment variable [`NO_AVX2_VAR`] to a non-empty value
//! keeps a process off the AVX2 copy (a search then scans its phases in pairs), to compare
//! the two or to rule the vector code out.
//!
//! Calling the AVX2 copy is the crate's only `unsafe`: a function compiled for a feature
//! the processor may lack is unsafe to call, and the call is made only after
//! `is_x86_feature_detected!("avx2")` said it has it.

use std::sync::OnceLock;

/// The environment variable that keeps four-lane integrations on the baseline code:
/// `GAITFIND_NO_AVX2`.
pub const NO_AVX2_VAR: &str = "GAITFIND_NO_AVX2";

/// Whether this process runs four-lane integrations on [`F64x4A`](super::F64x4A) on the
/// AVX2 copy of their code: the
/// processor has AVX2 and [`NO_AVX2_VAR`] is unset or empty. Decided at the first call and
/// fixed for the process; always `false` off x86-64.
pub fn avx2_lanes() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| {
        let refused = std::env::var_os(NO_AVX2_VAR).is_some_and(|v| !v.is_empty());
        !refused && cpu_has_avx2()
    })
}

#[cfg(target_arch = "x86_64")]
fn cpu_has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

#[cfg(not(target_arch = "x86_64"))]
fn cpu_has_avx2() -> bool {
    false
}
