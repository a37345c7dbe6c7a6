"""Writes docs/soak.md from a soak run's directory (benches/soak.sh): the
processes' resident memory, threads and open files over time, and every
reliable topic's samples sent against those received, from the per-topic counts
each node logs when it stops.

    python3 benches/soak_report.py WORKDIR DURATION_S WARMUP_S > docs/soak.md
"""

import csv
import re
import sys
from collections import defaultdict
from pathlib import Path

# rcutils' console format, "[INFO] [<time>] [fy03.follower_node]: ..." (before
# session 24 the nodes printed "[INFO] [/fy03/follower_node]: ...").
LINE = re.compile(
    r"\[INFO\] (?:\[[0-9.]+\] )?\[([^\]]+)\]: samples received: (.*) \| samples published: (.*)$"
)


def fqn(logger):
    """A node's fully qualified name from its logger name (fy03.follower_node)."""
    return logger if logger.startswith("/") else "/" + logger.replace(".", "/")


def counts(text):
    out = {}
    if text.strip() == "-":
        return out
    for pair in text.split():
        topic, n = pair.rsplit("=", 1)
        out[topic] = int(n)
    return out


def read_counts(work):
    """{node fqn: (received, published)} from every log of the run."""
    nodes = {}
    for log in sorted(work.glob("*.log")):
        for line in log.read_text(errors="replace").splitlines():
            m = LINE.search(line)
            if m:
                nodes[fqn(m.group(1))] = (counts(m.group(2)), counts(m.group(3)))
    return nodes


def uav(topic):
    m = re.match(r"/fy(\d+)/", topic)
    return int(m.group(1)) if m else None


