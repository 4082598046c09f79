//! The instruction sets the kernels are compiled for, and the choice of one
//! at run time.
//!
//! Every kernel is written once, generic over [`Isa`], and compiled three
//! times: for [`Portable`] (whatever the build targets: SSE2 on baseline
//! x86-64) and, on x86-64, inside functions compiled for x86-64-v3 (AVX2 and
//! FMA, [`Avx2`]) and x86-64-v4 (AVX-512, [`Avx512`]) through `pulp`'s safe
//! tokens, which exist only once the CPU is checked to have the features.
//! [`dispatch`] runs a kernel on the widest path the CPU has, detected once
//! and cached; the kernel and everything it calls must be
//! `#[inline(always)]`, so that it is compiled inside the target-feature
//! function.

#[cfg(target_arch = "x86_64")]
use core::arch::x86_64::{__m128d, __m256d, __m512d};
use std::sync::OnceLock;

#[cfg(target_arch = "x86_64")]
use pulp::x86::{V3, V4};

/// The vector operations of one instruction set, on two-, four- and
/// eight-lane vectors of doubles. `mul_add*` are fused (one rounding) on
/// the paths with FMA, a product then a sum on [`Portable`].
pub(crate) trait Isa: Copy {
    /// Rows of `C` per register block of `gemm_nn`, loaded as one
    /// contiguous slice of an `A` column in four-lane vectors: one of them
    /// (two SSE2 registers) on the portable path; two (one AVX register
    /// each) on AVX2, whose registers are twice as wide; four (two AVX-512
    /// registers, of which it has 32) on AVX-512.
    const BLOCK_ROWS: usize;
    /// Two lanes.
    type F2: Copy;
    /// Four lanes.
    type F4: Copy;
    /// Eight lanes.
    type F8: Copy;

    /// `acc + a·b`.
    fn mul_add(self, a: f64, b: f64, acc: f64) -> f64;

    /// A vector from its lanes.
    fn load2(self, x: [f64; 2]) -> Self::F2;
    /// Every lane `x`.
    fn splat2(self, x: f64) -> Self::F2;
    /// The lanes.
    fn array2(self, v: Self::F2) -> [f64; 2];
    /// `acc + a·b` per lane.
    fn mul_add2(self, a: Self::F2, b: Self::F2, acc: Self::F2) -> Self::F2;
    /// `a·b` per lane.
    fn mul2(self, a: Self::F2, b: Self::F2) -> Self::F2;
    /// `a + b` per lane.
    fn add2(self, a: Self::F2, b: Self::F2) -> Self::F2;

    /// A vector from its lanes.
    fn load4(self, x: [f64; 4]) -> Self::F4;
    /// Every lane `x`.
    fn splat4(self, x: f64) -> Self::F4;
    /// The lanes.
    fn array4(self, v: Self::F4) -> [f64; 4];
    /// `acc + a·b` per lane.
    fn mul_add4(self, a: Self::F4, b: Self::F4, acc: Self::F4) -> Self::F4;
    /// `a·b` per lane.
    fn mul4(self, a: Self::F4, b: Self::F4) -> Self::F4;
    /// `a + b` per lane.
    fn add4(self, a: Self::F4, b: Self::F4) -> Self::F4;
    /// `a − b` per lane.
    fn sub4(self, a: Self::F4, b: Self::F4) -> Self::F4;
    /// The transpose of the 4 × 4 block whose rows are the four vectors.
    fn transpose4(self, rows: [Self::F4; 4]) -> [Self::F4; 4];

    /// A vector from its lanes.
    fn load8(self, x: [f64; 8]) -> Self::F8;
    /// Every lane `x`.
    fn splat8(self, x: f64) -> Self::F8;
    /// The lanes.
    fn array8(self, v: Self::F8) -> [f64; 8];
    /// `acc + a·b` per lane.
    fn mul_add8(self, a: Self::F8, b: Self::F8, acc: Self::F8) -> Self::F8;
    /// `a·b` per lane.
    fn mul8(self, a: Self::F8, b: Self::F8) -> Self::F8;
    /// `a + b` per lane.
    fn add8(self, a: Self::F8, b: Self::F8) -> Self::F8;
}

/// Whatever the build targets (SSE2 on baseline x86-64), without fused
/// multiply-adds: a software one would be slow.
#[derive(Clone, Copy)]
pub(crate) struct Portable;

