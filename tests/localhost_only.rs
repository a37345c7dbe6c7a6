//! Test idea: `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` must keep every DDS
//! packet on this machine, even when a participant elsewhere is heard. RustDDS
//! binds its multicast listeners to 0.0.0.0, and Linux delivers a group's
//! datagrams from any interface on which some socket of the host joined it
//! (`IP_MULTICAST_ALL`), so a LOCALHOST participant heard a SUBNET one's SPDP
//! from another host and answered it at its LAN address.
//!
//! What it models, inside the test's private network namespace (tests/netns):
//! a veth pair to a second namespace, the other host (10.78.0.2), where a
//! node runs with SUBNET; on this side (10.78.0.1) a bare socket joins the
//! discovery group on the veth (as a `ros2 daemon` or any SUBNET node of
//! this host would) and the test's own participant runs with LOCALHOST. A
//! packet socket on the veth counts what this side sends: no UDP at all.

mod netns;

use formation_keeping::ros_args::discovery_from_env;
use std::net::{Ipv4Addr, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn ip(args: &str) {
    let status = Command::new("ip")
        .args(args.split_whitespace())
        .status()
        .unwrap();
    assert!(status.success(), "ip {args}");
}

/// UDP datagrams sent from and received on interface `ifname`: (sent by
/// this host, received from 10.78.0.2), counted until 3 s after the third
/// received (the other host's discovery announced itself three times, each
/// a chance to answer it), or for at most `span`.
fn count_udp(ifname: &str, span: Duration) -> (u32, u32) {
    // SAFETY: plain socket calls on a descriptor this function owns; every
    // buffer outlives the call it is passed to.
    unsafe {
        // ETH_P_ALL: outgoing packets reach only the taps of every protocol.
        // The socket is made with protocol 0 (it hears nothing) and given
        // ETH_P_ALL with the interface by bind: made with ETH_P_ALL it would
        // queue every interface's packets until bound (loopback's included).
        let proto = (libc::ETH_P_ALL as u16).to_be();
        let fd = libc::socket(libc::AF_PACKET, libc::SOCK_DGRAM, 0);
        assert!(
            fd >= 0,
            "packet socket: {}",
            std::io::Error::last_os_error()
        );
        let name = std::ffi::CString::new(ifname).unwrap();
        let index = libc::if_nametoindex(name.as_ptr());
        assert!(index > 0, "no {ifname}");
        let mut addr: libc::sockaddr_ll = std::mem::zeroed();
        addr.sll_family = libc::AF_PACKET as u16;
        addr.sll_protocol = proto;
        addr.sll_ifindex = index as i32;
        let r = libc::bind(
            fd,
            std::ptr::addr_of!(addr).cast(),
            std::mem::size_of::<libc::sockaddr_ll>() as u32,
        );
        assert_eq!(r, 0, "bind: {}", std::io::Error::last_os_error());
        let timeout = libc::timeval {
            tv_sec: 0,
            tv_usec: 200_000,
        };
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVTIMEO,
            std::ptr::addr_of!(timeout).cast(),
            std::mem::size_of::<libc::timeval>() as u32,
        );
        let (mut sent, mut heard) = (0, 0);
        let mut deadline = Instant::now() + span;
        let mut buf = [0u8; 65536];
        while Instant::now() < deadline {
            let mut from: libc::sockaddr_ll = std::mem::zeroed();
            let mut len = std::mem::size_of::<libc::sockaddr_ll>() as u32;
            let n = libc::recvfrom(
                fd,
                buf.as_mut_ptr().cast(),
                buf.len(),
                0,
                std::ptr::addr_of_mut!(from).cast(),
                &mut len,
            );
            if n < 20
                || from.sll_ifindex != index as i32
                || from.sll_protocol != (libc::ETH_P_IP as u16).to_be()
            {
                continue;
            }
            // IPv4: protocol at byte 9, source at 12..16.
            if buf[9] != libc::IPPROTO_UDP as u8 {
                continue;
            }
            if from.sll_pkttype == libc::PACKET_OUTGOING {
                sent += 1;
            } else if buf[12..16] == [10, 78, 0, 2] {
                heard += 1;
                if heard == 3 {
                    deadline = deadline.min(Instant::now() + Duration::from_secs(3));
                }
            }
        }
        libc::close(fd);
        (sent, heard)
    }
}

#[test]
fn a_localhost_participant_sends_nothing_off_the_machine_when_it_hears_another_host() {
    if !netns::enter(
        "a_localhost_participant_sends_nothing_off_the_machine_when_it_hears_another_host",
    ) {
        return;
    }
    let dir = std::env::temp_dir().join(format!("formation_localhost_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ready = dir.join("ready");
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/config/cumcm_table_a1.yaml");
    // The other host: a follower on SUBNET, every interface of its namespace.
    let script = format!(
        ": > '{}'\n\
         until ip link show eth0 >/dev/null 2>&1; do sleep 0.05; done\n\
         ip link set lo up && ip addr add 10.78.0.2/24 dev eth0 && ip link set eth0 up && \
         ip route add 224.0.0.0/4 dev eth0 || exit 3\n\
         exec '{}' --ros-args --params-file '{params}' -p uav_id:=3 -r __ns:=/fy03 2>'{}'\n",
        ready.display(),
        env!("CARGO_BIN_EXE_follower_node"),
        dir.join("remote.log").display()
    );
    let mut remote = Command::new("unshare")
        .args(["-n", "--", "sh", "-c", &script])
        .env("ROS_DOMAIN_ID", "31")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !ready.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the other host's shell"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    ip(&format!(
        "link add veth0 type veth peer name eth0 netns {}",
        remote.id()
    ));
    ip("addr add 10.78.0.1/24 dev veth0");
    ip("link set veth0 up");
    // IPv6 on the veth would send its own neighbour discovery: not DDS.
    let _ = std::fs::write("/proc/sys/net/ipv6/conf/veth0/disable_ipv6", "1");
    // A socket of this host in the discovery group on the veth.
    let member = UdpSocket::bind("0.0.0.0:0").unwrap();
    member
        .join_multicast_v4(&Ipv4Addr::new(239, 255, 0, 1), &Ipv4Addr::new(10, 78, 0, 1))
        .unwrap();
    // Past the join's own IGMP reports (not UDP, but let them settle).
    std::thread::sleep(Duration::from_millis(500));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (sent, heard) = runtime.block_on(async {
        let discovery = discovery_from_env(Some("LOCALHOST"), None).unwrap();
        let (ctx, _) = formation_keeping::ros::dds::create_context(31, &discovery).unwrap();
        let mut node = ctx
            .new_node(
                ros2_client::NodeName::new("/", "local").unwrap(),
                ros2_client::NodeOptions::new(),
            )
            .unwrap();
        tokio::spawn(node.spinner().unwrap().spin());
        tokio::task::spawn_blocking(|| count_udp("veth0", Duration::from_secs(40)))
            .await
            .unwrap()
    });
    let _ = remote.kill();
    let _ = remote.wait();
    let log = std::fs::read_to_string(dir.join("remote.log")).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        heard >= 3,
        "the other host's discovery reached this one: {log}"
    );
    assert_eq!(
        sent, 0,
        "UDP datagrams sent off the machine under LOCALHOST"
    );
}