def subscribers(topic, nodes):
    """The nodes that subscribe `topic` in the soak's configuration."""
    followers = [n for n in nodes if n.endswith("/follower_node")]
    cluster = lambda n: uav(n + "/") // 10  # noqa: E731 (cluster c is FY(10c)..FY(10c+9))
    if topic == "/formation/leaders":
        return ["/fake_formation_node"]
    m = re.fullmatch(r"/formation/cluster_(\d+)/leaders", topic)
    if m:
        return [f for f in followers if cluster(f) == int(m.group(1))]
    if topic == "/formation/fixes":
        return ["/fake_formation_node"]
    u = uav(topic)
    if u is None:
        # Counted together by the receivers ("(other_uavs)/..."): samples
        # naming UAVs the receiver does not subscribe to, sent by no node.
        return []
    if topic.endswith("/bearings"):
        return ["/leader_assignment_node"] + [f for f in followers if cluster(f) == u // 10]
    if topic.endswith("/target"):
        # The cluster's followers learn the moves from the leader's
        # assignments (member_targets), not from each member's topic.
        return ["/leader_assignment_node", f"/fy{u:02d}/trajectory_node"]
    if topic.endswith("/setpoint"):
        return ["/fake_formation_node"]
    if topic.endswith("/planned_path"):
        # The other trajectory nodes of the cluster (the separation check).
        return [n for n in nodes if n.endswith("/trajectory_node")
                and cluster(n) == u // 10 and uav(n + "/") != u]
    return []


def family(topic):
    return re.sub(r"/cluster_\d+/", "/cluster_NN/", re.sub(r"/fy\d+/", "/fyNN/", topic))


def main():
    work, duration_s, warmup_s = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    rows = list(csv.DictReader(open(work / "samples.csv")))
    by_proc = defaultdict(list)
    for r in rows:
        if r["rss_kb"]:
            by_proc[r["process"]].append(r)
    nodes = read_counts(work)
    print("# Soak: 20 UAVs, 50 Hz setpoints\n")
    print("Written by `benches/soak.sh` (then `benches/soak_report.py`); do not edit by hand.\n")
    print(f"Table A1 copied into 2 clusters (FY00..FY19: 18 ring UAVs, each a `uav_nodes`"
          f" process with its follower and its trajectory node at 50 Hz, and the 2 centres,"
          f" which only transmit), the fake formation and the leader: 20 processes over"
          f" RustDDS on loopback in a private network namespace, a round every 1.5 s,"
          f" 0.1 deg bearing noise, release build, {duration_s} s. VmRSS, threads and"
          f" open file descriptors are read from /proc every 10 s. \"start\" is the first"
          f" sample after {warmup_s} s of warm-up (the estimators' window of 64 rounds"
          f" takes 96 s to fill, so memory may legitimately grow until then); \"end\" is"
          f" the last sample.\n")
    print("## Processes\n")
    print("| process | RSS at ~60 s | RSS start | RSS end | growth | threads start / end | fds start / end |")
    print("|---|---|---|---|---|---|---|")
    worst = (0.0, "")
    grew = []
    def key(name):
        return (0 if not name.startswith("fy") else 1, name)
    for name in sorted(by_proc, key=key):
        rs = by_proc[name]
        at60 = next((r for r in rs if int(r["t_s"]) >= 60), rs[-1])
        start = next((r for r in rs if int(r["t_s"]) >= warmup_s), rs[-1])
        end = rs[-1]
        growth = 100.0 * (int(end["rss_kb"]) - int(start["rss_kb"])) / int(start["rss_kb"])
        if growth > worst[0]:
            worst = (growth, name)
        if end["threads"] != start["threads"] or end["fds"] != start["fds"]:
            grew.append(name)
        print(f"| {name} | {int(at60['rss_kb']) / 1024:.1f} MiB | {int(start['rss_kb']) / 1024:.1f} MiB"
              f" (t={start['t_s']} s) | {int(end['rss_kb']) / 1024:.1f} MiB (t={end['t_s']} s)"
              f" | {growth:+.2f} % | {start['threads']} / {end['threads']} | {start['fds']} / {end['fds']} |")
    print()
    print(f"Largest RSS growth from start to end: {worst[0]:+.2f} % ({worst[1] or 'none'});"
          f" processes whose threads or open files changed: {', '.join(grew) or 'none'}.\n")

    print("## Samples per topic\n")
    print("Every node logs, when it stops, how many samples it published and received per"
          " topic. A topic's expected deliveries are, per publisher, its samples times the"
          " nodes that subscribe it (in this configuration). The leader is stopped first,"
          " 3 s before the others, so no round is in flight at the end.\n")
    print("| topic | QoS | samples sent | subscribers | deliveries expected | received | lost | extra |")
    print("|---|---|---|---|---|---|---|---|")
    sent = defaultdict(int)
    for _, (_, pub) in nodes.items():
        for t, n in pub.items():
            sent[t] += n
    fam = defaultdict(lambda: [0, set(), 0, 0, 0, 0])
    shortfalls = []
    for t, n in sorted(sent.items()):
        subs = subscribers(t, nodes)
        f = fam[family(t)]
        f[0] += n
        for s in subs:
            got = nodes.get(s, ({}, {}))[0].get(t, 0)
            f[1].add(s)
            f[2] += n
            f[3] += got
            if got < n:
                f[4] += n - got
                shortfalls.append((t, s, n, got))
            else:
                f[5] += got - n
    qos = {"/formation/leaders": "reliable, transient local",
           "/formation/cluster_NN/leaders": "reliable, transient local", "/fyNN/bearings": "reliable",
           "/fyNN/target": "reliable, transient local", "/formation/fixes": "reliable",
           "/fyNN/setpoint": "best effort (no guarantee)", "/formation/truth": "reliable, transient local",
           "/fyNN/planned_path": "reliable, transient local"}
    for name, (n, subs, expected, got, lost, extra) in sorted(fam.items()):
        print(f"| `{name}` | {qos.get(name, '?')} | {n} | {len(subs)} | {expected} | {got} | {lost} | {extra} |")
    print()
    reliable_short = [s for s in shortfalls if not s[0].endswith("/setpoint")]
    if reliable_short:
        print("Reliable samples lost (topic, subscriber, sent, received):\n")
        for t, s, n, got in reliable_short:
            print(f"- `{t}` at `{s}`: {n} sent, {got} received")
        print()
    else:
        print("No reliable-topic sample was lost: every subscriber received every sample"
              " published on every reliable topic it subscribes.\n")
    missing = [n for n in ["/leader_assignment_node", "/fake_formation_node"] if n not in nodes]
    followers = [n for n in nodes if n.endswith("/follower_node")]
    print(f"Nodes that logged their counts: {len(nodes)} (followers {len(followers)})"
          f"{'; missing: ' + ', '.join(missing) if missing else ''}.")


main()
