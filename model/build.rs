//! Tell the packages that depend on this one whether the `test-hooks` feature is on
//! (`DEP_ROVER_TEST_HOOKS_ENABLED` in their build scripts): the `rover` package compiles
//! its fault-test roles only then.
fn main() {
    if std::env::var_os("CARGO_FEATURE_TEST_HOOKS").is_some() {
        println!("cargo::metadata=enabled=1");
    }
}
