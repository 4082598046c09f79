//! Exp and Log are inverse (near 0, near π, everywhere in between), and the
//! left/right Jacobians and their inverses satisfy their defining first-order
//! relations (checked by finite differences) and invert each other.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_model::so3::*;

fn random_axis(rng: &mut StdRng) -> Vector3<f64> {
    let v = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    v / v.norm()
}

#[test]
fn exp_log_roundtrip_near_zero_and_pi() {
    let mut rng = StdRng::seed_from_u64(1);
    let angles = [
        0.0,
        1e-300,
        1e-12,
        1e-7,
        1e-5,
        1e-3,
        0.01,
        0.5,
        1.0,
        2.0,
        3.0,
        std::f64::consts::PI - 1e-6,
        std::f64::consts::PI - 1e-12,
    ];
    for _ in 0..200 {
        let axis = random_axis(&mut rng);
        for &a in &angles {
            let theta = axis * a;
            let back = log(&exp(&theta));
            assert!(
                (back - theta).norm() <= 1e-13 * a.max(1e-300) + 1e-15,
                "angle {a}: {back} vs {theta}"
            );
            // Agrees with nalgebra's axis-angle construction.
            let q = UnitQuaternion::from_scaled_axis(theta);
            assert!(q.angle_to(&exp(&theta)) <= 1e-12);
        }
        // Exactly π: Log returns a vector of length π along ±axis.
        let back = log(&exp(&(axis * std::f64::consts::PI)));
        assert!((back.norm() - std::f64::consts::PI).abs() < 1e-12);
        assert!(back.normalize().cross(&axis).norm() < 1e-7);
        // q and −q are the same rotation.
        let q = exp(&(axis * 2.5));
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!((log(&q) - log(&neg)).norm() < 1e-14);
    }
}

#[test]
fn jacobians_satisfy_their_definitions() {
    let mut rng = StdRng::seed_from_u64(2);
    let h = 1e-6;
    for _ in 0..300 {
        let a = [1e-9, 1e-4, 0.009, 0.011, 0.3, 1.5, 3.0][rng.random_range(0..7)];
        let theta = random_axis(&mut rng) * a;
        let (jl, jr) = (left_jacobian(&theta), right_jacobian(&theta));
        let (jli, jri) = (
            left_jacobian_inverse(&theta),
            right_jacobian_inverse(&theta),
        );
        let eye = Matrix3::identity();
        assert!((jl * jli - eye).amax() < 1e-12 && (jr * jri - eye).amax() < 1e-12);
        // J_l = R J_r.
        assert!((jl - rotation_matrix(&exp(&theta)) * jr).amax() < 1e-12);
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            // Exp(θ + δ) ≈ Exp(J_l δ) Exp(θ): central difference of Log(Exp(θ+δ) Exp(θ)⁻¹).
            let fd_l = (log(&(exp(&(theta + d)) * exp(&theta).inverse()))
                - log(&(exp(&(theta - d)) * exp(&theta).inverse())))
                / (2.0 * h);
            assert!((fd_l - jl.column(k)).amax() < 1e-8, "J_l at |θ| = {a}");
            let fd_r = (log(&(exp(&theta).inverse() * exp(&(theta + d))))
                - log(&(exp(&theta).inverse() * exp(&(theta - d)))))
                / (2.0 * h);
            assert!((fd_r - jr.column(k)).amax() < 1e-8, "J_r at |θ| = {a}");
            // Log(Exp(δ) Exp(θ)) ≈ θ + J_l⁻¹ δ.
            let fd_li =
                (log(&(exp(&d) * exp(&theta))) - log(&(exp(&(-d)) * exp(&theta)))) / (2.0 * h);
            assert!((fd_li - jli.column(k)).amax() < 1e-7, "J_l⁻¹ at |θ| = {a}");
        }
        // The orientation error helper: e = q ⊖ q_ref and ∂e/∂(left δ on q) = J_l⁻¹(e).
        let q_ref = exp(&(random_axis(&mut rng) * 0.7));
        let q = exp(&theta) * q_ref;
        let (e, j) = orientation_error(&q, &q_ref);
        assert!((e - theta).norm() < 1e-12);
        assert!((j - jli).amax() < 1e-12);
        assert!(
            (skew(&theta) * Vector3::new(1.0, 2.0, 3.0)
                - theta.cross(&Vector3::new(1.0, 2.0, 3.0)))
            .norm()
                < 1e-15
        );
    }
}
