//! The numbers of a generated outcome row, read eight bytes at a time (issue 3: a
//! Figure-2 file is ~45,000 rows of five or six numbers each, and reading them a byte
//! at a time, with a branch per digit, was most of the loader's time).
//!
//! A word of eight text bytes tells at once how many of them are digits (no branch
//! per digit, so no misprediction on numbers of varying length) and gives their value
//! with three multiplications (the method of simdjson's `parse_eight_digits`).
//! A generated file repeats a handful of probabilities thousands of times, so a
//! probability is first looked up by its text ([`Decimals`]; one-thread load of
//! figure2-unit1 2.9 -> 2.5 ms warm); a new one takes the exact division of
//! [`probability`] where it applies, and otherwise `str::parse` once per distinct
//! decimal.

/// `0x0101...01`: a byte-wise constant's multiplier.
const ONES: u64 = 0x0101_0101_0101_0101;

/// The eight bytes of `b` from `i` as a little-endian word (byte `i` lowest), zero
/// bytes past the end (a zero byte is not a digit, so a number ends there).
#[inline(always)]
fn word(b: &[u8], i: usize) -> u64 {
    let rest = b.get(i..).unwrap_or_default();
    match rest.first_chunk::<8>() {
        Some(w) => u64::from_le_bytes(*w),
        None => {
            let mut buf = [0u8; 8];
            for (d, s) in buf.iter_mut().zip(rest) {
                *d = *s;
            }
            u64::from_le_bytes(buf)
        }
    }
}

/// The digit values (`c - b'0'`) of the bytes of `w`, valid for the digit bytes, and
/// how many of its first bytes (lowest first) are ASCII digits, 0..=8.
#[inline(always)]
fn digit_run(w: u64) -> (u64, usize) {
    let (d, non_digit) = digits(w);
    // No non-digit byte: 64 / 8 = 8 digits.
    (d, (non_digit.trailing_zeros() / 8) as usize)
}

/// The digit values (`c - b'0'`) of the bytes of `w`, and the top bit set in each byte
/// that is not an ASCII digit.
#[inline(always)]
fn digits(w: u64) -> (u64, u64) {
    // A byte is a digit iff `c ^ 0x30 <= 9`. Adding 0x76 to the low seven bits sets
    // the top bit iff they are >= 10, and cannot carry into the next byte (at most
    // 0x7f + 0x76 = 0xf5); a byte with the top bit already set is no digit either.
    let d = w ^ (0x30 * ONES);
    let top = 0x80 * ONES;
    (d, ((d & !top).wrapping_add(0x76 * ONES) | d) & top)
}

/// The value of the first `n` (1..=8) digits of a [`digit_run`] word.
#[inline(always)]
fn value(d: u64, n: usize) -> u64 {
    debug_assert!((1..=8).contains(&n));
    // Move the n digits to the top bytes: the bytes shifted in below them are zero
    // digits in front of the number, and the bytes after it are shifted out.
    let v = d << (8 * (8 - n));
    // Pairs, then quadruples, then all eight: each step multiplies the more
    // significant (lower-addressed) half by 10, 100, 10^4 and adds the other.
    let v = v.wrapping_mul(10 * 256 + 1) >> 8;
    let v = (v & 0x00ff_00ff_00ff_00ff).wrapping_mul(100 * 65536 + 1) >> 16;
    (v & 0x0000_ffff_0000_ffff).wrapping_mul(10_000 * (1 << 32) + 1) >> 32
}

/// `10^k` for `k <= 8`, to shift an accumulated value past `k` more digits.
const POW10_U64: [u64; 9] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
];

/// Digits of a non-negative decimal integer in TOML's form (no leading zero) below
/// 10^18, so surely an i64 as TOML requires, advancing `i` past them; `None` (with
/// `i` unspecified) for anything else: the general scanner decides.
#[inline(always)]
pub(super) fn uint(b: &[u8], i: &mut usize) -> Option<u64> {
    let (d, n) = digit_run(word(b, *i));
    // A leading zero (first digit value 0) is allowed only for `0` itself.
    if n == 0 || (n > 1 && d & 0xff == 0) {
        return None;
    }
    *i += n;
    if n <= 4 {
        return Some(value4(d, n));
    }
    if n < 8 {
        return Some(value(d, n));
    }
    long_uint(b, i, value(d, 8))
}

/// [`value`] of at most four digits, on the low half of the word: two
/// multiplications instead of three (a row's qualities and amounts are short).
#[inline(always)]
fn value4(d: u64, n: usize) -> u64 {
    debug_assert!((1..=4).contains(&n));
    let v = ((d as u32) << (8 * (4 - n))) as u64;
    let v = v.wrapping_mul(10 * 256 + 1) >> 8;
    (v & 0x00ff_00ff).wrapping_mul(100 * 65536 + 1) >> 16 & 0xffff
}

