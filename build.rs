//! The `rover` binary's test build: the fault tests' roles (`src/test_roles/`) are
//! compiled only when `rover-model` is built with its `test-hooks` feature, which the
//! root package's dev-dependencies turn on. With resolver 2, `cargo test` (and the
//! `rover` it builds for `CARGO_BIN_EXE_rover`) enables it and `cargo build`, `cargo
//! run` and `cargo install` do not. A feature of this package cannot be enabled that
//! way, so the dependency's state is passed on as `cfg(test_hooks)` (`links` metadata).
fn main() {
    println!("cargo::rustc-check-cfg=cfg(test_hooks)");
    println!("cargo::rerun-if-env-changed=DEP_ROVER_TEST_HOOKS_ENABLED");
    if std::env::var_os("DEP_ROVER_TEST_HOOKS_ENABLED").is_some() {
        println!("cargo::rustc-cfg=test_hooks");
    }
}
