//! Fuzzes the AV2 scenario reader: any pair of byte strings as the tracks parquet and the map
//! JSON must give a scenario or a typed error, never a panic, an abort or an unbounded
//! allocation. Input: a little-endian u32 length of the parquet part, the parquet bytes, then
//! the map JSON.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

#[path = "parquet_panics.rs"]
mod parquet_panics;

fuzz_target!(init: parquet_panics::tolerate_caught_parquet_panics(), |data: &[u8]| {
    let Some((head, rest)) = data.split_first_chunk::<4>() else {
        return;
    };
    let n = (u32::from_le_bytes(*head) as usize).min(rest.len());
    let (parquet, json) = rest.split_at(n);
    let _ = av2::read_scenario_bytes(
        bytes::Bytes::copy_from_slice(parquet),
        json,
        Path::new("<fuzz>/scenario.parquet"),
        Path::new("<fuzz>/log_map_archive.json"),
    );
    // The map JSON alone, through its parser and the feature conversion.
    if let Ok(map) = av2::map::parse_map_json(json, Path::new("<fuzz>/map.json")) {
        let _ = av2::map::map_features(&map, Path::new("<fuzz>/map.json"));
    }
});
