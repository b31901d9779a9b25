//! Structs read from JSON objects only.
//!
//! Serde's derived `Deserialize` also takes a struct from an array of its
//! fields in order, so `[camera, hand, glove, frames]` would pass for a
//! sequence and `[0.5, []]` for a frame: shapes the contract does not have
//! and no client means. [`MapOnly`] turns that off for one value without a
//! copy. Hand-written because serde has no switch for it and going through
//! `serde_json::Value` would copy every frame.

use std::fmt;

use serde::de::{Deserialize, Deserializer, MapAccess, Visitor};

/// A deserializer that reads structs from maps only; everything else as
/// the one it wraps.
pub struct MapOnly<D>(pub D);

/// A visitor that accepts only a map and hands it to the one it wraps.
struct MapVisitor<V>(V);

impl<'de, V: Visitor<'de>> Visitor<'de> for MapVisitor<V> {
    type Value = V::Value;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON object")
    }

    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
        self.0.visit_map(map)
    }
}

macro_rules! forward {
    ($($method:ident)*) => {$(
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, D::Error> {
            self.0.$method(visitor)
        }
    )*};
}

macro_rules! forward_named {
    ($($method:ident)*) => {$(
        fn $method<V: Visitor<'de>>(self, name: &'static str, visitor: V) -> Result<V::Value, D::Error> {
            self.0.$method(name, visitor)
        }
    )*};
}

impl<'de, D: Deserializer<'de>> Deserializer<'de> for MapOnly<D> {
    type Error = D::Error;

    forward! {
        deserialize_any deserialize_bool deserialize_i8 deserialize_i16 deserialize_i32
        deserialize_i64 deserialize_i128 deserialize_u8 deserialize_u16 deserialize_u32
        deserialize_u64 deserialize_u128 deserialize_f32 deserialize_f64 deserialize_char
        deserialize_str deserialize_string deserialize_bytes deserialize_byte_buf
        deserialize_option deserialize_unit deserialize_seq deserialize_map
        deserialize_identifier deserialize_ignored_any
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, D::Error> {
        self.0.deserialize_struct(name, fields, MapVisitor(visitor))
    }

    forward_named! { deserialize_unit_struct deserialize_newtype_struct }

    fn deserialize_tuple<V: Visitor<'de>>(
        self,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, D::Error> {
        self.0.deserialize_tuple(len, visitor)
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, D::Error> {
        self.0.deserialize_tuple_struct(name, len, visitor)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        name: &'static str,
        variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, D::Error> {
        self.0.deserialize_enum(name, variants, visitor)
    }

    fn is_human_readable(&self) -> bool {
        self.0.is_human_readable()
    }
}

/// `T` read from a JSON object only.
#[derive(Debug)]
pub struct Object<T>(pub T);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Object<T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        from_object(deserializer).map(Object)
    }
}

/// `T` read from a JSON object only (as a field's `deserialize_with`).
pub fn from_object<'de, D, T>(deserializer: D) -> Result<T, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(MapOnly(deserializer))
}

/// A list of `T`, each from a JSON object only (as a field's `deserialize_with`).
pub fn objects<'de, D, T>(deserializer: D) -> Result<Vec<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let list = Vec::<Object<T>>::deserialize(deserializer)?;
    Ok(list.into_iter().map(|o| o.0).collect())
}

/// An optional list of `T`, each from a JSON object only.
pub fn optional_objects<'de, D, T>(deserializer: D) -> Result<Option<Vec<T>>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let list = Option::<Vec<Object<T>>>::deserialize(deserializer)?;
    Ok(list.map(|l| l.into_iter().map(|o| o.0).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    struct Point {
        x: f64,
        y: f64,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    struct Path {
        #[serde(deserialize_with = "objects")]
        points: Vec<Point>,
    }

    fn read<T: for<'de> Deserialize<'de>>(text: &str) -> Result<T, String> {
        let mut de = serde_json::Deserializer::from_str(text);
        T::deserialize(MapOnly(&mut de)).map_err(|e| e.to_string())
    }

    #[test]
    fn a_struct_is_read_from_an_object_and_not_from_an_array_of_its_fields() {
        assert_eq!(
            read::<Point>(r#"{"x": 1, "y": 2}"#),
            Ok(Point { x: 1.0, y: 2.0 })
        );
        // Plain serde takes the array...
        assert!(serde_json::from_str::<Point>("[1, 2]").is_ok());
        // ...the wrapper does not, and says what it wants.
        let e = read::<Point>("[1, 2]").unwrap_err();
        assert!(e.contains("expected a JSON object"), "{e}");
    }

    #[test]
    fn each_item_of_a_list_field_must_be_an_object() {
        let ok = read::<Path>(r#"{"points": [{"x": 1, "y": 2}]}"#).unwrap();
        assert_eq!(ok.points, vec![Point { x: 1.0, y: 2.0 }]);
        let e = read::<Path>(r#"{"points": [[1, 2]]}"#).unwrap_err();
        assert!(e.contains("expected a JSON object"), "{e}");
    }

    #[test]
    fn values_that_are_not_structs_read_as_before() {
        assert_eq!(read::<Vec<u8>>("[1, 2]"), Ok(vec![1, 2]));
        assert_eq!(read::<(u8, u8)>("[1, 2]"), Ok((1, 2)));
        assert_eq!(read::<Option<String>>("null"), Ok(None));
    }
}
