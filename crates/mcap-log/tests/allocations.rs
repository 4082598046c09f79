//! Logging an iteration allocates nothing of its own: after warm-up, the
//! observer writing inline makes exactly the allocations of a bare
//! `mcap::Writer` that writes the same messages as one chunk per iteration
//! (the MCAP crate's own per-chunk bookkeeping), for every compression; and
//! handing iterations to the writer thread adds none per iteration (a whole
//! threaded log costs the inline log's allocations plus a constant).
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
    writer_thread_adds_no_allocation_per_iteration();
    println!("writer_thread_adds_no_allocation_per_iteration: ok");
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
        let options = LogOptions {
            compression,
            writer_thread: false,
            layout_file: false,
        };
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
            .calculate_chunk_crcs(false)
            .calculate_data_section_crc(false)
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
        // One chunk per iteration: the messages of one log time.
        let mut write = |i: usize| {
            let log_time = i as u64 * sbcd_mcap::ITERATION_PERIOD_NS;
            for m in messages.iter().filter(|m| m.log_time == log_time) {
                let header = mcap::records::MessageHeader {
                    channel_id: channels[m.topic.as_str()],
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.log_time,
                };
                writer.write_to_known_channel(&header, &m.raw).unwrap();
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

/// Allocations of a whole log (create, `iterations` observed as fast as
/// possible, finish) with or without the writer thread.
fn whole_log(path: &std::path::Path, iterations: usize, writer_thread: bool) -> usize {
    let rollouts: Vec<_> = (0..iterations)
        .map(|i| common::rollout(N, 0.5, 0.01, i as u64))
        .collect();
    let infos: Vec<_> = (0..iterations).map(common::iteration_info).collect();
    let (scene, info) = (common::scene(N), common::info());
    count(|| {
        let options = LogOptions {
            writer_thread,
            layout_file: false,
            ..LogOptions::default()
        };
        let mut observer =
            McapObserver::create_with_options(path, true, scene, &info, options).unwrap();
        for ((states, inputs), info) in rollouts.iter().zip(&infos) {
            observer.observe(info, Rollout { states, inputs });
        }
        observer.finish().unwrap();
    })
}

fn writer_thread_adds_no_allocation_per_iteration() {
    let dir = common::scratch_dir("allocations-thread");
    let path = dir.join("log.mcap");
    // Enough iterations that the solve outpaces the writer and waits for it
    // in both runs (the first wait allocates the channel's waiting context).
    let (few, many) = (40, 120);
    let inline = [few, many].map(|n| whole_log(&path, n, false));
    let threaded = [few, many].map(|n| whole_log(&path, n, true));
    println!(
        "whole logs of {few} and {many} iterations: inline {inline:?}, threaded {threaded:?} allocations"
    );
    // The writer thread's first wait on an empty queue allocates the
    // channel's waiting context (two allocations), and whether it ever
    // waits depends on timing; anything per iteration would be 80 or more.
    let extra = (threaded[1] - threaded[0]).abs_diff(inline[1] - inline[0]);
    assert!(
        extra <= 4,
        "the writer thread allocates per iteration: {extra} more"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
