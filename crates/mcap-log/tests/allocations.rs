//! Logging an iteration allocates nothing of its own: after warm-up, the
//! observer makes exactly the allocations of a bare `mcap::Writer` that
//! writes the same messages as one chunk per iteration (the MCAP crate's
//! own per-chunk bookkeeping), for every compression.
//!
//! No test harness (`harness = false`): the allocator counts are global,
//! and the harness's own thread allocates while a test runs.

#[path = "it/common.rs"]
mod common;

use std::alloc::System;
use std::collections::BTreeMap;
use std::io::BufWriter;

use sbcd_mcap::{LogCompression, LogOptions, McapObserver};
use sbcd_solver::{Observer, Rollout};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

const N: usize = 24;
const WARM_UP: usize = 5;
const COUNTED: usize = 50;

fn main() {
    observer_allocates_only_what_the_mcap_writer_does();
    println!("observer_allocates_only_what_the_mcap_writer_does: ok");
}

/// Allocations plus reallocations made by `f`.
fn count(f: impl FnOnce()) -> usize {
    let region = Region::new(GLOBAL);
    f();
    let stats = region.change();
    stats.allocations + stats.reallocations
}

fn observer_allocates_only_what_the_mcap_writer_does() {
    let dir = common::scratch_dir("allocations");
    for (compression, chunk_compression) in [
        (LogCompression::None, None),
        (LogCompression::Lz4, Some(mcap::Compression::Lz4)),
        (LogCompression::Zstd, Some(mcap::Compression::Zstd)),
    ] {
        let path = dir.join("observer.mcap");
        let options = LogOptions { compression };
        let mut observer = McapObserver::create_with_options(
            &path,
            true,
            common::scene(N),
            &common::info(),
            options,
        )
        .unwrap();
        let rollouts: Vec<_> = (0..WARM_UP + COUNTED)
            .map(|i| common::rollout(N, 0.5, 0.01, i as u64))
            .collect();
        let infos: Vec<_> = (0..WARM_UP + COUNTED).map(common::iteration_info).collect();
        let mut observe = |i: usize| {
            let (states, inputs) = &rollouts[i];
            observer.observe(&infos[i], Rollout { states, inputs });
        };
        (0..WARM_UP).for_each(&mut observe);
        let logged = count(|| (WARM_UP..WARM_UP + COUNTED).for_each(&mut observe));
        observer.finish().unwrap();

        // The same messages through a bare writer with the same options.
        let (messages, complete) = common::read_messages(&std::fs::read(&path).unwrap());
        assert!(complete);
        let mut topics: Vec<&str> = messages.iter().map(|m| m.topic.as_str()).collect();
        topics.sort();
        topics.dedup();
        let file = std::fs::File::create(dir.join("bare.mcap")).unwrap();
        let mut writer = mcap::WriteOptions::new()
            .compression(chunk_compression)
            .chunk_size(None)
            .disable_seeking(true)
            .compression_threads(0)
            .create(BufWriter::with_capacity(1 << 13, file))
            .unwrap();
        let mut channels = BTreeMap::new();
        for topic in &topics {
            let schema = writer.add_schema(topic, "jsonschema", b"{}").unwrap();
            let channel = writer
                .add_channel(schema, topic, "json", &BTreeMap::new())
                .unwrap();
            channels.insert(*topic, channel);
        }
        let per_iteration = messages.len() / (WARM_UP + COUNTED);
        let mut write = |i: usize| {
            for m in &messages[i * per_iteration..(i + 1) * per_iteration] {
                let header = mcap::records::MessageHeader {
                    channel_id: channels[m.topic.as_str()],
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.log_time,
                };
                writer
                    .write_to_known_channel(&header, m.data.as_bytes())
                    .unwrap();
            }
            writer.flush().unwrap();
        };
        (0..WARM_UP).for_each(&mut write);
        let bare = count(|| (WARM_UP..WARM_UP + COUNTED).for_each(&mut write));
        writer.finish().unwrap();
        println!(
            "{compression:?}: {} allocations per iteration, the bare mcap writer {}",
            logged as f64 / COUNTED as f64,
            bare as f64 / COUNTED as f64
        );
        assert_eq!(logged, bare, "{compression:?}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}
