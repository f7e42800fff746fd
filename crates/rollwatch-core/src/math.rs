//! The float functions the core needs beyond `core`'s. With `std` they are std's own (every
//! result the same to the bit as before the core was `no_std`-able); without it `libm`'s,
//! through num-traits' `Float`, which a module that calls `sin`, `sqrt`, `powf` and the
//! like brings into scope with `#[cfg(not(any(test, feature = "std")))] use
//! crate::math::Float as _;` (where std is linked, its inherent methods are there and the
//! import is not).

#[cfg(not(any(test, feature = "std")))]
pub use num_traits::Float;

/// `x mod m` in [0, |m|): std's `f64::rem_euclid`, the same expression, for `no_std` too.
pub fn rem_euclid(x: f64, m: f64) -> f64 {
    let r = x % m;
    if r < 0.0 { r + m.abs() } else { r }
}
