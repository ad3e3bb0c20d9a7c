//! Every device-dependent model test in one binary, for `scripts/device-check.sh`: the device
//! machines take at most 64 MiB per call and each test binary with a GPU backend is ~100 MiB
//! (17 MiB compressed), so the check carries this one. Built only with the `device-check`
//! feature (`cargo test -p model --features vulkan,device-check --test on_device`); CI runs the
//! same tests as their own binaries. Filter with the module name, e.g. `parity_b::`.

// Each included file declares its own `mod common;` (as it must when it is its own binary).
#![allow(clippy::duplicate_mod)]

#[path = "mixed_precision.rs"]
mod mixed_precision;
#[path = "parity_a.rs"]
mod parity_a;
#[path = "parity_a_train.rs"]
mod parity_a_train;
#[path = "parity_b.rs"]
mod parity_b;
