//! Test idea: two nodes of this package's DDS context, restricted to loopback by
//! `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, find each other and exchange a
//! message on a topic with the package's QoS — inside a private network
//! namespace, so that nothing could leave the machine even if the restriction
//! were wrong.

mod dds_peer;
mod netns;

use dds_peer::DdsPeer;
use formation_keeping::ros::{dds, qos};
use formation_keeping::ros_args::{discovery_from_env, DiscoveryRange};
use formation_keeping::wire::{Field, WireType};
use futures::StreamExt;
use serde::{Deserialize, Serialize};
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Probe {
    round: u32,
    value: f64,
}

impl WireType for Probe {
    const PACKAGE: &'static str = "formation_keeping";
    const NAME: &'static str = "Probe";
    fn fields() -> &'static [Field] {
        &[
            Field {
                name: "round",
                ros_type: "uint32",
            },
            Field {
                name: "value",
                ros_type: "float64",
            },
        ]
    }
}

#[test]
fn localhost_discovery_is_restricted_to_loopback() {
    let d = discovery_from_env(Some("LOCALHOST"), None).unwrap();
    let notes = dds::plan_networks(&d);
    assert_eq!(
        notes.only_networks,
        Some(vec!["127.0.0.1".parse().unwrap()])
    );
    let off = dds::plan_networks(&discovery_from_env(Some("OFF"), None).unwrap());
    assert_eq!(
        off.only_networks, notes.only_networks,
        "OFF never widens the range"
    );
    assert!(!off.warnings.is_empty());
    let subnet = dds::plan_networks(&discovery_from_env(Some("SUBNET"), Some("10.0.0.1")).unwrap());
    assert_eq!(subnet.only_networks, None);
    assert!(subnet
        .warnings
        .iter()
        .any(|w| w.contains("ROS_STATIC_PEERS")));
    assert_eq!(d.range, DiscoveryRange::Localhost);
}

#[test]
fn two_nodes_talk_over_loopback_in_a_private_namespace() {
    if !netns::enter("two_nodes_talk_over_loopback_in_a_private_namespace") {
        return;
    }
    let discovery = discovery_from_env(
        std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .ok()
            .as_deref(),
        None,
    )
    .unwrap();
    assert_eq!(discovery.range, DiscoveryRange::Localhost);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut talker = DdsPeer::with(17, &discovery, "/fy01", "talker");
        let mut listener = DdsPeer::with(17, &discovery, "/fy02", "listener");
        let publisher = talker.publisher::<Probe>("/formation", "probe", &qos::LEADERS);
        let subscription = listener.subscription::<Probe>("/formation", "probe", &qos::LEADERS);
        talker.spin();
        listener.spin();
        // Transient local: published before the reader is matched, still delivered.
        publisher
            .publish(Probe {
                round: 7,
                value: 1.5,
            })
            .unwrap();
        assert_eq!(
            first_sample(&subscription).await,
            Probe {
                round: 7,
                value: 1.5
            }
        );
    });
}

/// Test idea: on a stock Linux host `lo` has no MULTICAST flag, so under
/// LOCALHOST two participants find each other only by the unicast SPDP that
/// RustDDS sends to the first participant ids' ports on 127.0.0.1: 12 of
/// them, so two participants both past the 12th never met (the 20 processes
/// of launch_notes.md among them). 32 now, as Jazzy's Fast DDS probes under
/// LOCALHOST.
#[test]
fn participants_past_the_twelfth_meet_without_loopback_multicast() {
    if !netns::enter("participants_past_the_twelfth_meet_without_loopback_multicast") {
        return;
    }
    // As on a stock host: no multicast on lo, no route for it.
    for args in ["link set lo multicast off", "route del 224.0.0.0/4 dev lo"] {
        let status = std::process::Command::new("ip")
            .args(args.split_whitespace())
            .status()
            .unwrap();
        assert!(status.success(), "ip {args}");
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        // Participant ids 0..=11 taken by idle participants.
        let idle: Vec<DdsPeer> = (0..12)
            .map(|k| DdsPeer::with(18, &localhost_discovery(), "/", &format!("idle_{k}")))
            .collect();
        let mut talker = DdsPeer::with(18, &localhost_discovery(), "/fy01", "talker");
        let mut listener = DdsPeer::with(18, &localhost_discovery(), "/fy02", "listener");
        let publisher = talker.publisher::<Probe>("/formation", "probe", &qos::LEADERS);
        let subscription = listener.subscription::<Probe>("/formation", "probe", &qos::LEADERS);
        talker.spin();
        listener.spin();
        publisher
            .publish(Probe {
                round: 12,
                value: 0.5,
            })
            .unwrap();
        assert_eq!(first_sample(&subscription).await.round, 12);
        drop(idle);
    });
}

