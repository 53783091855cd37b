//! `ROS_STATIC_PEERS` for RustDDS, which has no initial-peers list: a relay of this node's own
//! multicast to the static peers, by unicast.
//!
//! RustDDS sends everything it multicasts to 239.255.0.1: SPDP announcements, SEDP and the
//! built-in endpoints' heartbeats to the metatraffic port `7400+250·domain`, and a writer's
//! samples and heartbeats to every reader that advertises the multicast locator (every RustDDS
//! reader does) to the user-traffic port `7401+250·domain`. Its sender sockets leave
//! `IP_MULTICAST_LOOP` on, so a socket of ours bound to those ports (`SO_REUSEADDR` and
//! `SO_REUSEPORT`, as RustDDS's own listeners) and joined to the group receives the looped-back
//! copy of each datagram, also where the network does not carry multicast. The relay keeps only
//! datagrams whose RTPS header carries this participant's GUID prefix (so two nodes on one host
//! never relay each other's, nor anything that came from elsewhere) and sends each unchanged:
//!
//! - metatraffic to every static peer's SPDP unicast ports `7410+250·domain+2·pid` for
//!   [`PEER_PARTICIPANT_IDS`] participant ids: the remote participants learn ours (and our
//!   unicast locators) from the SPDP, and get our SEDP and built-in heartbeats at once;
//! - user traffic to the unicast locators of the remote readers (at a static peer's address)
//!   that advertise a multicast locator, read from the participant's discovery database every
//!   [`REFRESH`]: what multicast would have delivered to them.
//!
//! Everything else RustDDS sends to a remote participant (ACKNACKs, repairs, a reader's
//! targeted traffic) is unicast already. The remote node's relay does the same towards us.
//! Where multicast does reach the peer, its readers get two copies; RTPS drops the duplicate by
//! sequence number.
//!
//! The relay runs on its own thread (never a control loop's), one SCHED_FIFO priority below
//! the node's loops when they have one (`run.realtime_priority` p: the relay at p − 1, or
//! `SCHED_OTHER` for p = 1), else under the normal scheduler: telemetry to the peers waits for
//! the loops, never the other way round, and does not wait for everything else on the host
//! (under SCHED_OTHER beside loops at FIFO 50 and a busy workstation on the same two cores, the
//! relay fell 1.5 s behind and the workstation's bag lacked the run's last 1,526 states). It
//! waits at most [`POLL_MS`] ms per round, handles at most [`BURST`] datagrams per socket per
//! round, never blocks on a send (a full send buffer drops the datagram, which reliable topics
//! repair), logs send failures at most once per [`LOG_PERIOD`] per kind, and stops when the
//! node is dropped.

use crate::console;
use crate::discovery::EnvError;
use crate::throttle::LogThrottle;
use ros2_client::dds::rustdds::{DomainParticipant, RTPSEntity};
use socket2::{Domain, Protocol, SockAddr, Socket, Type};
use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, SocketAddrV4, ToSocketAddrs, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// RTPS well-known port parameters (RTPS 2.5, 9.6.2.3): PB, DG, PG, d0, d1, d2.
const PB: u16 = 7400;
const DG: u16 = 250;
const PG: u16 = 2;
const D0: u16 = 0;
const D1: u16 = 10;
const D2: u16 = 1;

/// The SPDP multicast port of `domain` (metatraffic multicast).
pub const fn spdp_multicast_port(domain: u16) -> u16 {
    PB + DG * domain + D0
}

/// The user-traffic multicast port of `domain`.
pub const fn user_multicast_port(domain: u16) -> u16 {
    PB + DG * domain + D2
}

/// The SPDP unicast port of participant `pid` in `domain`.
pub const fn spdp_unicast_port(domain: u16, pid: u16) -> u16 {
    PB + DG * domain + D1 + PG * pid
}

