//! JSON read strictly: an object that gives a key twice is refused.
//!
//! serde_json keeps the last of two equal keys without a word, so `{"gx": 1, "gx": 2}` would
//! read as `{"gx": 2}`. The contract refuses such input (a record in section 1, a calibration
//! file in section 2): [`parse`] reads JSON text into a [`Value`] as serde_json does, but stops
//! at the first repeated key, at any depth.

use serde::de::{self, Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Number, Value};

/// Parses JSON text, refusing repeated keys. The error is serde_json's: its category tells a
/// syntax error from a repeated key (`Category::Data`), its column where it is.
pub fn parse(text: &str) -> serde_json::Result<Value> {
    serde_json::from_str::<Strict>(text).map(|s| s.0)
}

/// The kind of a JSON value, for messages ("expected an object, found an array").
pub fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// The message of a serde_json error without its "at line 1 column 9" (a record is one line,
/// and its place is named by the caller), with the column said as a character position.
pub fn message(e: &serde_json::Error) -> String {
    let text = e.to_string();
    let what = text.split(" at line ").next().unwrap_or(&text);
    format!("{what} (character {})", e.column())
}

struct Strict(Value);

impl<'de> Deserialize<'de> for Strict {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(StrictVisitor).map(Strict)
    }
}

struct StrictVisitor;

impl<'de> Visitor<'de> for StrictVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut m = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let Strict(value) = map.next_value()?;
            if m.contains_key(&key) {
                return Err(de::Error::custom(format!("key \"{key}\" appears twice")));
            }
            m.insert(key, value);
        }
        Ok(Value::Object(m))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut v = Vec::new();
        while let Some(Strict(x)) = seq.next_element()? {
            v.push(x);
        }
        Ok(Value::Array(v))
    }

    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_bool<E>(self, b: bool) -> Result<Value, E> {
        Ok(Value::Bool(b))
    }

    fn visit_i64<E>(self, i: i64) -> Result<Value, E> {
        Ok(Value::Number(i.into()))
    }

    fn visit_u64<E>(self, u: u64) -> Result<Value, E> {
        Ok(Value::Number(u.into()))
    }

    fn visit_f64<E>(self, f: f64) -> Result<Value, E> {
        // serde_json hands over only finite numbers; a non-finite one reads as null, as
        // serde_json's own Value does.
        Ok(Number::from_f64(f).map_or(Value::Null, Value::Number))
    }

    fn visit_str<E>(self, s: &str) -> Result<Value, E> {
        Ok(Value::String(s.to_string()))
    }

    fn visit_string<E>(self, s: String) -> Result<Value, E> {
        Ok(Value::String(s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_serde_json_reads() {
        for text in [
            r#"{"t":0.5,"gx":-3,"gy":1e300,"ax":18446744073709551615,"axis":"z","n":null}"#,
            r#"[1,[2,{"a":true}],"x"]"#,
            "17",
            r#"{"matrix":[[1,0,0],[0,1,0],[0,0,1]],"accel":{"bias":[0.1,0.2,0.3]}}"#,
        ] {
            let want: Value = serde_json::from_str(text).unwrap();
            assert_eq!(parse(text).unwrap(), want, "{text}");
        }
    }

    #[test]
    fn a_key_twice_is_refused_at_any_depth() {
        for (text, key) in [
            (r#"{"t":0,"gx":1,"gx":2}"#, "gx"),
            (r#"{"accel":{"bias":[0,0,0],"bias":[1,1,1]}}"#, "bias"),
            (r#"[{"a":1},{"b":1,"b":2}]"#, "b"),
        ] {
            let e = parse(text).unwrap_err();
            assert_eq!(e.classify(), serde_json::error::Category::Data);
            assert!(
                message(&e).starts_with(&format!("key \"{key}\" appears twice (character ")),
                "{text}: {}",
                message(&e)
            );
        }
    }
}