/// Open file descriptors of this process.
fn open_fds() -> usize {
    std::fs::read_dir("/proc/self/fd")
        .expect("/proc/self/fd lists this process's descriptors")
        .count()
}

#[test]
fn endpoints_hold_no_file_descriptors_of_their_own() {
    // RustDDS 0.15.1 made a socket pair for every DataReader's and DataWriter's
    // poll channel (four descriptors a reader, two a writer): the one-process
    // 100-UAV demo stopped at the descriptor limit. The vendored copy makes it
    // only for a caller that registers the channel with a poll; the async API
    // never does.
    if !netns::enter("endpoints_hold_no_file_descriptors_of_their_own") {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut peer = DdsPeer::with(18, &localhost_discovery(), "/fy01", "many");
        peer.spin();
        let before = open_fds();
        let mut kept = Vec::new();
        for k in 0..50 {
            let name = format!("probe{k}");
            kept.push((
                peer.publisher::<Probe>("/formation", &name, &qos::LEADERS),
                peer.subscription::<Probe>("/formation", &name, &qos::LEADERS),
            ));
        }
        let grown = open_fds().saturating_sub(before);
        println!("100 endpoints (50 writers, 50 readers) added {grown} descriptors");
        // Before: 300. Now none, but leave room for what the runtime opens.
        assert!(grown < 10, "100 endpoints added {grown} descriptors");
        // And they work: a sample on the last topic arrives.
        let (publisher, subscription) = kept.last().unwrap();
        publisher
            .publish(Probe {
                round: 1,
                value: 2.0,
            })
            .unwrap();
        assert_eq!(first_sample(subscription).await.round, 1);
    });
}

fn localhost_discovery() -> formation_keeping::ros_args::Discovery {
    discovery_from_env(Some("LOCALHOST"), None).unwrap()
}

/// The first sample `subscription` receives, within 10 s.
async fn first_sample(subscription: &ros2_client::Subscription<Probe>) -> Probe {
    let mut stream = Box::pin(subscription.async_stream());
    tokio::time::timeout(Duration::from_secs(10), stream.next())
        .await
        .expect("a sample arrives within 10 s")
        .expect("the stream is open")
        .expect("the sample decodes")
        .0
}

/// Counts RustDDS's "no writer proxy" debug records for user topics: a DATA
/// handed to a reader that never matched its writer.
struct StrayDeliveries {
    stray: std::sync::atomic::AtomicUsize,
}

impl log::Log for StrayDeliveries {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        metadata.target().starts_with("rustdds")
    }
    fn log(&self, record: &log::Record<'_>) {
        let text = record.args().to_string();
        if text.contains("has no writer proxy") && text.contains("stray_") {
            self.stray
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }
    fn flush(&self) {}
}

static STRAY: StrayDeliveries = StrayDeliveries {
    stray: std::sync::atomic::AtomicUsize::new(0),
};