/// [`uint`] past its first eight digits `v` (rare in a row: kept out of line so that
/// `uint` stays small enough to inline), up to 18 digits in all.
#[cold]
#[inline(never)]
fn long_uint(b: &[u8], i: &mut usize, mut v: u64) -> Option<u64> {
    let mut total = 8;
    loop {
        let (d, n) = digit_run(word(b, *i));
        if n == 0 {
            return Some(v);
        }
        total += n;
        if total > 18 {
            return None;
        }
        v = v * POW10_U64[n] + value(d, n);
        *i += n;
        if n < 8 {
            return Some(v);
        }
    }
}

/// `10^k` for `k <= 22`: exactly representable in an f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Slots of [`Decimals`]: a generated file has a handful of distinct probabilities.
const DECIMAL_SLOTS: usize = 32;

/// Bytes of a probability's text that [`Decimals`] keys by text: three words.
const TEXT_BYTES: usize = 24;

/// A probability's text as a key: its bytes (up to [`TEXT_BYTES`], zero past `len`)
/// as three little-endian words, and its length.
#[derive(Clone, Copy, PartialEq)]
struct TextKey {
    words: [u64; 3],
    len: usize,
}

impl TextKey {
    /// The run of digit and `.` bytes at `i` as a key, if it is shorter than
    /// [`TEXT_BYTES`] and not followed by an exponent (which [`probability`] refuses).
    #[inline(always)]
    fn at(b: &[u8], i: usize) -> Option<TextKey> {
        let mut words = [0u64; 3];
        let mut len = 0;
        for (k, w) in words.iter_mut().enumerate() {
            let x = word(b, i + 8 * k);
            let n = number_bytes(x);
            len += n;
            if n == 8 {
                *w = x;
                continue;
            }
            // The first `n < 8` bytes; the words after stay zero.
            *w = x & ((1u64 << (8 * n)) - 1);
            break;
        }
        if len == 0 || len >= TEXT_BYTES || matches!(b.get(i + len), Some(b'e' | b'E')) {
            return None;
        }
        Some(TextKey { words, len })
    }

    fn slot(&self) -> usize {
        let [a, b, c] = self.words;
        let h = (a ^ b.rotate_left(21) ^ c.rotate_left(42) ^ self.len as u64)
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            >> 59;
        h as usize % DECIMAL_SLOTS
    }
}

/// How many of the first bytes (lowest first) of `w` are ASCII digits or `.`, 0..=8.
#[inline(always)]
fn number_bytes(w: u64) -> usize {
    let top = 0x80 * ONES;
    let (_, non_digit) = digits(w);
    // A byte of `x` is zero iff adding 0x7f to its low seven bits leaves its top bit
    // clear and it had none (no carry between bytes: at most 0x7f + 0x7f).
    let x = w ^ (b'.' as u64 * ONES);
    let dot = !(((x & !top).wrapping_add(0x7f * ONES)) | x) & top;
    ((non_digit & !dot).trailing_zeros() / 8) as usize
}

/// Probabilities seen before: by their text (a generated file writes each of its
/// few distinct probabilities the same way thousands of times, so a row's `p` is
/// mostly one lookup, without converting its digits), and the `str::parse` results
/// of decimals past the exact division (direct-mapped by `(w, frac)`: all the
/// decimal's digits as an integer `w`, and the number of fraction digits; `str::parse`
/// returns the correctly rounded f64 of that value, so two texts with the same key
/// parse to the same bits).
pub(super) struct Decimals {
    slots: [(u64, usize, f64); DECIMAL_SLOTS],
    texts: [(TextKey, f64); DECIMAL_SLOTS],
}

impl Default for Decimals {
    fn default() -> Decimals {
        // `frac == 0` never occurs as a key (a decimal has fraction digits), nor does
        // a text of length 0.
        Decimals {
            slots: [(0, 0, 0.0); DECIMAL_SLOTS],
            texts: [(
                TextKey {
                    words: [0; 3],
                    len: 0,
                },
                0.0,
            ); DECIMAL_SLOTS],
        }
    }
}

