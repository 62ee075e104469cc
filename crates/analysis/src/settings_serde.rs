//! Serde helpers for settings whose "not set" is written as zero in a
//! config file (`n = 0`: the main N; `phi = 0`: take it from another
//! stage), so that an `Option` reads and writes the same table a plain
//! number would.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `None` ⇔ zero (`T::default()`); for `#[serde(with = "…::zero_is_none")]`.
pub mod zero_is_none {
    use super::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes `None` as zero.
    ///
    /// # Errors
    /// Those of the serializer.
    pub fn serialize<S, T>(value: &Option<T>, s: S) -> Result<S::Ok, S::Error>
    where
        S: Serializer,
        T: Serialize + Default + Copy,
    {
        value.unwrap_or_default().serialize(s)
    }

    /// Reads zero (−0.0 included) as `None`.
    ///
    /// # Errors
    /// Those of the deserializer (a value that is not a `T`).
    pub fn deserialize<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de> + Default + PartialEq,
    {
        let v = T::deserialize(d)?;
        Ok((v != T::default()).then_some(v))
    }
}