impl Isa for Portable {
    const BLOCK_ROWS: usize = 4;
    type F2 = wide::f64x2;
    type F4 = wide::f64x4;
    type F8 = wide::f64x8;

    #[inline(always)]
    fn mul_add(self, a: f64, b: f64, acc: f64) -> f64 {
        acc + a * b
    }

    #[inline(always)]
    fn load2(self, x: [f64; 2]) -> Self::F2 {
        wide::f64x2::new(x)
    }
    #[inline(always)]
    fn splat2(self, x: f64) -> Self::F2 {
        wide::f64x2::splat(x)
    }
    #[inline(always)]
    fn array2(self, v: Self::F2) -> [f64; 2] {
        v.to_array()
    }
    #[inline(always)]
    fn mul_add2(self, a: Self::F2, b: Self::F2, acc: Self::F2) -> Self::F2 {
        acc + a * b
    }
    #[inline(always)]
    fn mul2(self, a: Self::F2, b: Self::F2) -> Self::F2 {
        a * b
    }
    #[inline(always)]
    fn add2(self, a: Self::F2, b: Self::F2) -> Self::F2 {
        a + b
    }

    #[inline(always)]
    fn load4(self, x: [f64; 4]) -> Self::F4 {
        wide::f64x4::new(x)
    }
    #[inline(always)]
    fn splat4(self, x: f64) -> Self::F4 {
        wide::f64x4::splat(x)
    }
    #[inline(always)]
    fn array4(self, v: Self::F4) -> [f64; 4] {
        v.to_array()
    }
    #[inline(always)]
    fn mul_add4(self, a: Self::F4, b: Self::F4, acc: Self::F4) -> Self::F4 {
        acc + a * b
    }
    #[inline(always)]
    fn mul4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        a * b
    }
    #[inline(always)]
    fn add4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        a + b
    }
    #[inline(always)]
    fn sub4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        a - b
    }
    #[inline(always)]
    fn transpose4(self, rows: [Self::F4; 4]) -> [Self::F4; 4] {
        wide::f64x4::transpose(rows)
    }

    #[inline(always)]
    fn load8(self, x: [f64; 8]) -> Self::F8 {
        wide::f64x8::new(x)
    }
    #[inline(always)]
    fn splat8(self, x: f64) -> Self::F8 {
        wide::f64x8::splat(x)
    }
    #[inline(always)]
    fn array8(self, v: Self::F8) -> [f64; 8] {
        v.to_array()
    }
    #[inline(always)]
    fn mul_add8(self, a: Self::F8, b: Self::F8, acc: Self::F8) -> Self::F8 {
        acc + a * b
    }
    #[inline(always)]
    fn mul8(self, a: Self::F8, b: Self::F8) -> Self::F8 {
        a * b
    }
    #[inline(always)]
    fn add8(self, a: Self::F8, b: Self::F8) -> Self::F8 {
        a + b
    }
}

/// x86-64-v3: AVX2 and FMA, four lanes per register, 16 registers; eight
/// lanes run as two registers.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Avx2(pub(crate) V3);

#[cfg(target_arch = "x86_64")]
impl Isa for Avx2 {
    const BLOCK_ROWS: usize = 8;
    type F2 = __m128d;
    type F4 = __m256d;
    type F8 = [__m256d; 2];

    #[inline(always)]
    fn mul_add(self, a: f64, b: f64, acc: f64) -> f64 {
        // Compiled inside the FMA context: one `vfmadd`.
        a.mul_add(b, acc)
    }

    #[inline(always)]
    fn load2(self, x: [f64; 2]) -> Self::F2 {
        pulp::cast(x)
    }
    #[inline(always)]
    fn splat2(self, x: f64) -> Self::F2 {
        self.0.sse2._mm_set1_pd(x)
    }
    #[inline(always)]
    fn array2(self, v: Self::F2) -> [f64; 2] {
        pulp::cast(v)
    }
    #[inline(always)]
    fn mul_add2(self, a: Self::F2, b: Self::F2, acc: Self::F2) -> Self::F2 {
        self.0.fma._mm_fmadd_pd(a, b, acc)
    }
    #[inline(always)]
    fn mul2(self, a: Self::F2, b: Self::F2) -> Self::F2 {
        self.0.sse2._mm_mul_pd(a, b)
    }
    #[inline(always)]
    fn add2(self, a: Self::F2, b: Self::F2) -> Self::F2 {
        self.0.sse2._mm_add_pd(a, b)
    }

