//! An outcome row's resource use, held inline in the row.
//!
//! A mission has at most [`MAX_RESOURCES`] resources, so a row's amounts fit in a
//! fixed array: a `Vec<u64>` per row cost a heap allocation for each of the ~45,000
//! rows of a big Figure-2 file (a fifth of the loader's time, and 1.4 MB of fresh
//! pages) and a pointer to follow wherever a row's use is read. [`Use`] derefs to the
//! `[u64]` of its amounts, and compares, orders, hashes, prints and serialises
//! exactly as the `Vec<u64>` it replaces (so wire formats and orderings are
//! unchanged).

use std::cmp::Ordering;
use std::fmt;
use std::hash::{Hash, Hasher};
use std::ops::{Deref, DerefMut};

use serde::{de, Deserialize, Deserializer, Serialize, Serializer};

use super::MAX_RESOURCES;

/// At most [`MAX_RESOURCES`] amounts, in resource order.
#[derive(Clone, Copy, Default)]
pub struct Use {
    len: u8,
    /// The amounts in `..len`; zero past it (not part of the value).
    amounts: [u64; MAX_RESOURCES],
}

impl Use {
    /// The amounts `a`, or `None` if there are more than [`MAX_RESOURCES`].
    #[inline]
    pub fn new(a: &[u64]) -> Option<Use> {
        let mut u = Use::default();
        u.amounts.get_mut(..a.len())?.copy_from_slice(a);
        u.len = a.len() as u8;
        Some(u)
    }

    /// `n` zero amounts, or `None` if `n` is more than [`MAX_RESOURCES`].
    #[inline]
    pub fn zeros(n: usize) -> Option<Use> {
        (n <= MAX_RESOURCES).then_some(Use {
            len: n as u8,
            amounts: [0; MAX_RESOURCES],
        })
    }

    #[inline]
    pub fn as_slice(&self) -> &[u64] {
        &self.amounts[..usize::from(self.len)]
    }

    #[inline]
    pub fn as_mut_slice(&mut self) -> &mut [u64] {
        &mut self.amounts[..usize::from(self.len)]
    }
}

impl Deref for Use {
    type Target = [u64];
    #[inline]
    fn deref(&self) -> &[u64] {
        self.as_slice()
    }
}

impl DerefMut for Use {
    #[inline]
    fn deref_mut(&mut self) -> &mut [u64] {
        self.as_mut_slice()
    }
}

impl<const N: usize> From<[u64; N]> for Use {
    /// A literal list of amounts (checked at compile time to fit).
    #[inline]
    fn from(a: [u64; N]) -> Use {
        const { assert!(N <= MAX_RESOURCES, "more amounts than MAX_RESOURCES") };
        let mut u = Use::default();
        u.amounts[..N].copy_from_slice(&a);
        u.len = N as u8;
        u
    }
}

/// More than [`MAX_RESOURCES`] amounts.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0} resource amounts, more than the {MAX_RESOURCES} a mission can have")]
pub struct TooManyAmounts(pub usize);

impl TryFrom<&[u64]> for Use {
    type Error = TooManyAmounts;
    #[inline]
    fn try_from(a: &[u64]) -> Result<Use, TooManyAmounts> {
        Use::new(a).ok_or(TooManyAmounts(a.len()))
    }
}

impl TryFrom<Vec<u64>> for Use {
    type Error = TooManyAmounts;
    fn try_from(a: Vec<u64>) -> Result<Use, TooManyAmounts> {
        Use::try_from(a.as_slice())
    }
}

/// For generators and tests that build a row's use from a computation.
///
/// # Panics
/// If the iterator yields more than [`MAX_RESOURCES`] amounts: a programming error
/// (no mission has that many resources), never a property of an input file (the
/// loaders use [`Use::new`] and refuse such rows).
impl FromIterator<u64> for Use {
    fn from_iter<I: IntoIterator<Item = u64>>(it: I) -> Use {
        let mut u = Use::default();
        for x in it {
            let slot = u.amounts.get_mut(usize::from(u.len));
            *slot.expect("more resource amounts than MAX_RESOURCES") = x;
            u.len += 1;
        }
        u
    }
}

impl<'a> IntoIterator for &'a Use {
    type Item = &'a u64;
    type IntoIter = std::slice::Iter<'a, u64>;
    #[inline]
    fn into_iter(self) -> Self::IntoIter {
        self.as_slice().iter()
    }
}

impl PartialEq for Use {
    #[inline]
    fn eq(&self, other: &Use) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl Eq for Use {}

impl PartialEq<[u64]> for Use {
    #[inline]
    fn eq(&self, other: &[u64]) -> bool {
        self.as_slice() == other
    }
}

impl PartialEq<&[u64]> for Use {
    #[inline]
    fn eq(&self, other: &&[u64]) -> bool {
        self.as_slice() == *other
    }
}

impl PartialEq<Vec<u64>> for Use {
    #[inline]
    fn eq(&self, other: &Vec<u64>) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl<const N: usize> PartialEq<[u64; N]> for Use {
    #[inline]
    fn eq(&self, other: &[u64; N]) -> bool {
        self.as_slice() == other.as_slice()
    }
}

/// Ordered as the `Vec<u64>` of the amounts (lexicographically).
impl Ord for Use {
    #[inline]
    fn cmp(&self, other: &Use) -> Ordering {
        self.as_slice().cmp(other.as_slice())
    }
}

impl PartialOrd for Use {
    #[inline]
    fn partial_cmp(&self, other: &Use) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Hash for Use {
    #[inline]
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.as_slice().hash(state);
    }
}

impl fmt::Debug for Use {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

/// A sequence, as a `Vec<u64>` serialises.
impl Serialize for Use {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.as_slice().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Use {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Use, D::Error> {
        struct Amounts;
        impl<'de> de::Visitor<'de> for Amounts {
            type Value = Use;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "a sequence of at most {MAX_RESOURCES} amounts")
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Use, A::Error> {
                let mut u = Use::default();
                while let Some(x) = seq.next_element::<u64>()? {
                    let slot = u
                        .amounts
                        .get_mut(usize::from(u.len))
                        .ok_or_else(|| de::Error::invalid_length(MAX_RESOURCES + 1, &self))?;
                    *slot = x;
                    u.len += 1;
                }
                Ok(u)
            }
        }
        d.deserialize_seq(Amounts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn behaves_as_the_vec_of_its_amounts() {
        let u = Use::from([3, 1]);
        assert_eq!(&*u, &[3, 1]);
        assert_eq!(format!("{u:?}"), format!("{:?}", vec![3u64, 1]));
        assert!(Use::from([1, 5]) < Use::from([2]));
        assert!(Use::from([1]) < Use::from([1, 0]));
        assert_eq!(Use::new(&[1, 2, 3, 4, 5]), None);
        assert_eq!(Use::try_from(vec![7u64]), Ok(Use::from([7])));
        let bytes = postcard::to_allocvec(&u).unwrap();
        assert_eq!(bytes, postcard::to_allocvec(&vec![3u64, 1]).unwrap());
        assert_eq!(postcard::from_bytes::<Use>(&bytes).unwrap(), u);
        let five = postcard::to_allocvec(&vec![1u64; 5]).unwrap();
        assert!(postcard::from_bytes::<Use>(&five).is_err());
    }
}