impl Decimals {
    /// The value of the decimal `text`, whose digits are `w` with `frac >= 1` of them
    /// after the point.
    fn get(&mut self, w: u64, frac: usize, text: &[u8]) -> Option<f64> {
        let h = (w ^ frac as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 59;
        let slot = &mut self.slots[h as usize % DECIMAL_SLOTS];
        if slot.0 == w && slot.1 == frac {
            return Some(slot.2);
        }
        let x = super::float_text(text)?;
        *slot = (w, frac, x);
        Some(x)
    }
}

/// An unsigned integer or `int.frac` decimal without exponent (how the generators
/// write probabilities), as the general scanner converts it: an integer by `as f64`,
/// a decimal by `str::parse`. A text seen before (and accepted then) is looked up
/// ([`Decimals`]): the same bytes, followed by a byte that ends the number the same
/// way, give the same value and length.
#[inline(always)]
pub(super) fn probability(b: &[u8], i: &mut usize, decimals: &mut Decimals) -> Option<f64> {
    let start = *i;
    let key = TextKey::at(b, start).map(|k| (k, k.slot()));
    if let Some((k, slot)) = key {
        let (seen, x) = decimals.texts[slot];
        if seen == k {
            *i = start + k.len;
            return Some(x);
        }
    }
    let x = convert(b, i, decimals)?;
    // Only a text read whole is a key: "0.5.5" reads as 0.5 and stops at the second
    // point, which the caller then refuses.
    if let Some((k, slot)) = key.filter(|(k, _)| *i - start == k.len) {
        decimals.texts[slot] = (k, x);
    }
    Some(x)
}

/// [`probability`] without the text lookup. The common case, at most 2^53 as an
/// integer of all its digits and at most 22 fraction digits, is one exact division:
/// both operands are exact f64s, so the quotient is the correctly rounded value of the
/// decimal, which is what `str::parse` returns too (Clinger's fast path, also the
/// first one `core` tries). Other decimals of at most 19 digits go through `decimals`.
#[inline(always)]
fn convert(b: &[u8], i: &mut usize, decimals: &mut Decimals) -> Option<f64> {
    let start = *i;
    let int = uint(b, i)?;
    if b.get(*i) != Some(&b'.') {
        return Some(int as f64);
    }
    *i += 1;
    let frac_start = *i;
    // All the digits as one integer, `None` past u64.
    let mut w = Some(int);
    loop {
        let (d, n) = digit_run(word(b, *i));
        if n == 0 {
            break;
        }
        w = w
            .and_then(|w| w.checked_mul(POW10_U64[n]))
            .and_then(|w| w.checked_add(value(d, n)));
        *i += n;
        if n < 8 {
            break;
        }
    }
    let frac = *i - frac_start;
    if frac == 0 || matches!(b.get(*i), Some(b'e' | b'E')) {
        return None;
    }
    let text = b.get(start..*i)?;
    match w {
        Some(w) if w <= 1 << 53 && frac < POW10.len() => Some(w as f64 / POW10[frac]),
        Some(w) => decimals.get(w, frac, text),
        None => super::float_text(text),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uints_as_str_parse() {
        for text in [
            "0",
            "7",
            "10",
            "228",
            "9999",
            "12345678",
            "123456789",
            "1234567812345678",
            "999999999999999999",
        ] {
            for end in ["", ",", " ", "]", "x"] {
                let t = format!("{text}{end}");
                let mut i = 0;
                assert_eq!(
                    uint(t.as_bytes(), &mut i),
                    Some(text.parse().unwrap()),
                    "{t}"
                );
                assert_eq!(i, text.len(), "{t}");
            }
        }
        for bad in ["", "x", "01", "00", "-1", "1000000000000000000"] {
            assert_eq!(uint(bad.as_bytes(), &mut 0), None, "{bad}");
        }
    }

    #[test]
    fn probabilities_as_str_parse() {
        let mut decimals = Decimals::default();
        for text in [
            "0.005000000000000001",
            "0.010000000000000002",
            "0.010000000000000002",
            "0.015",
            "0.1",
            "1.0",
            "0.30000000000000004",
            "0.1234567890123456789",
            "0.12345678901234567890123",
            "123456789.123456789123",
        ] {
            for _ in 0..2 {
                let mut i = 0;
                let t = format!("{text}, ");
                let got = probability(t.as_bytes(), &mut i, &mut decimals);
                let want: f64 = text.parse().unwrap();
                assert_eq!(got.map(f64::to_bits), Some(want.to_bits()), "{text}");
                assert_eq!(i, text.len());
            }
        }
        for bad in ["0.", "0.5e3", "00.5", ".5"] {
            assert_eq!(probability(bad.as_bytes(), &mut 0, &mut decimals), None);
        }
    }

    /// A text looked up by its bytes reads exactly as it did the first time, whatever
    /// follows it, and texts the conversion stops inside are never looked up.
    #[test]
    fn texts_seen_before_read_as_the_first_time() {
        let fresh = |t: &str| {
            let mut i = 0;
            let x = probability(t.as_bytes(), &mut i, &mut Decimals::default());
            (x.map(f64::to_bits), i)
        };
        let mut decimals = Decimals::default();
        let texts = [
            "0.25, ",
            "0.25]",
            "0.25",
            "0.25e3",
            "0.25E3",
            "0.25.5, ",
            "0.25, ",
            "0.0025000000000000005 }",
            "0.0025000000000000005",
            "12345678901234567.8901",
            "12345678901234567.89012",
            "12345678901234567.89012, ",
            "1, ",
            "1",
            "1.",
            "01.5",
            "7.5x",
            "7.5",
        ];
        for _ in 0..3 {
            for t in texts {
                let mut i = 0;
                let got = probability(t.as_bytes(), &mut i, &mut decimals);
                assert_eq!((got.map(f64::to_bits), i), fresh(t), "{t}");
            }
        }
    }
}
