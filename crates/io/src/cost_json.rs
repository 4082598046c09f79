//! The solution file's `cost` object, written and read through the table
//! of cost parts ([`CostPart`]): `{"total", then every part by name}`.

use std::fmt;

use serde::de::{self, MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserializer, Serializer};

use sbcd_ocp::{CostBreakdown, CostPart};

/// Writes `cost` as `{"total": J, "<part>": value, …}` in table order.
pub fn serialize<S: Serializer>(cost: &CostBreakdown, s: S) -> Result<S::Ok, S::Error> {
    let mut map = s.serialize_map(Some(CostPart::FILE_FIELDS.len()))?;
    map.serialize_entry("total", &cost.total)?;
    for (part, value) in cost.parts() {
        map.serialize_entry(part.name(), &value)?;
    }
    map.end()
}

/// Reads a `cost` object: every field of [`CostPart::FILE_FIELDS`] once,
/// no other.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<CostBreakdown, D::Error> {
    d.deserialize_map(CostVisitor)
}

struct CostVisitor;

impl<'de> Visitor<'de> for CostVisitor {
    type Value = CostBreakdown;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a cost object with fields {:?}", CostPart::FILE_FIELDS)
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<CostBreakdown, A::Error> {
        let mut values = [None; CostPart::FILE_FIELDS.len()];
        while let Some(key) = map.next_key::<String>()? {
            let Some(i) = CostPart::FILE_FIELDS.iter().position(|f| *f == key) else {
                return Err(de::Error::unknown_field(&key, &CostPart::FILE_FIELDS));
            };
            if values[i].is_some() {
                return Err(de::Error::duplicate_field(CostPart::FILE_FIELDS[i]));
            }
            values[i] = Some(map.next_value::<f64>()?);
        }
        let mut read = [0.0; CostPart::FILE_FIELDS.len()];
        for (i, value) in values.into_iter().enumerate() {
            read[i] = value.ok_or_else(|| de::Error::missing_field(CostPart::FILE_FIELDS[i]))?;
        }
        let mut parts = [0.0; CostPart::ALL.len()];
        parts.copy_from_slice(&read[1..]);
        Ok(CostBreakdown::new(read[0], parts))
    }
}
