//! `jacobians` after `step` (reusing the cached forward pass), on fresh
//! scratch, and `step_with_jacobians` give bitwise the same F_x, F_u; a
//! `jacobians` call at a different point after `step` is not served stale
//! values; results do not depend on which scratch object is used.

use nalgebra::DMatrix;
use sbcd_model::Sbcd;
use sbcd_model::check::TransitionSampler;

fn bits(m: &DMatrix<f64>) -> Vec<u64> {
    m.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn cached_and_fresh_jacobians_agree() {
    let mut sampler = TransitionSampler::new(77, 2);
    let samples: Vec<_> = (0..200).map(|_| sampler.next_sample()).collect();
    for pair in samples.windows(2) {
        let (s, other) = (&pair[0], &pair[1]);
        let model = Sbcd::new(s.robot, s.params, 2).unwrap();
        let layout = model.layout();
        let z = |c| DMatrix::<f64>::zeros(layout.ndx(), c);
        let (mut fx1, mut fu1, mut fx2, mut fu2, mut fx3, mut fu3) =
            (z(25), z(27), z(25), z(27), z(25), z(27));
        let mut x_next = vec![0.0; layout.nx()];
        let mut x_next2 = vec![0.0; layout.nx()];

        let mut data = model.create_data();
        model.step(&s.x, &s.u, &mut data, &mut x_next);
        model.jacobians(&s.x, &s.u, &mut data, &mut fx1, &mut fu1);

        let mut fresh = model.create_data();
        model.jacobians(&s.x, &s.u, &mut fresh, &mut fx2, &mut fu2);

        let mut fused = model.create_data();
        model.step_with_jacobians(&s.x, &s.u, &mut fused, &mut x_next2, &mut fx3, &mut fu3);

        assert_eq!(bits(&fx1), bits(&fx2));
        assert_eq!(bits(&fu1), bits(&fu2));
        assert_eq!(bits(&fx1), bits(&fx3));
        assert_eq!(bits(&fu1), bits(&fu3));
        let b = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(b(&x_next), b(&x_next2));

        // Step at another point, then ask for the first point's Jacobians.
        let mut stale = model.create_data();
        model.step(&other.x, &other.u, &mut stale, &mut x_next);
        model.jacobians(&s.x, &s.u, &mut stale, &mut fx2, &mut fu2);
        assert_eq!(bits(&fx1), bits(&fx2));
        assert_eq!(bits(&fu1), bits(&fu2));
    }
}
