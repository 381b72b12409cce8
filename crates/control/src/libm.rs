//! `pow`, called without glibc's `errno` wrapper: the same routine, the same bits, about 3 ns
//! less per call.
//!
//! Rust's `f64::powf` calls the C library's `pow`. In glibc (2.29 and later, x86-64) that symbol
//! is a wrapper (`sysdeps/x86_64/fpu/multiarch/w_pow.c`): it jumps to the routine glibc picked
//! for the CPU when it was loaded (here `__ieee754_pow_fma`), then inspects the result to set
//! `errno` on overflow, underflow or a domain error, which Rust never reads. glibc also exports
//! that routine itself, as `__pow_finite@GLIBC_2.15`: the entry point of code built with
//! `-ffinite-math-only` until glibc 2.31, kept since as a versioned symbol for compatibility.
//! [`pow`] calls it through a pointer resolved once: the same computation, so the same bits for
//! every input (`pow_is_powf_works` checks them over any `f64` pair), without the wrapper.
//!
//! Measured on the 2-vCPU VM of the performance log (10⁷ calls, `x^(2/3)` and `x^(1/3)` as the
//! PTESO takes them): 17.0-17.6 ns through `powf`, 13.4-14.0 ns through this pointer. The
//! follower's controller step makes about 23 such calls (the PTESO after its prescribed time:
//! 3 axes × 4 RK4 stages × 2).
//!
//! Where the symbol is missing (another C library, or a glibc without it), [`pow`] is
//! `f64::powf`; [`fast_pow_resolved`] says which one runs.

use std::sync::atomic::{AtomicPtr, AtomicU8, Ordering};

/// A C `double (double, double)`.
type PowFn = unsafe extern "C" fn(f64, f64) -> f64;

/// `f64::powf` behind the C signature: the fallback.
unsafe extern "C" fn powf_fallback(x: f64, y: f64) -> f64 {
    x.powf(y)
}

/// glibc's `__pow_finite@GLIBC_2.15` from the `libm.so.6` this process already loaded, or `None`.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn resolve() -> Option<PowFn> {
    // SAFETY: dlopen/dlvsym with NUL-terminated names. RTLD_NOLOAD only returns the handle of
    // the libm already mapped (std links it), so no second copy is loaded. The symbol is glibc's
    // `double __pow_finite(double, double)`; an IFUNC symbol is returned already resolved to
    // the CPU's routine. The handle is kept for the life of the process (never dlclose'd).
    unsafe {
        let lib = libc::dlopen(c"libm.so.6".as_ptr(), libc::RTLD_NOW | libc::RTLD_NOLOAD);
        if lib.is_null() {
            return None;
        }
        let sym = libc::dlvsym(lib, c"__pow_finite".as_ptr(), c"GLIBC_2.15".as_ptr());
        (!sym.is_null()).then(|| core::mem::transmute::<*mut libc::c_void, PowFn>(sym))
    }
}

/// Not glibc on Linux: the fallback.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn resolve() -> Option<PowFn> {
    None
}

/// The routine [`pow`] calls: [`pow_first`] until the first call resolved it. One load and an
/// indirect call on the hot path, no branch.
static POW: AtomicPtr<()> = AtomicPtr::new(pow_first as *mut ());

/// 0: not resolved yet, 1: glibc's routine, 2: the fallback.
static RESOLVED: AtomicU8 = AtomicU8::new(0);

/// Resolves [`POW`] (racing first calls resolve the same pointer) and calls it.
#[cold]
#[inline(never)]
unsafe extern "C" fn pow_first(x: f64, y: f64) -> f64 {
    let (f, kind): (PowFn, u8) = match resolve() {
        Some(f) => (f, 1),
        None => (powf_fallback, 2),
    };
    RESOLVED.store(kind, Ordering::Relaxed);
    POW.store(f as *mut (), Ordering::Relaxed);
    // SAFETY: glibc's pow routine or `f64::powf`, both total functions of two doubles.
    unsafe { f(x, y) }
}

/// `x^y`, bit for bit `x.powf(y)` (see the [module docs](self)).
#[inline(always)]
pub fn pow(x: f64, y: f64) -> f64 {
    let f = POW.load(Ordering::Relaxed);
    // SAFETY: only ever a `PowFn`: `pow_first`, glibc's pow routine or `f64::powf`, total
    // functions of two doubles.
    unsafe { core::mem::transmute::<*mut (), PowFn>(f)(x, y) }
}

/// Whether [`pow`] calls glibc's routine directly (`true`) or falls back to `f64::powf`.
pub fn fast_pow_resolved() -> bool {
    if RESOLVED.load(Ordering::Relaxed) == 0 {
        pow(1.0, 1.0);
    }
    RESOLVED.load(Ordering::Relaxed) == 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::hint::black_box;

    /// `pow` and `powf` agree bit for bit; NaN results are compared as NaN (their payload is
    /// not part of Rust's float semantics).
    fn same(x: f64, y: f64) -> Result<(), TestCaseError> {
        let (ours, libm) = (pow(x, y), black_box(x).powf(black_box(y)));
        if libm.is_nan() {
            prop_assert!(ours.is_nan(), "pow({x:e}, {y:e}) = {ours:e}, powf NaN");
        } else {
            prop_assert_eq!(ours.to_bits(), libm.to_bits(), "pow({:e}, {:e})", x, y);
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(8192))]
        #[test]
        fn pow_is_powf_works(x in proptest::num::f64::ANY, y in proptest::num::f64::ANY) {
            same(x, y)?;
        }

        /// The exponents the laws use (PTESO 1/3 and 2/3, ESO mu1 = 0.5, sigma's gamma = 1.5,
        /// the formation's l - k), over the magnitudes their errors take.
        #[test]
        fn pow_is_powf_at_the_laws_exponents_works(
            x in -1e3f64..1e3,
            y in prop::sample::select(vec![1.0 / 3.0, 2.0 / 3.0, 0.5, 1.5, 2.0, 0.25, 0.75]),
        ) {
            same(x, y)?;
            same(x.abs(), y)?;
            same(x * 1e-9, y)?;
        }
    }

    #[test]
    fn pow_special_values_are_powf_works() {
        let v = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            0.5,
            2.0,
            -2.5,
        ];
        for &x in &v {
            for &y in &v {
                same(x, y).unwrap();
            }
        }
    }

    /// On glibc the direct routine is found: otherwise the step silently loses its speed-up.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn glibc_pow_routine_is_resolved_works() {
        assert!(
            fast_pow_resolved(),
            "__pow_finite@GLIBC_2.15 not found in libm.so.6: pow falls back to f64::powf"
        );
    }
}