/// How many participant ids of each static peer get our SPDP: 0‥3. Jazzy's rmw_fastrtps adds
/// each `ROS_STATIC_PEERS` entry to Fast DDS's initial peers without a port, and under SUBNET
/// leaves the UDP transport's `maxInitialPeersRange` at Fast DDS's default, 4, so a Jazzy node
/// announces itself to participant ids 0‥3 of each peer; so do we. (A fifth node on the peer
/// host is not reached by our SPDP; its own relay's SPDP still reaches ours. Not tested.)
pub const PEER_PARTICIPANT_IDS: u16 = 4;

/// The SPDP multicast group RustDDS uses.
pub const SPDP_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 0, 1);

/// Longest wait of one round of the relay: also how long the node's drop waits for it.
pub const POLL_MS: i32 = 100;

/// Most datagrams taken from one socket per round (then the stop flag and the destinations).
pub const BURST: usize = 256;

/// How often the remote readers are read from the discovery database (a clone of its reader
/// list: cheap at this rate; it bounds how long a newly discovered reader waits for samples).
pub const REFRESH: Duration = Duration::from_millis(250);

/// A failure of one kind is logged at most this often.
pub const LOG_PERIOD: Duration = Duration::from_secs(10);

/// The GUID prefix in the RTPS header of `datagram` ("RTPS", version, vendor, prefix), if it
/// is an RTPS message.
pub fn rtps_guid_prefix(datagram: &[u8]) -> Option<[u8; 12]> {
    if datagram.len() < 20 || &datagram[..4] != b"RTPS" {
        return None;
    }
    let mut prefix = [0u8; 12];
    prefix.copy_from_slice(&datagram[8..20]);
    Some(prefix)
}

/// Where our metatraffic goes: each peer's SPDP unicast ports of participant ids
/// 0‥[`PEER_PARTICIPANT_IDS`].
pub fn metatraffic_destinations(peers: &[Ipv4Addr], domain: u16) -> Vec<SocketAddrV4> {
    peers
        .iter()
        .flat_map(|ip| {
            (0..PEER_PARTICIPANT_IDS)
                .map(move |pid| SocketAddrV4::new(*ip, spdp_unicast_port(domain, pid)))
        })
        .collect()
}

/// A remote reader as the relay sees it: its participant's GUID prefix, whether it advertises
/// a multicast locator, its unicast locators.
pub struct RemoteReader {
    pub prefix: [u8; 12],
    pub multicast: bool,
    pub unicast: Vec<SocketAddr>,
}

/// Where our user traffic goes: the IPv4 unicast locators, at a static peer's address, of the
/// readers of other participants that advertise multicast (sorted, each once).
pub fn user_destinations(
    readers: impl IntoIterator<Item = RemoteReader>,
    own: [u8; 12],
    peers: &[Ipv4Addr],
) -> Vec<SocketAddrV4> {
    let mut out: Vec<SocketAddrV4> = readers
        .into_iter()
        .filter(|r| r.prefix != own && r.multicast)
        .flat_map(|r| r.unicast)
        .filter_map(|a| match a {
            SocketAddr::V4(a) if peers.contains(a.ip()) => Some(a),
            _ => None,
        })
        .collect();
    out.sort();
    out.dedup();
    out
}

