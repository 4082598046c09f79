//! The sparsity pattern of the transition's Jacobians `F_x`, `F_u`, stated
//! once from the structure of the closed form (docs/problem.md, section 4;
//! the chain in [`crate::transition`]).
//!
//! Rows and columns are the flat tangent and input orderings. With `D` a
//! dense 3 × 3 block, `I` a diagonal one, `×` the off-diagonal entries of a
//! 3 × 3 block (a cross product, `[a×]`) and `·` a zero block:
//!
//! ```text
//! F_x        p   θ   v   L   t   p_l  θ_l        F_u   τ  v_l  ω_l  λ_l  r_l  η̂_l
//! p'         I   ·   I   ·   ·   I    ·          p'    D  ·    ·    D    I    ·
//! θ'         D   D   D   D   ·   D    ·          θ'    D  ·    ·    D    D    D
//! v'         I   ·   I   ·   ·   I    ·          v'    D  ·    ·    D    I    ·
//! L'         ×   ·   ×   I   ·   ×    ·          L'    D  ·    ·    D    ×    I
//! t'         ·   ·   ·   ·   1   ·    ·          t'    1  ·    ·    ·    ·    ·
//! p_l'       ·   ·   ·   ·   ·   I    ·          p_l'  D  I    ·    ·    ·    ·
//! θ_l'       ·   ·   ·   ·   ·   ·    D          θ_l'  D  ·    D    ·    ·    ·
//! ```
//!
//! (end columns and rows of the same end; other ends' end blocks are zero).
//! Why: `p' = p + s₁ v + c₂ a₀` and `v' = C v + s₁ a₀` act per axis, with
//! `a₀ = λ̄² p − Σ λ_l² (p_l + r_l) + g`; the momentum `L' = L + m (Δv × r̄ +
//! τ η̄)` sees `p`, `v`, `p_l` and `r_l` through cross products, which have
//! no diagonal, and `η̂_l` through `τ m λ_l² I`; stiffnesses and the duration
//! move everything; the base rotation integrates a rate that depends on
//! every CoM, base and end-position coordinate and every input of the
//! contacts, but not on the time or the ends' orientations and velocities;
//! the ends integrate their own velocities. The pattern is the same at every point:
//! entries it keeps may vanish at some points (in flight `λ_l = 0` zeroes an
//! end's columns), entries it drops are zero everywhere.

use nalgebra::DMatrix;

use crate::layout::{Layout, input, tangent};

/// Which entries of `F_x` (`ndx × ndx`) and `F_u` (`ndx × nu`) can be non-zero.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JacobianPattern {
    /// `true` where `F_x` can be non-zero.
    pub fx: DMatrix<bool>,
    /// `true` where `F_u` can be non-zero.
    pub fu: DMatrix<bool>,
}

/// A 3 × 3 block's entries.
#[derive(Clone, Copy)]
enum Block {
    Dense,
    Diagonal,
    OffDiagonal,
}

/// Marks `rows × cols` entries at `(r, c)` of `m` by `block` (3 × 3) or all of them (`Dense`).
fn mark(m: &mut DMatrix<bool>, (r, c): (usize, usize), (rows, cols): (usize, usize), block: Block) {
    for i in 0..rows {
        for j in 0..cols {
            let keep = match block {
                Block::Dense => true,
                Block::Diagonal => i == j,
                Block::OffDiagonal => i != j,
            };
            if keep {
                m[(r + i, c + j)] = true;
            }
        }
    }
}

impl JacobianPattern {
    /// The pattern of the module docs for a model with `layout`'s ends.
    pub fn new(layout: Layout) -> Self {
        use Block::{Dense, Diagonal, OffDiagonal};
        let (ndx, nu) = (layout.ndx(), layout.nu());
        let (mut fx, mut fu) = (
            DMatrix::from_element(ndx, ndx, false),
            DMatrix::from_element(ndx, nu, false),
        );
        let (p, th, v, l, t) = (
            tangent::COM,
            tangent::BASE,
            tangent::COM_VELOCITY,
            tangent::ANGULAR_MOMENTUM,
            tangent::TIME,
        );
        let b3 = (3, 3);
        // Columns that reach the CoM rows as a₀ does (and through cross products in L').
        let per_axis = |m: &mut DMatrix<bool>, c: usize, rows_l: Block| {
            mark(m, (p, c), b3, Diagonal);
            mark(m, (th, c), b3, Dense);
            mark(m, (v, c), b3, Diagonal);
            mark(m, (l, c), b3, rows_l);
        };
        per_axis(&mut fx, p, OffDiagonal);
        per_axis(&mut fx, v, OffDiagonal);
        mark(&mut fx, (th, th), b3, Dense);
        mark(&mut fx, (th, l), b3, Dense);
        mark(&mut fx, (l, l), b3, Diagonal);
        fx[(t, t)] = true;
        // τ moves every row.
        mark(&mut fu, (0, input::DURATION), (ndx, 1), Dense);
        for e in 0..layout.n_ends {
            let (tx, iu) = (layout.tangent_end(e), layout.input_end(e));
            let (pe, qe) = (tx + tangent::END_POSITION, tx + tangent::END_ORIENTATION);
            per_axis(&mut fx, pe, OffDiagonal);
            mark(&mut fx, (pe, pe), b3, Diagonal);
            mark(&mut fx, (qe, qe), b3, Dense);
            mark(&mut fu, (p, iu + input::STIFFNESS), (12, 1), Dense);
            per_axis(&mut fu, iu + input::CMP_OFFSET, OffDiagonal);
            mark(&mut fu, (th, iu + input::MOMENT), b3, Dense);
            mark(&mut fu, (l, iu + input::MOMENT), b3, Diagonal);
            mark(&mut fu, (pe, iu + input::VELOCITY), b3, Diagonal);
            mark(&mut fu, (qe, iu + input::ANGULAR_VELOCITY), b3, Dense);
        }
        Self { fx, fu }
    }

    /// Entries of `F_x` and `F_u` the pattern keeps.
    pub fn nonzeros(&self) -> usize {
        self.fx.iter().chain(self.fu.iter()).filter(|&&b| b).count()
    }
}