    #[inline(always)]
    fn load4(self, x: [f64; 4]) -> Self::F4 {
        pulp::cast(x)
    }
    #[inline(always)]
    fn splat4(self, x: f64) -> Self::F4 {
        self.0.avx._mm256_set1_pd(x)
    }
    #[inline(always)]
    fn array4(self, v: Self::F4) -> [f64; 4] {
        pulp::cast(v)
    }
    #[inline(always)]
    fn mul_add4(self, a: Self::F4, b: Self::F4, acc: Self::F4) -> Self::F4 {
        self.0.fma._mm256_fmadd_pd(a, b, acc)
    }
    #[inline(always)]
    fn mul4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        self.0.avx._mm256_mul_pd(a, b)
    }
    #[inline(always)]
    fn add4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        self.0.avx._mm256_add_pd(a, b)
    }
    #[inline(always)]
    fn sub4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        self.0.avx._mm256_sub_pd(a, b)
    }
    #[inline(always)]
    fn transpose4(self, [r0, r1, r2, r3]: [Self::F4; 4]) -> [Self::F4; 4] {
        let avx = self.0.avx;
        // Pairs within each 128-bit half, then the halves swapped across.
        let (t0, t1) = (
            avx._mm256_unpacklo_pd(r0, r1),
            avx._mm256_unpackhi_pd(r0, r1),
        );
        let (t2, t3) = (
            avx._mm256_unpacklo_pd(r2, r3),
            avx._mm256_unpackhi_pd(r2, r3),
        );
        [
            avx._mm256_permute2f128_pd::<0x20>(t0, t2),
            avx._mm256_permute2f128_pd::<0x20>(t1, t3),
            avx._mm256_permute2f128_pd::<0x31>(t0, t2),
            avx._mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    }

    #[inline(always)]
    fn load8(self, x: [f64; 8]) -> Self::F8 {
        pulp::cast(x)
    }
    #[inline(always)]
    fn splat8(self, x: f64) -> Self::F8 {
        [self.splat4(x); 2]
    }
    #[inline(always)]
    fn array8(self, v: Self::F8) -> [f64; 8] {
        pulp::cast(v)
    }
    #[inline(always)]
    fn mul_add8(self, a: Self::F8, b: Self::F8, acc: Self::F8) -> Self::F8 {
        [
            self.mul_add4(a[0], b[0], acc[0]),
            self.mul_add4(a[1], b[1], acc[1]),
        ]
    }
    #[inline(always)]
    fn mul8(self, a: Self::F8, b: Self::F8) -> Self::F8 {
        [self.mul4(a[0], b[0]), self.mul4(a[1], b[1])]
    }
    #[inline(always)]
    fn add8(self, a: Self::F8, b: Self::F8) -> Self::F8 {
        [self.add4(a[0], b[0]), self.add4(a[1], b[1])]
    }
}

/// x86-64-v4: AVX-512, eight lanes per register, 32 registers; fewer
/// lanes run as [`Avx2`] does.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Avx512(pub(crate) V4);

#[cfg(target_arch = "x86_64")]
impl Avx512 {
    /// The AVX2 path on the same CPU (AVX-512 implies it).
    #[inline(always)]
    fn avx2(self) -> Avx2 {
        Avx2(*self.0)
    }
}

#[cfg(target_arch = "x86_64")]
impl Isa for Avx512 {
    const BLOCK_ROWS: usize = 16;
    type F2 = __m128d;
    type F4 = __m256d;
    type F8 = __m512d;

    #[inline(always)]
    fn mul_add(self, a: f64, b: f64, acc: f64) -> f64 {
        a.mul_add(b, acc)
    }

    #[inline(always)]
    fn load2(self, x: [f64; 2]) -> Self::F2 {
        pulp::cast(x)
    }
    #[inline(always)]
    fn splat2(self, x: f64) -> Self::F2 {
        self.avx2().splat2(x)
    }
    #[inline(always)]
    fn array2(self, v: Self::F2) -> [f64; 2] {
        pulp::cast(v)
    }
    #[inline(always)]
    fn mul_add2(self, a: Self::F2, b: Self::F2, acc: Self::F2) -> Self::F2 {
        self.avx2().mul_add2(a, b, acc)
    }
    #[inline(always)]
    fn mul2(self, a: Self::F2, b: Self::F2) -> Self::F2 {
        self.avx2().mul2(a, b)
    }
    #[inline(always)]
    fn add2(self, a: Self::F2, b: Self::F2) -> Self::F2 {
        self.avx2().add2(a, b)
    }