#[test]
fn a_sample_reaches_only_the_readers_that_matched_its_writer() {
    // RTPS writers push DATA to "every reader" of the receiving participant
    // (reader id UNKNOWN). RustDDS 0.15.1 picked the targets by the writer's
    // entity id alone, and entity ids repeat from participant to participant
    // (every process creates its endpoints in the same order): each sample of
    // one UAV's writer was also decoded by the readers matched to the other
    // UAVs' writers of that id, and dropped there. With 100 UAVs a setpoint
    // was handled about ten times by the fake formation and the probe.
    if !netns::enter("a_sample_reaches_only_the_readers_that_matched_its_writer") {
        return;
    }
    log::set_logger(&STRAY).unwrap();
    log::set_max_level(log::LevelFilter::Debug);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        // Two talkers built alike: their first user writers share an entity id.
        let mut alpha = DdsPeer::with(19, &localhost_discovery(), "/fy01", "talker");
        let mut beta = DdsPeer::with(19, &localhost_discovery(), "/fy02", "talker");
        let mut listener = DdsPeer::with(19, &localhost_discovery(), "/fy03", "listener");
        let to_alpha = alpha.publisher::<Probe>("/formation", "stray_alpha", &qos::SETPOINT);
        let to_beta = beta.publisher::<Probe>("/formation", "stray_beta", &qos::SETPOINT);
        let from_alpha =
            listener.subscription::<Probe>("/formation", "stray_alpha", &qos::SETPOINT);
        let from_beta = listener.subscription::<Probe>("/formation", "stray_beta", &qos::SETPOINT);
        alpha.spin();
        beta.spin();
        listener.spin();
        // Best effort: publish until both readers have one of their own.
        let mut alpha_stream = Box::pin(from_alpha.async_stream());
        let mut beta_stream = Box::pin(from_beta.async_stream());
        let (mut got_alpha, mut got_beta) = (None, None);
        for round in 0..500u32 {
            to_alpha.publish(Probe { round, value: 1.0 }).unwrap();
            to_beta.publish(Probe { round, value: 2.0 }).unwrap();
            tokio::time::sleep(Duration::from_millis(20)).await;
            while let Ok(Some(Ok((p, _)))) =
                tokio::time::timeout(Duration::from_millis(1), alpha_stream.next()).await
            {
                got_alpha = Some(p);
            }
            while let Ok(Some(Ok((p, _)))) =
                tokio::time::timeout(Duration::from_millis(1), beta_stream.next()).await
            {
                got_beta = Some(p);
            }
            if got_alpha.is_some() && got_beta.is_some() && round > 20 {
                break;
            }
        }
        // Each reader has only its own writer's samples.
        assert_eq!(got_alpha.map(|p| p.value), Some(1.0));
        assert_eq!(got_beta.map(|p| p.value), Some(2.0));
        let stray = STRAY.stray.load(std::sync::atomic::Ordering::Relaxed);
        println!("samples handed to a reader that did not match their writer: {stray}");
        assert_eq!(
            stray, 0,
            "{stray} samples were handed to a reader of another writer"
        );
    });
}

