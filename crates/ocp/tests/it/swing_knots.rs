//! Guards: a swing's knots are found from the contact rows: lift-off at
//! the first knot after contact, touchdown at the next interval in contact;
//! a swing the rows do not see start or end (in the air from the first
//! interval, or to the last) has none, and neither has an end in contact.

use sbcd_ocp::ContactSequence;

#[test]
fn swings_span_from_lift_off_to_touchdown() {
    // End 0: contact, air, air, contact, air. End 1: air, contact, contact, contact, contact.
    let rows = vec![
        vec![Some(0), None],
        vec![None, Some(0)],
        vec![None, Some(0)],
        vec![Some(1), Some(0)],
        vec![None, Some(0)],
    ];
    let c = ContactSequence { rows };
    assert_eq!(c.swing_knots(0, 0), None);
    assert_eq!(c.swing_knots(1, 0), Some((1, 3)));
    assert_eq!(c.swing_knots(2, 0), Some((1, 3)));
    assert_eq!(c.swing_knots(3, 0), None);
    assert_eq!(c.swing_knots(4, 0), None, "no touchdown in the rows");
    assert_eq!(c.swing_knots(0, 1), None, "no lift-off in the rows");
    assert_eq!(c.swing_knots(2, 1), None);
}