/// The IPv4 address of each `ROS_STATIC_PEERS` entry, host names looked up once with `lookup`
/// (its first IPv4 address, as rmw_fastrtps takes). An entry that does not resolve, or only to
/// IPv6 (RustDDS's unicast transport is IPv4-only), is an error naming it.
pub fn resolve_peers(
    entries: &[String],
    lookup: impl Fn(&str) -> io::Result<Vec<IpAddr>>,
) -> Result<Vec<Ipv4Addr>, EnvError> {
    let mut out = Vec::with_capacity(entries.len());
    for entry in entries {
        let addresses = match entry.parse::<IpAddr>() {
            Ok(ip) => vec![ip],
            Err(_) => lookup(entry).map_err(|e| {
                EnvError(format!("ROS_STATIC_PEERS: {entry:?} does not resolve: {e}"))
            })?,
        };
        let v4 = addresses.iter().find_map(|ip| match ip {
            IpAddr::V4(v4) => Some(*v4),
            IpAddr::V6(v6) => v6.to_ipv4_mapped(),
        });
        match v4 {
            Some(ip) if !out.contains(&ip) => out.push(ip),
            Some(_) => {}
            None => {
                return Err(EnvError(format!(
                    "ROS_STATIC_PEERS: {entry:?} has no IPv4 address (RustDDS's unicast transport is IPv4-only)"
                )));
            }
        }
    }
    Ok(out)
}

/// The system resolver (getaddrinfo), for [`resolve_peers`].
pub fn system_lookup(host: &str) -> io::Result<Vec<IpAddr>> {
    Ok((host, 0).to_socket_addrs()?.map(|a| a.ip()).collect())
}

/// The IPv4 addresses of this host's multicast-capable, non-loopback interfaces: where
/// RustDDS (without `with_only_networks`) joins and sends multicast.
fn multicast_interfaces() -> Vec<Ipv4Addr> {
    let mut out = Vec::new();
    let mut list: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills `list` with a linked list that freeifaddrs releases; every node
    // is read only while the list lives, and ifa_addr is checked for null and AF_INET before it
    // is read as a sockaddr_in.
    unsafe {
        if libc::getifaddrs(&mut list) != 0 {
            return out;
        }
        let mut node = list;
        while !node.is_null() {
            let ifa = &*node;
            let flags = ifa.ifa_flags as libc::c_int;
            if !ifa.ifa_addr.is_null()
                && libc::c_int::from((*ifa.ifa_addr).sa_family) == libc::AF_INET
                && flags & libc::IFF_MULTICAST != 0
                && flags & libc::IFF_LOOPBACK == 0
            {
                let sin = &*(ifa.ifa_addr as *const libc::sockaddr_in);
                let ip = Ipv4Addr::from(u32::from_be(sin.sin_addr.s_addr));
                if !out.contains(&ip) {
                    out.push(ip);
                }
            }
            node = ifa.ifa_next;
        }
        libc::freeifaddrs(list);
    }
    out
}

/// A non-blocking socket on `0.0.0.0:port` sharing the port with RustDDS's listener, joined to
/// [`SPDP_GROUP`] on `interfaces`; returns it and how many joins succeeded.
fn capture_socket(port: u16, interfaces: &[Ipv4Addr]) -> io::Result<(UdpSocket, usize)> {
    let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
    socket.set_reuse_address(true)?;
    socket.set_reuse_port(true)?;
    // a 1 kHz node multicasts a few thousand datagrams a second: room for a stalled second
    let _ = socket.set_recv_buffer_size(4 << 20);
    socket.bind(&SockAddr::from(SocketAddrV4::new(
        Ipv4Addr::UNSPECIFIED,
        port,
    )))?;
    let joined = interfaces
        .iter()
        .filter(|ip| socket.join_multicast_v4(&SPDP_GROUP, ip).is_ok())
        .count();
    socket.set_nonblocking(true)?;
    Ok((socket.into(), joined))
}