    #[inline(always)]
    fn load4(self, x: [f64; 4]) -> Self::F4 {
        pulp::cast(x)
    }
    #[inline(always)]
    fn splat4(self, x: f64) -> Self::F4 {
        self.avx2().splat4(x)
    }
    #[inline(always)]
    fn array4(self, v: Self::F4) -> [f64; 4] {
        pulp::cast(v)
    }
    #[inline(always)]
    fn mul_add4(self, a: Self::F4, b: Self::F4, acc: Self::F4) -> Self::F4 {
        self.avx2().mul_add4(a, b, acc)
    }
    #[inline(always)]
    fn mul4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        self.avx2().mul4(a, b)
    }
    #[inline(always)]
    fn add4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        self.avx2().add4(a, b)
    }
    #[inline(always)]
    fn sub4(self, a: Self::F4, b: Self::F4) -> Self::F4 {
        self.avx2().sub4(a, b)
    }
    #[inline(always)]
    fn transpose4(self, rows: [Self::F4; 4]) -> [Self::F4; 4] {
        self.avx2().transpose4(rows)
    }

    #[inline(always)]
    fn load8(self, x: [f64; 8]) -> Self::F8 {
        pulp::cast(x)
    }
    #[inline(always)]
    fn splat8(self, x: f64) -> Self::F8 {
        self.0.avx512f._mm512_set1_pd(x)
    }
    #[inline(always)]
    fn array8(self, v: Self::F8) -> [f64; 8] {
        pulp::cast(v)
    }
    #[inline(always)]
    fn mul_add8(self, a: Self::F8, b: Self::F8, acc: Self::F8) -> Self::F8 {
        self.0.avx512f._mm512_fmadd_pd(a, b, acc)
    }
    #[inline(always)]
    fn mul8(self, a: Self::F8, b: Self::F8) -> Self::F8 {
        self.0.avx512f._mm512_mul_pd(a, b)
    }
    #[inline(always)]
    fn add8(self, a: Self::F8, b: Self::F8) -> Self::F8 {
        self.0.avx512f._mm512_add_pd(a, b)
    }
}

/// The instruction set the kernels run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelPath {
    /// What the build targets (SSE2 on baseline x86-64), without fused
    /// multiply-adds: results differ from the other paths in the last bits.
    Portable,
    /// AVX2 and FMA (x86-64-v3): 8 × 4 register blocks.
    Avx2,
    /// AVX-512 (x86-64-v4): 16 × 4 register blocks; the same bits as
    /// [`KernelPath::Avx2`] (the same fused operations in the same order).
    Avx512,
}

impl KernelPath {
    /// The name `sbcd bench` prints.
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Portable => "portable",
            KernelPath::Avx2 => "avx2+fma",
            KernelPath::Avx512 => "avx512",
        }
    }

    /// The paths this CPU can run, narrowest first.
    pub fn available() -> Vec<KernelPath> {
        let mut paths = vec![KernelPath::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if V3::try_new().is_some() {
                paths.push(KernelPath::Avx2);
            }
            if V4::try_new().is_some() {
                paths.push(KernelPath::Avx512);
            }
        }
        paths
    }

    /// The path the kernels run on for the rest of the process: the widest
    /// this CPU has, detected on the first call, unless
    /// [`KernelPath::select`] chose another before.
    pub fn detected() -> KernelPath {
        *CHOSEN.get_or_init(|| *Self::available().last().expect("Portable is always there"))
    }

    /// Makes the kernels run on `path` for the rest of the process (a
    /// narrower path than the CPU's widest, e.g. to time AVX2 on an AVX-512
    /// CPU, or the portable path's bits). Must come before the first
    /// kernel runs; fails if the CPU lacks `path` or another path is
    /// already in use.
    pub fn select(path: KernelPath) -> Result<(), KernelPathError> {
        if !Self::available().contains(&path) {
            return Err(KernelPathError::Unavailable(path));
        }
        match *CHOSEN.get_or_init(|| path) {
            chosen if chosen == path => Ok(()),
            chosen => Err(KernelPathError::AlreadyChosen(chosen)),
        }
    }
}

