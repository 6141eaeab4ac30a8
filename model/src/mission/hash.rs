//! A stable 64-bit hash of the mission *model*: `quality_levels`, the resources
//! (name, initial, step) and the activity types (name, reward, levels, modules and
//! their outcome rows, names included). Not hashed: the mission name, resource
//! units (display only) and the plan. Policy libraries carry this hash, so a library
//! built for one model is refused by another.
//!
//! The hash is FNV-1a (64 bit) over a canonical byte encoding written out here
//! explicitly (little-endian integers, length-prefixed strings and lists, IEEE-754
//! bits of floats with -0.0 folded to 0.0), so it does not depend on serde, postcard
//! or the layout of the Rust types.

use super::Mission;

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;
/// Bumped if the encoding ever changes.
const DOMAIN: &[u8] = b"rover-model-hash-v1";

struct Fnv(u64);

impl Fnv {
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(FNV_PRIME);
        }
    }
    fn u64(&mut self, x: u64) {
        self.bytes(&x.to_le_bytes());
    }
    fn len(&mut self, n: usize) {
        self.u64(n as u64);
    }
    fn f64(&mut self, x: f64) {
        let x = if x == 0.0 { 0.0 } else { x };
        self.u64(x.to_bits());
    }
    fn str(&mut self, s: &str) {
        self.len(s.len());
        self.bytes(s.as_bytes());
    }
}

impl Mission {
    /// Stable hash of the model (not the plan, not the mission name).
    pub fn model_hash(&self) -> u64 {
        let mut h = Fnv(FNV_OFFSET);
        h.bytes(DOMAIN);
        h.len(self.quality_levels);
        h.len(self.resources.len());
        for r in &self.resources {
            h.str(&r.name);
            h.u64(r.initial);
            h.u64(r.step);
        }
        h.len(self.activities.len());
        for a in &self.activities {
            h.str(&a.name);
            h.len(a.reward.len());
            for &u in &a.reward {
                h.f64(u);
            }
            h.len(a.levels.len());
            for l in &a.levels {
                h.str(&l.name);
                h.len(l.modules.len());
                for m in &l.modules {
                    h.str(&m.name);
                    h.len(m.outcomes.len());
                    for o in &m.outcomes {
                        h.len(o.from.lo);
                        h.len(o.from.hi);
                        h.len(o.q);
                        h.f64(o.p);
                        h.len(o.use_.len());
                        for &u in &o.use_ {
                            h.u64(u);
                        }
                    }
                }
            }
        }
        h.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_reference_vectors() {
        // Published FNV-1a 64 test vectors.
        let mut h = Fnv(FNV_OFFSET);
        h.bytes(b"");
        assert_eq!(h.0, 0xcbf29ce484222325);
        let mut h = Fnv(FNV_OFFSET);
        h.bytes(b"a");
        assert_eq!(h.0, 0xaf63dc4c8601ec8c);
        let mut h = Fnv(FNV_OFFSET);
        h.bytes(b"foobar");
        assert_eq!(h.0, 0x85944171f73967e8);
    }
}
