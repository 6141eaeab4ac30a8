//! Link the `rover` executable as a fixed-address (non-PIE) binary (issue 3).
//!
//! Outside programs time a whole `rover solve` process. As a PIE, the dynamic loader
//! applies ~18,000 relative relocations at every start, which dirties (copy-on-write
//! faults) every page of `.data.rel.ro` and the GOT: ~90 page faults and ~0.5 ms of a
//! ~2 ms process on the Firecracker VM. Linked at a fixed address those pointers are
//! final in the file, so the pages stay shared, clean and mostly untouched.
//! Only the binary changes: the libraries and tests keep the target's defaults.
fn main() {
    println!("cargo:rustc-link-arg-bin=rover=-no-pie");
}