/// The path chosen for this process (see [`KernelPath::detected`]).
static CHOSEN: OnceLock<KernelPath> = OnceLock::new();

/// Why [`KernelPath::select`] failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum KernelPathError {
    /// This CPU cannot run the path.
    #[error("this CPU cannot run the {} kernels (it has: {})", .0.name(), available_names())]
    Unavailable(KernelPath),
    /// The kernels already run on another path.
    #[error("the kernels already run on the {} path", .0.name())]
    AlreadyChosen(KernelPath),
}

/// The names of the paths this CPU has, comma-separated.
fn available_names() -> String {
    let names: Vec<&str> = KernelPath::available().iter().map(|p| p.name()).collect();
    names.join(", ")
}

/// The path the kernels take: [`KernelPath::detected`], or in tests the one
/// [`with_path`] set for this thread.
fn current() -> KernelPath {
    #[cfg(test)]
    if let Some(path) = FORCED.with(std::cell::Cell::get) {
        return path;
    }
    KernelPath::detected()
}

#[cfg(test)]
thread_local! {
    static FORCED: std::cell::Cell<Option<KernelPath>> = const { std::cell::Cell::new(None) };
}

/// Runs `f` with the kernels of this thread on `path` (which the CPU must
/// have), for tests of every path.
#[cfg(test)]
pub(crate) fn with_path<R>(path: KernelPath, f: impl FnOnce() -> R) -> R {
    FORCED.with(|forced| forced.set(Some(path)));
    let out = f();
    FORCED.with(|forced| forced.set(None));
    out
}

/// A kernel call with its arguments, to run on one [`Isa`]: `run` must be
/// `#[inline(always)]`, as everything it calls.
pub(crate) trait Kernel {
    /// What the kernel returns.
    type Output;
    /// Runs the kernel on `isa`.
    fn run<I: Isa>(self, isa: I) -> Self::Output;
}

/// A kernel bound to its path, for `pulp`'s target-feature call.
#[cfg(target_arch = "x86_64")]
struct OnPath<K, I>(K, I);

#[cfg(target_arch = "x86_64")]
impl<K: Kernel, I: Isa> pulp::NullaryFnOnce for OnPath<K, I> {
    type Output = K::Output;
    #[inline(always)]
    fn call(self) -> K::Output {
        self.0.run(self.1)
    }
}

/// Runs `kernel` on the current path (see [`current`]).
#[inline]
pub(crate) fn dispatch<K: Kernel>(kernel: K) -> K::Output {
    run_on(current(), kernel)
}

/// Runs `kernel` on `path`, which the CPU must have (see
/// [`KernelPath::available`]; panics otherwise).
#[inline]
pub(crate) fn run_on<K: Kernel>(path: KernelPath, kernel: K) -> K::Output {
    match path {
        #[cfg(target_arch = "x86_64")]
        KernelPath::Avx512 => {
            let v4 = V4::try_new().expect("the CPU has AVX-512");
            v4.vectorize(OnPath(kernel, Avx512(v4)))
        }
        #[cfg(target_arch = "x86_64")]
        KernelPath::Avx2 => {
            let v3 = V3::try_new().expect("the CPU has AVX2 and FMA");
            v3.vectorize(OnPath(kernel, Avx2(v3)))
        }
        _ => kernel.run(Portable),
    }
}

/// Defines each listed function as a dispatched call of its generic
/// version (the same name with `_on`, taking the [`Isa`] first): the
/// arguments go into a [`Kernel`] and through [`dispatch`].
macro_rules! dispatched {
    ($(
        $(#[$attr:meta])*
        $vis:vis fn $name:ident<$lt:lifetime>($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?
            => $generic:ident;
    )*) => {$(
        $(#[$attr])*
        $vis fn $name<$lt>($($arg: $ty),*) $(-> $ret)? {
            struct Call<$lt> { $($arg: $ty),* }
            impl<$lt> $crate::dense::isa::Kernel for Call<$lt> {
                type Output = dispatched!(@output $($ret)?);
                #[inline(always)]
                fn run<I: $crate::dense::isa::Isa>(self, isa: I) -> Self::Output {
                    let Call { $($arg),* } = self;
                    $generic(isa, $($arg),*)
                }
            }
            $crate::dense::isa::dispatch(Call { $($arg),* })
        }
    )*};
    (@output) => { () };
    (@output $ret:ty) => { $ret };
}
pub(crate) use dispatched;