/// The relay of one node's participant (module docs); stops when dropped.
pub struct StaticPeerRelay {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for StaticPeerRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

struct Relay {
    participant: DomainParticipant,
    own: [u8; 12],
    peers: Vec<Ipv4Addr>,
    meta: UdpSocket,
    user: UdpSocket,
    out: UdpSocket,
    meta_to: Vec<SocketAddrV4>,
    user_to: Vec<SocketAddrV4>,
    node: String,
    throttle: LogThrottle,
}

/// The relay's sockets, bound before the participant exists so that they hold the loopback
/// copies of its very first announcements (RustDDS announces while it is built, then every
/// 10 s: a relay bound later would let the peers wait up to 10 s for it).
pub struct RelaySockets {
    domain: u16,
    meta: UdpSocket,
    user: UdpSocket,
    out: UdpSocket,
}

impl RelaySockets {
    /// Binds the sockets of `domain` (an error if the ports cannot be shared with RustDDS's).
    /// `node` names the node in its log lines.
    pub fn bind(domain: u16, node: &str) -> io::Result<RelaySockets> {
        let interfaces = multicast_interfaces();
        let (meta, joined_meta) = capture_socket(spdp_multicast_port(domain), &interfaces)?;
        let (user, joined_user) = capture_socket(user_multicast_port(domain), &interfaces)?;
        if joined_meta == 0 || joined_user == 0 {
            console::err(format_args!(
                "[WARN] [{node}]: ROS_STATIC_PEERS: no multicast-capable interface to join {SPDP_GROUP} on ({interfaces:?}): the relay only sees what the participant's own joins bring"
            ));
        }
        let out = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0))?;
        out.set_nonblocking(true)?;
        Ok(RelaySockets {
            domain,
            meta,
            user,
            out,
        })
    }
}

impl StaticPeerRelay {
    /// Starts relaying what `participant` (of the sockets' domain) multicasts to `peers`.
    pub fn start(
        sockets: RelaySockets,
        participant: DomainParticipant,
        peers: Vec<Ipv4Addr>,
        node: &str,
    ) -> io::Result<StaticPeerRelay> {
        let own: [u8; 12] = participant
            .guid()
            .prefix
            .as_ref()
            .try_into()
            .map_err(|_| io::Error::other("participant GUID prefix is not 12 bytes"))?;
        let stop = Arc::new(AtomicBool::new(false));
        let mut relay = Relay {
            meta_to: metatraffic_destinations(&peers, sockets.domain),
            user_to: Vec::new(),
            participant,
            own,
            peers,
            meta: sockets.meta,
            user: sockets.user,
            out: sockets.out,
            node: node.to_string(),
            throttle: LogThrottle::new(LOG_PERIOD),
        };
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("static-peers".into())
            .spawn(move || relay.run(&flag))?;
        Ok(StaticPeerRelay {
            stop,
            thread: Some(thread),
        })
    }
}

