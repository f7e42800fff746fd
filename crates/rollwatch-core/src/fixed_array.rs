//! Serde for fixed arrays of any length (serde's own stop at 32): a sequence of exactly
//! `N` elements, anything else refused. For `#[serde(with = "crate::fixed_array")]`.

use core::fmt;
use core::marker::PhantomData;

use serde::de::{Error, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

pub fn serialize<S: Serializer, T: Serialize, const N: usize>(
    a: &[T; N],
    s: S,
) -> Result<S::Ok, S::Error> {
    let mut t = s.serialize_tuple(N)?;
    for x in a {
        t.serialize_element(x)?;
    }
    t.end()
}

pub fn deserialize<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    struct V<T, const N: usize>(PhantomData<T>);
    impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for V<T, N> {
        type Value = [T; N];
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "an array of {N} elements")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
            let mut out = [T::default(); N];
            for (i, slot) in out.iter_mut().enumerate() {
                *slot = seq
                    .next_element()?
                    .ok_or_else(|| A::Error::invalid_length(i, &self))?;
            }
            if seq.next_element::<T>()?.is_some() {
                return Err(A::Error::invalid_length(N + 1, &self));
            }
            Ok(out)
        }
    }
    d.deserialize_tuple(N, V::<T, N>(PhantomData))
}

#[cfg(test)]
mod tests {
    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct A {
        #[serde(with = "super")]
        v: [u16; 40],
    }

    #[test]
    fn long_arrays_round_trip_and_a_wrong_length_is_refused() {
        let a = A {
            v: core::array::from_fn(|i| i as u16 * 7),
        };
        let mut b = alloc::vec::Vec::new();
        ciborium::into_writer(&a, &mut b).unwrap();
        let back: A = ciborium::from_reader(b.as_slice()).unwrap();
        assert_eq!(back, a);
        #[derive(serde::Serialize)]
        struct Short {
            v: [u16; 3],
        }
        let mut b = alloc::vec::Vec::new();
        ciborium::into_writer(&Short { v: [1, 2, 3] }, &mut b).unwrap();
        assert!(ciborium::from_reader::<A, _>(b.as_slice()).is_err());
    }
}