#[test]
fn a_burst_of_several_writers_leaves_in_one_datagram_and_every_sample_arrives() {
    // The trajectory nodes composed in one process write a tick's setpoints in
    // one burst on one thread that defers its wakes of the event loop
    // (src/bin/uav_nodes.rs); the patched RustDDS then packs the samples bound
    // for one reader's address into one datagram (vendor/rustdds/PATCHED.md).
    // Each of them must still reach its own reader, in order, intact; and
    // without packing the same bursts cost a datagram a sample.
    if !netns::enter("a_burst_of_several_writers_leaves_in_one_datagram_and_every_sample_arrives") {
        return;
    }
    const WRITERS: usize = 10;
    const BURSTS: u32 = 40;
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        // A participant made with packing switched off, for comparison.
        std::env::set_var("RUSTDDS_PACK_DATAGRAMS", "0");
        let mut plain = DdsPeer::with(21, &localhost_discovery(), "/formation", "plain");
        std::env::remove_var("RUSTDDS_PACK_DATAGRAMS");
        let mut talker = DdsPeer::with(21, &localhost_discovery(), "/formation", "talker");
        let mut listener = DdsPeer::with(21, &localhost_discovery(), "/formation", "listener");
        let names: Vec<String> = (0..WRITERS).map(|i| format!("burst_{i:02}")).collect();
        let plain_writers: Vec<_> = names
            .iter()
            .map(|n| plain.publisher::<Probe>("/formation", n, &qos::SETPOINT))
            .collect();
        let writers: Vec<_> = names
            .iter()
            .map(|n| talker.publisher::<Probe>("/formation", n, &qos::SETPOINT))
            .collect();
        let readers: Vec<_> = names
            .iter()
            .map(|n| listener.subscription::<Probe>("/formation", n, &qos::SETPOINT))
            .collect();
        plain.spin();
        talker.spin();
        listener.spin();
        for (w, node) in writers
            .iter()
            .map(|w| (w, &talker.node))
            .chain(plain_writers.iter().map(|w| (w, &plain.node)))
        {
            tokio::time::timeout(Duration::from_secs(10), w.wait_for_subscription(node))
                .await
                .expect("the listener's readers match");
        }
        tokio::time::sleep(Duration::from_millis(300)).await;

        // Each reader's samples, read as they come (the history keeps 5).
        let collectors: Vec<_> = readers
            .into_iter()
            .enumerate()
            .map(|(i, reader)| {
                tokio::spawn(async move {
                    let mut stream = Box::pin(reader.async_stream());
                    let mut read = Vec::new();
                    while let Ok(Some(sample)) =
                        tokio::time::timeout(Duration::from_secs(2), stream.next()).await
                    {
                        let (p, _) = sample.expect("a packed sample decodes");
                        read.push((i, p));
                    }
                    read
                })
            })
            .collect();

        // Bursts from one thread; `defer` chooses whether it defers its wakes.
        let bursts = |writers: &[ros2_client::Publisher<Probe>], defer: bool, first_round: u32| {
            let before = dds_peer::udp_datagrams_sent();
            std::thread::scope(|s| {
                s.spawn(|| {
                    if defer {
                        ros2_client::dds::rustdds::defer_writer_wakes_on_this_thread();
                    }
                    for round in first_round..first_round + BURSTS {
                        for (i, w) in writers.iter().enumerate() {
                            let value = f64::from(round) * 100.0 + i as f64;
                            w.publish(Probe { round, value }).unwrap();
                        }
                        ros2_client::dds::rustdds::flush_deferred_writer_wakes();
                        std::thread::sleep(Duration::from_millis(20));
                    }
                });
            });
            std::thread::sleep(Duration::from_millis(200));
            dds_peer::udp_datagrams_sent() - before
        };
        let unpacked = bursts(&plain_writers, false, 0);
        let undeferred = bursts(&writers, false, 1000);
        let packed = bursts(&writers, true, 2000);

        // Every sample of both runs, each on its own topic, in order.
        for collector in collectors {
            let read = collector.await.unwrap();
            let i = read
                .first()
                .map(|(i, _)| *i)
                .expect("a reader read samples");
            for (_, p) in &read {
                assert_eq!(
                    p.value,
                    f64::from(p.round) * 100.0 + i as f64,
                    "on {}",
                    names[i]
                );
            }
            let rounds: Vec<u32> = read.iter().map(|(_, p)| p.round).collect();
            let expected: Vec<u32> = [0, 1000, 2000]
                .into_iter()
                .flat_map(|first| first..first + BURSTS)
                .collect();
            assert_eq!(rounds, expected, "samples read on {}", names[i]);
        }
        let samples = u64::from(BURSTS) * WRITERS as u64;
        println!(
            "{samples} samples a run, datagrams sent: {unpacked} unpacked, {undeferred} packed \
             without deferring the wakes, {packed} packed and deferred"
        );
        assert!(
            unpacked >= samples,
            "{unpacked} datagrams for {samples} unpacked samples"
        );
        // One a burst, and a few for discovery and the listener.
        assert!(
            packed <= u64::from(BURSTS) + 20,
            "{packed} datagrams for {BURSTS} bursts"
        );
    });
}

/// Reads from `reader` until `want` samples arrived or 3 s passed without one.
async fn read_rounds(
    stream: &mut (impl futures::Stream<Item = ros2_client::ReadResult<(Probe, ros2_client::MessageInfo)>>
              + Unpin),
    want: usize,
) -> Vec<u32> {
    let mut rounds = Vec::new();
    while rounds.len() < want {
        match tokio::time::timeout(Duration::from_secs(3), stream.next()).await {
            Ok(Some(Ok((p, _)))) => rounds.push(p.round),
            Ok(Some(Err(e))) => panic!("a sample did not decode: {e:?}"),
            Ok(None) | Err(_) => break,
        }
    }
    rounds
}