impl Relay {
    fn run(&mut self, stop: &AtomicBool) {
        use std::os::fd::AsRawFd;
        // This thread inherited the creating thread's policy (a node's run.realtime_priority
        // acts before its participant exists): one FIFO priority below it (lowering is always
        // allowed), SCHED_OTHER below priority 1.
        let mut inherited = libc::sched_param { sched_priority: 0 };
        // SAFETY: valid pointers for the calling thread (pid 0).
        let policy = unsafe {
            if libc::sched_getparam(0, &mut inherited) == 0 {
                libc::sched_getscheduler(0)
            } else {
                libc::SCHED_OTHER
            }
        };
        let (policy, priority) = match (policy, inherited.sched_priority) {
            (libc::SCHED_FIFO, p) if p > 1 => (libc::SCHED_FIFO, p - 1),
            _ => (libc::SCHED_OTHER, 0),
        };
        let below = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: a valid sched_param for the calling thread (pid 0).
        if unsafe { libc::sched_setscheduler(0, policy, &below) } != 0 {
            let e = io::Error::last_os_error();
            self.warn(&format!(
                "ROS_STATIC_PEERS: the relay keeps its inherited scheduling: {e}"
            ));
        }
        let mut buf = vec![0u8; 65536];
        let mut refreshed: Option<Instant> = None;
        while !stop.load(Ordering::Relaxed) {
            if refreshed.is_none_or(|t| t.elapsed() >= REFRESH) {
                self.refresh_user_destinations();
                refreshed = Some(Instant::now());
            }
            let mut fds = [
                libc::pollfd {
                    fd: self.meta.as_raw_fd(),
                    events: libc::POLLIN,
                    revents: 0,
                },
                libc::pollfd {
                    fd: self.user.as_raw_fd(),
                    events: libc::POLLIN,
                    revents: 0,
                },
            ];
            // SAFETY: `fds` is a valid array of two pollfd for the duration of the call.
            let ready = unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, POLL_MS) };
            if ready <= 0 {
                continue; // timeout, or EINTR (a signal): look at the stop flag again
            }
            if fds[0].revents != 0 {
                self.drain(false, &mut buf);
            }
            if fds[1].revents != 0 {
                self.drain(true, &mut buf);
            }
        }
    }

    /// Relays up to [`BURST`] datagrams waiting on the metatraffic or the user socket.
    fn drain(&mut self, user: bool, buf: &mut [u8]) {
        for _ in 0..BURST {
            let socket = if user { &self.user } else { &self.meta };
            let n = match socket.recv_from(buf) {
                Ok((n, _from)) => n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    self.warn(&format!("ROS_STATIC_PEERS: receiving: {e}"));
                    return;
                }
            };
            let datagram = &buf[..n];
            if rtps_guid_prefix(datagram) != Some(self.own) {
                continue;
            }
            let destinations = if user { &self.user_to } else { &self.meta_to };
            let mut failures = Vec::new();
            for to in destinations {
                match self.out.send_to(datagram, to) {
                    Ok(_) => {}
                    // a full send buffer: drop it (reliable topics repair it), never wait
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
                    Err(e) => failures.push(format!("ROS_STATIC_PEERS: sending to {to}: {e}")),
                }
            }
            for failure in failures {
                self.warn(&failure);
            }
        }
    }

    fn refresh_user_destinations(&mut self) {
        let participant = &self.participant;
        // RustDDS unwraps its own lock here: a poisoned participant must not end the relay
        let readers = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            participant.discovered_readers()
        }));
        let Ok(readers) = readers else {
            self.warn("ROS_STATIC_PEERS: the participant's discovery database is unreadable");
            return;
        };
        let remote = readers.into_iter().filter_map(|r| {
            let proxy = r.reader_proxy;
            let prefix: [u8; 12] = proxy.remote_reader_guid.prefix.as_ref().try_into().ok()?;
            Some(RemoteReader {
                prefix,
                multicast: proxy.multicast_locator_list.iter().any(|l| l.is_udp()),
                unicast: proxy
                    .unicast_locator_list
                    .into_iter()
                    .filter(|l| l.is_udp())
                    .map(SocketAddr::from)
                    .collect(),
            })
        });
        self.user_to = user_destinations(remote, self.own, &self.peers);
    }

    fn warn(&mut self, message: &str) {
        if let Some(line) = self.throttle.admit(message, Instant::now()) {
            console::err(format_args!("[WARN] [{}]: {line}", self.node));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_are_the_rtps_well_known_ones() {
        assert_eq!(spdp_multicast_port(0), 7400);
        assert_eq!(user_multicast_port(0), 7401);
        assert_eq!(spdp_unicast_port(0, 0), 7410);
        assert_eq!(spdp_unicast_port(0, 3), 7416);
        assert_eq!(spdp_multicast_port(42), 17900);
        assert_eq!(user_multicast_port(42), 17901);
        assert_eq!(spdp_unicast_port(42, 1), 17912);
        // the highest domain id still fits (discovery::MAX_DOMAIN_ID)
        assert_eq!(
            spdp_unicast_port(crate::discovery::MAX_DOMAIN_ID, PEER_PARTICIPANT_IDS - 1),
            65416
        );
    }

    #[test]
    fn only_rtps_headers_give_a_prefix() {
        let mut datagram = b"RTPS\x02\x04\x01\x12".to_vec();
        datagram.extend(1..=12u8);
        datagram.extend([0x15, 0x05, 0, 0]);
        let mut want = [0u8; 12];
        want.iter_mut().zip(1..=12u8).for_each(|(w, v)| *w = v);
        assert_eq!(rtps_guid_prefix(&datagram), Some(want));
        assert_eq!(rtps_guid_prefix(&datagram[..20]), Some(want));
        assert_eq!(rtps_guid_prefix(&datagram[..19]), None);
        let mut other = datagram.clone();
        other[0] = b'X';
        assert_eq!(rtps_guid_prefix(&other), None);
        assert_eq!(rtps_guid_prefix(b""), None);
    }

    #[test]
    fn metatraffic_goes_to_each_peers_first_participant_ids() {
        let peers = [Ipv4Addr::new(192, 0, 2, 2), Ipv4Addr::new(10, 0, 0, 7)];
        let to = metatraffic_destinations(&peers, 42);
        assert_eq!(to.len(), 2 * PEER_PARTICIPANT_IDS as usize);
        assert_eq!(to[0], "192.0.2.2:17910".parse().unwrap());
        assert_eq!(to[3], "192.0.2.2:17916".parse().unwrap());
        assert_eq!(to[4], "10.0.0.7:17910".parse().unwrap());
        assert!(metatraffic_destinations(&[], 0).is_empty());
    }

    #[test]
    fn user_traffic_goes_to_remote_multicast_readers_at_peers() {
        let own = [1u8; 12];
        let peer = Ipv4Addr::new(192, 0, 2, 2);
        let reader = |prefix: u8, multicast: bool, unicast: &[&str]| RemoteReader {
            prefix: [prefix; 12],
            multicast,
            unicast: unicast.iter().map(|a| a.parse().unwrap()).collect(),
        };
        let readers = vec![
            // two readers of one remote participant: one destination
            reader(2, true, &["192.0.2.2:17911", "127.0.0.1:17911"]),
            reader(2, true, &["192.0.2.2:17911"]),
            reader(3, true, &["192.0.2.2:17913"]),
            // unicast-only readers get our writers' unicast already
            reader(4, false, &["192.0.2.2:17915"]),
            // our own readers, and readers on hosts that are no static peer
            reader(1, true, &["192.0.2.1:17911"]),
            reader(5, true, &["192.0.2.9:17911"]),
        ];
        assert_eq!(
            user_destinations(readers, own, &[peer]),
            [
                "192.0.2.2:17911".parse::<SocketAddrV4>().unwrap(),
                "192.0.2.2:17913".parse().unwrap()
            ]
        );
    }

    #[test]
    fn peers_resolve_once_to_ipv4() {
        let lookup = |host: &str| -> io::Result<Vec<IpAddr>> {
            match host {
                "robot.local" => Ok(vec![
                    "fe80::1".parse().unwrap(),
                    "192.0.2.1".parse().unwrap(),
                ]),
                "v6only.local" => Ok(vec!["2001:db8::1".parse().unwrap()]),
                _ => Err(io::Error::other("Name or service not known")),
            }
        };
        let entries = |list: &[&str]| list.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            resolve_peers(&entries(&["192.0.2.2", "robot.local", "192.0.2.1"]), lookup).unwrap(),
            [Ipv4Addr::new(192, 0, 2, 2), Ipv4Addr::new(192, 0, 2, 1)]
        );
        let error = resolve_peers(&entries(&["192.0.2.2", "nowhere.invalid"]), lookup)
            .unwrap_err()
            .to_string();
        assert!(
            error.starts_with("ROS_STATIC_PEERS: \"nowhere.invalid\" does not resolve")
                && !error.contains('\n'),
            "{error}"
        );
        let error = resolve_peers(&entries(&["v6only.local"]), lookup)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("\"v6only.local\" has no IPv4 address"),
            "{error}"
        );
        assert!(resolve_peers(&entries(&["fe80::1"]), lookup).is_err());
    }
}
