//! Lists and strings of bounded size while a file is parsed: a list longer
//! than its limit is refused at the entry past it, before the rest is read,
//! so that a 64 MiB file of two million phases (each a few bytes of text,
//! a few hundred in memory) costs no more than its text. Used through
//! `#[serde(deserialize_with = "…")]`, so the fields keep their plain types.

use std::fmt;
use std::marker::PhantomData;

use serde::de::{Deserialize, Deserializer, Error, SeqAccess, Visitor};

/// Most surfaces of a task or problem.
pub const MAX_SURFACES: usize = 1024;
/// Most vertices of a surface's extent.
pub const MAX_VERTICES: usize = 1024;
/// Most entries of a list with one per interval (`N`) or per knot (`N + 1`).
pub const MAX_KNOTS: usize = sbcd_ocp::MAX_INTERVALS + 1;
/// Most entries of a list with one per end.
pub const MAX_ENDS: usize = sbcd_ocp::MAX_ENDS;
/// Longest string literal of a file (bytes): names, paths and tags are short.
pub const MAX_STRING_BYTES: usize = 64 << 10;

/// A list of at most `MAX` entries.
pub struct Bounded<T, const MAX: usize>(pub Vec<T>);

impl<'de, T: Deserialize<'de>, const MAX: usize> Deserialize<'de> for Bounded<T, MAX> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct List<T, const MAX: usize>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>, const MAX: usize> Visitor<'de> for List<T, MAX> {
            type Value = Vec<T>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "a list of at most {MAX} entries")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<T>, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(MAX).min(1024));
                while let Some(entry) = seq.next_element()? {
                    if out.len() == MAX {
                        return Err(A::Error::custom(format!(
                            "more than {MAX} entries: the list is longer than its limit"
                        )));
                    }
                    out.push(entry);
                }
                Ok(out)
            }
        }
        deserializer
            .deserialize_seq(List::<T, MAX>(PhantomData))
            .map(Bounded)
    }
}

/// A `Vec<T>` of at most `MAX` entries.
pub fn vec<'de, D: Deserializer<'de>, T: Deserialize<'de>, const MAX: usize>(
    deserializer: D,
) -> Result<Vec<T>, D::Error> {
    Bounded::<T, MAX>::deserialize(deserializer).map(|b| b.0)
}

/// An `Option<Vec<T>>` of at most `MAX` entries.
pub fn option_vec<'de, D: Deserializer<'de>, T: Deserialize<'de>, const MAX: usize>(
    deserializer: D,
) -> Result<Option<Vec<T>>, D::Error> {
    Option::<Bounded<T, MAX>>::deserialize(deserializer).map(|o| o.map(|b| b.0))
}

/// A `Vec<Vec<T>>` of at most `OUTER` lists of at most `INNER` entries.
pub fn vec_of_vecs<
    'de,
    D: Deserializer<'de>,
    T: Deserialize<'de>,
    const OUTER: usize,
    const INNER: usize,
>(
    deserializer: D,
) -> Result<Vec<Vec<T>>, D::Error> {
    vec::<D, Bounded<T, INNER>, OUTER>(deserializer).map(|v| v.into_iter().map(|b| b.0).collect())
}

/// The line and column of the first string literal of `text` longer than
/// [`MAX_STRING_BYTES`], if any (a scan of the text, before it is parsed).
pub fn overlong_string(text: &str) -> Option<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'"' {
            let start = i;
            i += 1;
            while i < bytes.len() && bytes[i] != b'"' {
                i += if bytes[i] == b'\\' { 2 } else { 1 };
            }
            if i - start > MAX_STRING_BYTES {
                let line = 1 + bytes[..start].iter().filter(|&&b| b == b'\n').count();
                let column = start
                    - bytes[..start]
                        .iter()
                        .rposition(|&b| b == b'\n')
                        .map_or(0, |p| p + 1)
                    + 1;
                return Some((line, column));
            }
        }
        i += 1;
    }
    None
}