/// Waits until `publisher` has `n` matched readers.
async fn until_matched(
    publisher: &ros2_client::Publisher<Probe>,
    node: &ros2_client::Node,
    n: usize,
) {
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while publisher.get_subscription_count(node) != n {
        assert!(
            std::time::Instant::now() < deadline,
            "{} readers matched, not {n}",
            publisher.get_subscription_count(node)
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The other side's match, seen a little later.
    tokio::time::sleep(Duration::from_millis(300)).await;
}

#[test]
fn readers_and_writers_that_come_and_go_take_the_samples_of_their_matches() {
    // The patched RustDDS finds the readers a sample naming no reader goes to
    // in an index by writer (vendor/rustdds/PATCHED.md, "the readers of a
    // writer's samples"), not by asking every reader. The index must follow
    // every change of the matches: a reader added to a matched writer, a
    // reader gone, a writer gone and another on the same topic.
    if !netns::enter("readers_and_writers_that_come_and_go_take_the_samples_of_their_matches") {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut talker = DdsPeer::with(23, &localhost_discovery(), "/formation", "talker");
        let mut listener = DdsPeer::with(23, &localhost_discovery(), "/formation", "listener");
        // An unrelated reader first, so that the participant has others to skip.
        let _other = listener.subscription::<Probe>("/formation", "churn_other", &qos::BEARINGS);
        let first_writer = talker.publisher::<Probe>("/formation", "churn", &qos::BEARINGS);
        let first_reader = listener.subscription::<Probe>("/formation", "churn", &qos::BEARINGS);
        talker.spin();
        listener.spin();
        let publish = |w: &ros2_client::Publisher<Probe>, rounds: std::ops::RangeInclusive<u32>| {
            for round in rounds {
                w.publish(Probe {
                    round,
                    value: f64::from(round),
                })
                .unwrap();
                std::thread::sleep(Duration::from_millis(5));
            }
        };
        until_matched(&first_writer, &talker.node, 1).await;
        let mut first = Box::pin(first_reader.async_stream());
        publish(&first_writer, 1..=5);
        assert_eq!(
            read_rounds(&mut first, 5).await,
            (1..=5).collect::<Vec<_>>()
        );

        // A second reader of the same writer: its samples reach both.
        let second_reader = listener.subscription::<Probe>("/formation", "churn", &qos::BEARINGS);
        let mut second = Box::pin(second_reader.async_stream());
        until_matched(&first_writer, &talker.node, 2).await;
        publish(&first_writer, 6..=10);
        assert_eq!(
            read_rounds(&mut first, 5).await,
            (6..=10).collect::<Vec<_>>()
        );
        // RustDDS hands a reader what its participant's cache of the topic
        // still holds (rounds 1 to 5); the new samples must follow.
        let mut read = read_rounds(&mut second, 10).await;
        read.retain(|&r| r > 5);
        assert_eq!(read, (6..=10).collect::<Vec<_>>());

        // The first reader gone: the second still takes every sample.
        drop(first);
        drop(first_reader);
        until_matched(&first_writer, &talker.node, 1).await;
        publish(&first_writer, 11..=15);
        assert_eq!(
            read_rounds(&mut second, 5).await,
            (11..=15).collect::<Vec<_>>()
        );

        // The writer gone and another on the topic: its samples reach the reader.
        drop(first_writer);
        let second_writer = talker.publisher::<Probe>("/formation", "churn", &qos::BEARINGS);
        until_matched(&second_writer, &talker.node, 1).await;
        publish(&second_writer, 16..=20);
        assert_eq!(
            read_rounds(&mut second, 5).await,
            (16..=20).collect::<Vec<_>>()
        );
    });
}

#[test]
fn the_acknowledgements_of_several_readers_leave_in_one_datagram() {
    // A sample read by several readers of one participant (the followers of
    // a cluster composed in uav_nodes each read every member's bearings) is
    // acknowledged by each of them. The patched RustDDS packs what one pass
    // of its event loop sends to one address, so the acknowledgements of one
    // datagram go back in one (vendor/rustdds/PATCHED.md); without packing,
    // one a reader.
    if !netns::enter("the_acknowledgements_of_several_readers_leave_in_one_datagram") {
        return;
    }
    const READERS: usize = 8;
    const SAMPLES: u32 = 30;
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut talker = DdsPeer::with(24, &localhost_discovery(), "/formation", "talker");
        std::env::set_var("RUSTDDS_PACK_DATAGRAMS", "0");
        let mut plain = DdsPeer::with(24, &localhost_discovery(), "/formation", "plain");
        std::env::remove_var("RUSTDDS_PACK_DATAGRAMS");
        let mut packed = DdsPeer::with(24, &localhost_discovery(), "/formation", "packed");
        let to_plain = talker.publisher::<Probe>("/formation", "acked_plain", &qos::BEARINGS);
        let to_packed = talker.publisher::<Probe>("/formation", "acked_packed", &qos::BEARINGS);
        let plain_readers: Vec<_> = (0..READERS)
            .map(|_| plain.subscription::<Probe>("/formation", "acked_plain", &qos::BEARINGS))
            .collect();
        let packed_readers: Vec<_> = (0..READERS)
            .map(|_| packed.subscription::<Probe>("/formation", "acked_packed", &qos::BEARINGS))
            .collect();
        talker.spin();
        plain.spin();
        packed.spin();
        until_matched(&to_plain, &talker.node, READERS).await;
        until_matched(&to_packed, &talker.node, READERS).await;
        tokio::time::sleep(Duration::from_millis(500)).await;

        let run = |w: &ros2_client::Publisher<Probe>| {
            let before = dds_peer::udp_datagrams_sent();
            for round in 0..SAMPLES {
                w.publish(Probe { round, value: 0.5 }).unwrap();
                std::thread::sleep(Duration::from_millis(20));
            }
            std::thread::sleep(Duration::from_millis(200));
            dds_peer::udp_datagrams_sent() - before
        };
        let unpacked = run(&to_plain);
        let acked_packed = run(&to_packed);
        for readers in [plain_readers, packed_readers] {
            for r in readers {
                let mut s = Box::pin(r.async_stream());
                let n = usize::try_from(SAMPLES).unwrap();
                assert_eq!(
                    read_rounds(&mut s, n).await,
                    (0..SAMPLES).collect::<Vec<_>>(),
                    "a reader missed samples"
                );
            }
        }
        let samples = u64::from(SAMPLES);
        let readers = READERS as u64;
        println!(
            "{samples} samples to {readers} readers of one participant: {unpacked} datagrams \
             sent with packing off, {acked_packed} with packing"
        );
        // Off: a sample, then an acknowledgement from each reader.
        assert!(
            unpacked >= samples * (1 + readers),
            "{unpacked} datagrams unpacked"
        );
        // On: the sample and one datagram back, and a few for liveliness.
        assert!(
            acked_packed <= samples * 2 + 20,
            "{acked_packed} datagrams for {samples} samples: the acknowledgements were not packed"
        );
    });
}

