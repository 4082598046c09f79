//! Small dense kernels on column-major slices that never allocate.
//!
//! nalgebra's `gemm` hands dynamic matrices larger than 5 × 5 to
//! `matrixmultiply`, which allocates a packing buffer on every call, and its
//! `gemm_tr` runs one unblocked dot product per entry. The backward pass
//! needs allocation-free products of 10…60-sized matrices, so these kernels
//! are written here.
//!
//! - [`gemm_nn`], the backward pass's kernel: `C = A B` as register-blocked
//!   outer products (blocks of 4 × 4 entries of `C` on the portable path,
//!   8 × 4 on AVX2, 16 × 4 on AVX-512; per step `p`, one column slice of `A`
//!   times four entries of `B`, each broadcast from memory: a load, no
//!   shuffle; a packed copy of broadcast `B` entries, which the compiler
//!   vectorised into scatters, took half the kernel's time at the walk's
//!   sizes). Rows left over past the last full block run as one more full
//!   block overlapping it, which stores only its new rows. `Aᵀ B` runs on
//!   an explicit transpose of `A` (an n² copy against an n³ product).
//! - [`gemm_tn`]: `C = Aᵀ B` as dot products with independent accumulators,
//!   blocked 2 × 2; for the barrier terms and tiny backward passes.
//! - [`syrk_lower_panels`]: the lower triangle of `A diag(σ) Aᵀ` over a
//!   long inner dimension (a knot's constraint rows), from operands the
//!   caller packs in panels of 8 rows; for the barrier curvature of knots
//!   with many rows.
//! - [`gemm_sparse_right`] (the products with a sparse `F`),
//!   [`cholesky_panel`] and [`negated_right_solve`] add their terms to a column
//!   block held in registers and store it once (left-looking, for the
//!   factorisation); term by term in memory, each store and reload of the
//!   same entries made the next term wait. Their leftover rows run as one
//!   more block overlapping the last (both compute the same values).
//!   [`gemm_sparse_right`]'s blocks are eight-lane registers (one AVX-512
//!   register, two AVX ones), two blocks per sweep over a column's entries.
//! - [`prefetch`]: one cache-line hint per 64 bytes of a block that a
//!   pass walking the horizon reads at its next knot (a no-op off x86-64).
//!
//! Every kernel is written once, generic over the instruction set
//! ([`isa::Isa`]: vector widths, the height of `gemm_nn`'s register
//! blocks, fused or separate multiply-adds), and compiled for each path of
//! [`KernelPath`]: portable (what the build targets, SSE2 on baseline
//! x86-64, a product then a sum), AVX2 with FMA (x86-64-v3, 8 × 4 blocks)
//! and AVX-512 (x86-64-v4, 16 × 4 blocks). Each call runs on the widest
//! path the CPU has, detected once at run time and cached
//! ([`KernelPath::detected`]), through `pulp`'s safe target-feature calls
//! (no `unsafe` here): a binary built for baseline x86-64 runs the AVX
//! kernels where the CPU has them. Every kernel computes in an order fixed
//! by the sizes alone, so results are bitwise reproducible on one path;
//! the AVX2 and AVX-512 paths give the same bits as each other (the same
//! fused operations in the same order: the block height does not change
//! how an entry is summed), the portable path differs from them in the
//! last bits (no fusing). [`gemm_nn`] sums each entry from zero with `p`
//! increasing, by fused multiply-adds where the path has FMA, on every
//! block shape, so its results do not depend on the block taken;
//! [`gemm_tn`]'s 2 × 2 blocks and its leftover rows sum their lanes in
//! different orders.

mod gemm;
mod isa;
mod prefetch;
mod sparse;
#[cfg(test)]
mod tests;
mod triangular;
mod vector;

pub(crate) use gemm::*;
use isa::dispatched;
pub(crate) use isa::{Isa, Kernel, run_on};
pub use isa::{KernelPath, KernelPathError};
pub use prefetch::prefetch;
pub(crate) use prefetch::prefetch_start;
pub(crate) use sparse::*;
pub(crate) use triangular::*;
pub(crate) use vector::*;

/// Lanes per accumulator of the dot products (one AVX register; two SSE2
/// ones on the portable path): fixed, so that the AVX paths sum alike.
const LANES: usize = 4;

/// `[f(0), f(1), …]`, as `std::array::from_fn` but always inlined: that one
/// was left out of line in the large dispatched kernels, where the lengths
/// of the slices it built went unknown and every index in the loops after
/// it kept its bounds check (a quarter of `gemm_nn`'s time).
#[inline(always)]
pub(super) fn array_of<T: Copy, const N: usize>(init: T, mut f: impl FnMut(usize) -> T) -> [T; N] {
    let mut out = [init; N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = f(i);
    }
    out
}

/// `c = beta·c + alpha·v`, the store of every kernel; with `beta == 0` the
/// old `c` is not read (it may hold garbage such as NaN).
#[inline(always)]
pub(super) fn store(c: &mut f64, alpha: f64, beta: f64, v: f64) {
    *c = if beta == 0.0 {
        alpha * v
    } else {
        beta * *c + alpha * v
    };
}
