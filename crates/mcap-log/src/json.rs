//! A minimal streaming JSON writer into a reused byte buffer.
//!
//! Messages are written directly as text (no `serde_json::Value` trees), so a
//! logged iteration allocates nothing once the buffers have grown to size.
//! Not `#[derive(Serialize)]`: serde writes and escapes every key and
//! bracket separately, which makes the same scene message several times
//! slower to write.
//! Numbers go through `serde_json`'s formatter (shortest round-trip form,
//! in double or single precision); a
//! non-finite number is never written: the writers put `0` instead and
//! count it in [`JsonWriter::non_finite`].

use serde_json::ser::{CompactFormatter, Formatter};

/// Streaming JSON writer. Keys are trusted ASCII literals (no escaping);
/// free text goes through [`JsonWriter::string`], which escapes.
#[derive(Debug, Default)]
pub(crate) struct JsonWriter {
    /// The text written so far.
    pub buf: Vec<u8>,
    /// Per open container: whether the next element is its first.
    first: Vec<bool>,
    /// A key was just written: the next value needs no comma.
    after_key: bool,
    /// Non-finite numbers replaced by `0` since the last [`JsonWriter::clear`].
    pub non_finite: usize,
}

impl JsonWriter {
    /// Empties the buffer, keeping its capacity.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.first.clear();
        self.after_key = false;
        self.non_finite = 0;
    }

    fn value_prefix(&mut self) {
        if self.after_key {
            self.after_key = false;
        } else if let Some(first) = self.first.last_mut() {
            if !*first {
                self.buf.push(b',');
            }
            *first = false;
        }
    }

    /// Writes `"key":` (with a leading comma when needed).
    pub fn key(&mut self, key: &str) {
        if let Some(first) = self.first.last_mut() {
            if !*first {
                self.buf.push(b',');
            }
            *first = false;
        }
        self.buf.push(b'"');
        self.buf.extend_from_slice(key.as_bytes());
        self.buf.extend_from_slice(b"\":");
        self.after_key = true;
    }

    /// Opens an object.
    pub fn begin_object(&mut self) {
        self.value_prefix();
        self.buf.push(b'{');
        self.first.push(true);
    }

    /// Closes the innermost object.
    pub fn end_object(&mut self) {
        self.buf.push(b'}');
        self.first.pop();
    }

    /// Opens an array.
    pub fn begin_array(&mut self) {
        self.value_prefix();
        self.buf.push(b'[');
        self.first.push(true);
    }

    /// Closes the innermost array.
    pub fn end_array(&mut self) {
        self.buf.push(b']');
        self.first.pop();
    }

    /// Writes a finite number, or `0` (counted) for a non-finite one.
    pub fn num(&mut self, x: f64) {
        self.value_prefix();
        let x = if x.is_finite() {
            x
        } else {
            self.non_finite += 1;
            0.0
        };
        // Writing into a Vec cannot fail.
        let _ = CompactFormatter.write_f64(&mut self.buf, x);
    }

    /// Writes `x` in single precision (shortest form that reads back as the
    /// same `f32`, about 7 significant digits): half the text and time of
    /// full precision, for plotted arrays. Magnitudes outside `f32`'s normal
    /// range are written in full precision; non-finite as `0`, counted.
    pub fn num32(&mut self, x: f64) {
        self.value_prefix();
        if !x.is_finite() {
            self.non_finite += 1;
            self.buf.push(b'0');
            return;
        }
        let a = x.abs();
        if a == 0.0 {
            self.buf.push(b'0');
        } else if (1e-30..=1e30).contains(&a) {
            let _ = CompactFormatter.write_f32(&mut self.buf, x as f32);
        } else {
            let _ = CompactFormatter.write_f64(&mut self.buf, x);
        }
    }

    /// `"key": [x, …]` in single precision ([`JsonWriter::num32`]).
    pub fn field_nums32(&mut self, key: &str, values: impl IntoIterator<Item = f64>) {
        self.key(key);
        self.begin_array();
        for x in values {
            self.num32(x);
        }
        self.end_array();
    }

    /// Writes an unsigned integer.
    pub fn uint(&mut self, x: u64) {
        self.value_prefix();
        let _ = CompactFormatter.write_u64(&mut self.buf, x);
    }

    /// Writes a signed integer.
    pub fn int(&mut self, x: i64) {
        self.value_prefix();
        let _ = CompactFormatter.write_i64(&mut self.buf, x);
    }

    /// Writes an escaped string.
    pub fn string(&mut self, s: &str) {
        self.value_prefix();
        // Serialising a &str into a Vec cannot fail.
        let _ = serde_json::to_writer(&mut self.buf, s);
    }

    /// `"key": x`.
    pub fn field_num(&mut self, key: &str, x: f64) {
        self.key(key);
        self.num(x);
    }

    /// `"key": n`.
    pub fn field_uint(&mut self, key: &str, n: u64) {
        self.key(key);
        self.uint(n);
    }

    /// `"key": "s"`.
    pub fn field_str(&mut self, key: &str, s: &str) {
        self.key(key);
        self.string(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_nested_values_with_commas() {
        let mut w = JsonWriter::default();
        w.begin_object();
        w.field_num("a", 1.5);
        w.field_nums32("b", [1.0, f64::NAN, -2.0]);
        w.key("c");
        w.begin_array();
        w.end_array();
        w.key("d");
        w.begin_array();
        w.begin_object();
        w.field_str("s", "x\"y");
        w.end_object();
        w.uint(3);
        w.int(-1);
        w.end_array();
        w.end_object();
        let text = std::str::from_utf8(&w.buf).unwrap();
        assert_eq!(
            text,
            r#"{"a":1.5,"b":[1.0,0,-2.0],"c":[],"d":[{"s":"x\"y"},3,-1]}"#
        );
        assert_eq!(w.non_finite, 1);
        serde_json::from_str::<serde_json::Value>(text).unwrap();
    }
}