/// Counts the vendored RustDDS's refusals to make a reassembly buffer: over
/// the sample cap, and over the reader's budget.
struct AssemblyRefusals {
    over_cap: std::sync::atomic::AtomicUsize,
    over_budget: std::sync::atomic::AtomicUsize,
    unmatched: std::sync::atomic::AtomicUsize,
}

impl log::Log for AssemblyRefusals {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        metadata.target().starts_with("rustdds")
    }
    fn log(&self, record: &log::Record<'_>) {
        let text = record.args().to_string();
        if text.contains("MAX_FRAGMENTED_SAMPLE_BYTES") {
            self.over_cap
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        if text.contains("MAX_READER_ASSEMBLY_BYTES") {
            self.over_budget
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        if text.contains("a writer this reader is not matched with: dropped") {
            self.unmatched
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }
    fn flush(&self) {}
}

static ASSEMBLY_REFUSALS: AssemblyRefusals = AssemblyRefusals {
    over_cap: std::sync::atomic::AtomicUsize::new(0),
    over_budget: std::sync::atomic::AtomicUsize::new(0),
    unmatched: std::sync::atomic::AtomicUsize::new(0),
};

/// The SPDP built-in reader and writer (which take fragments from any
/// participant, matched or not).
const SPDP: ([u8; 4], [u8; 4]) = ([0x00, 0x01, 0x00, 0xc7], [0x00, 0x01, 0x00, 0xc2]);

/// One RTPS datagram holding one DATA_FRAG to the SPDP reader: fragment 1 of
/// a sample that claims `sample_bytes`, carrying 4 bytes.
fn forged_data_frag(prefix: [u8; 12], sn: u32, fragment_bytes: u16, sample_bytes: u32) -> Vec<u8> {
    forged_data_frag_to(SPDP, prefix, sn, fragment_bytes, sample_bytes)
}

/// As [`forged_data_frag`], from writer `ids.1` (of the participant
/// `prefix`) to reader `ids.0`.
fn forged_data_frag_to(
    ids: ([u8; 4], [u8; 4]),
    prefix: [u8; 12],
    sn: u32,
    fragment_bytes: u16,
    sample_bytes: u32,
) -> Vec<u8> {
    let mut m = b"RTPS".to_vec();
    m.extend([2, 4, 0x01, 0x0f]);
    m.extend(prefix);
    let mut body = Vec::new();
    body.extend(0u16.to_le_bytes()); // extraFlags
    body.extend(28u16.to_le_bytes()); // octetsToInlineQos
    body.extend(ids.0); // readerId
    body.extend(ids.1); // writerId
    body.extend(0i32.to_le_bytes()); // writerSN high
    body.extend(sn.to_le_bytes()); // writerSN low
    body.extend(1u32.to_le_bytes()); // fragmentStartingNum
    body.extend(1u16.to_le_bytes()); // fragmentsInSubmessage
    body.extend(fragment_bytes.to_le_bytes());
    body.extend(sample_bytes.to_le_bytes());
    body.extend([0u8; 4]); // the payload
    m.push(0x16); // DATA_FRAG
    m.push(0x01); // little endian
    m.extend((body.len() as u16).to_le_bytes());
    m.extend(body);
    m
}

/// This process's resident memory, bytes.
fn resident_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap();
    kb * 1024
}

/// Test idea: RustDDS allocated, and zero-filled, a reassembly buffer of the
/// size a DATA_FRAG claims before any data arrived: one datagram of 60 bytes
/// to any participant's SPDP reader, claiming 4 GiB, took 4.5 GiB (the bitmap
/// included), and 128 more per made-up writer. The vendored copy refuses a
/// sample over 64 MiB, holds at most 256 MiB of reassembly per reader, and
/// 4 MiB of it for writers the reader is not matched with; a user reader
/// takes no fragments of an unmatched writer (any reader took them, by its
/// entity id, until session 27). A participant under such datagrams stays
/// small and goes on working.
#[test]
fn forged_fragment_claims_allocate_nothing_past_the_reassembly_budget() {
    if !netns::enter("forged_fragment_claims_allocate_nothing_past_the_reassembly_budget") {
        return;
    }
    log::set_logger(&ASSEMBLY_REFUSALS).unwrap();
    // Debug: the drops of unmatched writers' fragments are counted too.
    log::set_max_level(log::LevelFilter::Debug);
    const DOMAIN: u16 = 23;
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let mut target = DdsPeer::with(DOMAIN, &localhost_discovery(), "/fy01", "target");
        let subscription = target.subscription::<Probe>("/formation", "after_frags", &qos::LEADERS);
        target.spin();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let before = resident_bytes();
        let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        // The SPDP ports of domain 23: the well-known one and the unicast
        // ones of the first participants (RTPS 9.6.2.3).
        let base = 7400 + 250 * DOMAIN;
        let ports: Vec<u16> = std::iter::once(base)
            .chain((0..4).map(|pid| base + 10 + 2 * pid))
            .collect();
        let send = |datagram: &[u8]| {
            for &port in &ports {
                let _ = socket.send_to(datagram, ("127.0.0.1", port));
            }
        };
        // Over the cap: 4 GiB, in fragments of 4 bytes (the one sent is
        // padded to 4).
        send(&forged_data_frag([7; 12], 1, 4, u32::MAX));
        // Under it, 60 MiB each, from 40 made-up writers: 2.3 GiB claimed.
        for k in 0..40u8 {
            let mut prefix = [9; 12];
            prefix[0] = k;
            send(&forged_data_frag(prefix, 1, 60_000, 60 * 1024 * 1024));
        }
        // As many to the SEDP publications reader, and to the user reader
        // (at its participant's ports: unicast metatraffic and user).
        let reader = subscription.guid().to_bytes();
        let mut user_ports = ports.clone();
        user_ports.extend((0..4).map(|pid| base + 11 + 2 * pid));
        let sedp = ([0x00, 0x00, 0x03, 0xc7], [0x00, 0x00, 0x03, 0xc2]);
        let user_reader: [u8; 4] = reader[12..16].try_into().unwrap();
        let user = (user_reader, [0x00, 0x00, 0x01, 0x02]);
        // A user reader takes no unmatched writer's, of a built-in kind too.
        let built_in_to_user = (user_reader, sedp.1);
        let dropped = || {
            ASSEMBLY_REFUSALS
                .unmatched
                .load(std::sync::atomic::Ordering::Relaxed)
        };
        // The drops of each kind, counted apart.
        let mut drops = Vec::new();
        for ids in [sedp, user, built_in_to_user] {
            let before = dropped();
            for k in 0..40u8 {
                let mut prefix = [11; 12];
                prefix[0] = k;
                let datagram = forged_data_frag_to(ids, prefix, 1, 60_000, 60 * 1024 * 1024);
                for &port in &user_ports {
                    let _ = socket.send_to(&datagram, ("127.0.0.1", port));
                }
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
            drops.push(dropped() - before);
        }
        println!("dropped from unmatched writers: SEDP's {}, a user writer's {}, a built-in kind's to the user reader {}", drops[0], drops[1], drops[2]);
        assert_eq!(drops[0], 0, "discovery's are assembled, within the budget");
        assert!(drops[1] >= 40 && drops[2] >= 40, "{drops:?}");
        tokio::time::sleep(Duration::from_millis(500)).await;
        let grown = resident_bytes().saturating_sub(before);
        let over_cap = ASSEMBLY_REFUSALS
            .over_cap
            .load(std::sync::atomic::Ordering::Relaxed);
        let over_budget = ASSEMBLY_REFUSALS
            .over_budget
            .load(std::sync::atomic::Ordering::Relaxed);
        let unmatched = ASSEMBLY_REFUSALS
            .unmatched
            .load(std::sync::atomic::Ordering::Relaxed);
        println!(
            "resident memory grew {} MiB; refused {over_cap} over the cap, {over_budget} over the \
             budget; dropped {unmatched} from unmatched writers",
            grown >> 20
        );
        assert!(
            unmatched >= 80,
            "the user reader's were dropped: {unmatched}"
        );
        assert!(
            over_cap >= 1,
            "the 4 GiB claim reached the reader and was refused"
        );
        // The SPDP and SEDP claims: each reader's 4 MiB for unmatched
        // writers takes none of 60 MiB.
        assert!(
            over_budget >= 70,
            "claims past the budget were refused: {over_budget}"
        );
        assert!(grown < 64 << 20, "resident memory grew {} MiB", grown >> 20);
        // And the participant works on.
        let mut talker = DdsPeer::with(DOMAIN, &localhost_discovery(), "/fy02", "talker");
        let publisher = talker.publisher::<Probe>("/formation", "after_frags", &qos::LEADERS);
        talker.spin();
        publisher
            .publish(Probe {
                round: 3,
                value: 0.5,
            })
            .unwrap();
        assert_eq!(first_sample(&subscription).await.round, 3);
    });
}
