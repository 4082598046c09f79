//! Register widths the column kernels sum in ([`Four`] or [`Eight`] lanes),
//! so that one kernel runs on either: each lane's arithmetic is the same on
//! both, eight lanes take half the instructions on AVX-512.

use super::Isa;

/// The width of the registers a kernel sums in: [`Four`] or [`Eight`]
/// lanes, each lane's arithmetic the same on either.
pub(super) trait Width {
    /// Lanes per register.
    const LANES: usize;
    /// The register on `I`.
    type Register<I: Isa>: Copy;
    /// Every lane `x`.
    fn splat<I: Isa>(isa: I, x: f64) -> Self::Register<I>;
    /// A register from `LANES` entries.
    fn load<I: Isa>(isa: I, x: &[f64]) -> Self::Register<I>;
    /// `a·b` per lane.
    fn mul<I: Isa>(isa: I, a: Self::Register<I>, b: Self::Register<I>) -> Self::Register<I>;
    /// `a + b` per lane.
    fn add<I: Isa>(isa: I, a: Self::Register<I>, b: Self::Register<I>) -> Self::Register<I>;
    /// `a − b` per lane.
    fn sub<I: Isa>(isa: I, a: Self::Register<I>, b: Self::Register<I>) -> Self::Register<I>;
    /// Writes the lanes into `LANES` entries.
    fn store<I: Isa>(isa: I, v: Self::Register<I>, out: &mut [f64]);
}

/// Four-lane registers ([`Isa::F4`]).
pub(super) struct Four;

/// Eight-lane registers ([`Isa::F8`]: one AVX-512 register, two AVX ones).
pub(super) struct Eight;

impl Width for Four {
    const LANES: usize = 4;
    type Register<I: Isa> = I::F4;
    #[inline(always)]
    fn splat<I: Isa>(isa: I, x: f64) -> I::F4 {
        isa.splat4(x)
    }
    #[inline(always)]
    fn load<I: Isa>(isa: I, x: &[f64]) -> I::F4 {
        isa.load4(x.as_chunks::<4>().0[0])
    }
    #[inline(always)]
    fn mul<I: Isa>(isa: I, a: I::F4, b: I::F4) -> I::F4 {
        isa.mul4(a, b)
    }
    #[inline(always)]
    fn add<I: Isa>(isa: I, a: I::F4, b: I::F4) -> I::F4 {
        isa.add4(a, b)
    }
    #[inline(always)]
    fn sub<I: Isa>(isa: I, a: I::F4, b: I::F4) -> I::F4 {
        isa.sub4(a, b)
    }
    #[inline(always)]
    fn store<I: Isa>(isa: I, v: I::F4, out: &mut [f64]) {
        out.as_chunks_mut::<4>().0[0] = isa.array4(v);
    }
}

impl Width for Eight {
    const LANES: usize = 8;
    type Register<I: Isa> = I::F8;
    #[inline(always)]
    fn splat<I: Isa>(isa: I, x: f64) -> I::F8 {
        isa.splat8(x)
    }
    #[inline(always)]
    fn load<I: Isa>(isa: I, x: &[f64]) -> I::F8 {
        isa.load8(x.as_chunks::<8>().0[0])
    }
    #[inline(always)]
    fn mul<I: Isa>(isa: I, a: I::F8, b: I::F8) -> I::F8 {
        isa.mul8(a, b)
    }
    #[inline(always)]
    fn add<I: Isa>(isa: I, a: I::F8, b: I::F8) -> I::F8 {
        isa.add8(a, b)
    }
    #[inline(always)]
    fn sub<I: Isa>(isa: I, a: I::F8, b: I::F8) -> I::F8 {
        isa.sub8(a, b)
    }
    #[inline(always)]
    fn store<I: Isa>(isa: I, v: I::F8, out: &mut [f64]) {
        out.as_chunks_mut::<8>().0[0] = isa.array8(v);
    }
}
