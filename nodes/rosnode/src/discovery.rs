//! DDS participants that honour `ROS_DOMAIN_ID` and `ROS_AUTOMATIC_DISCOVERY_RANGE`.
//!
//! RustDDS discovers peers by SPDP multicast (239.255.0.1) and, with `same_host_loopback`, also
//! by unicast SPDP to `127.0.0.1:7410+250·domain+2·pid` for participant ids 0‥11. `lo` here has
//! no MULTICAST flag, so same-host discovery rides on those unicast announcements. LOCALHOST
//! restricts the participant to 127.0.0.1 (`with_only_networks`): it joins and sends multicast
//! only there and advertises only loopback locators, so nothing leaves the host.
//!
//! `ROS_STATIC_PEERS` (RustDDS 0.15 has no initial-peers list): under SUBNET each node relays
//! its own participant's multicast to the peers by unicast (`crate::static_peers`), so two hosts
//! whose network does not carry multicast still meet. As Jazzy, OFF discovers nothing, static
//! peers included (a warning says they are unused). LOCALHOST with static peers is refused:
//! Jazzy's Fast DDS then announces on every interface, unicast only, which RustDDS cannot do
//! (LOCALHOST advertises 127.0.0.1 only, which no peer can reach). `BALANCEBOT_STATIC_PEERS_RELAY=off`
//! turns the relay off (tests show the difference; a warning says it is off).

use ros2_client::Context;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use std::fmt;
use std::net::{IpAddr, Ipv4Addr};

/// Jazzy's `ROS_AUTOMATIC_DISCOVERY_RANGE`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Only this host, over 127.0.0.1.
    Localhost,
    /// Every interface (Jazzy's default when unset).
    Subnet,
    /// No automatic discovery beyond this process' own participant.
    Off,
}

/// How a node's DDS participant is set up.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DdsConfig {
    pub domain_id: u16,
    pub range: DiscoveryRange,
    /// `ROS_STATIC_PEERS`: addresses or host names (resolved when the node starts).
    pub static_peers: Vec<String>,
    /// Whether static peers get the relay (`BALANCEBOT_STATIC_PEERS_RELAY=off`: not).
    pub static_peers_relay: bool,
}

/// An environment variable with a value ROS 2 would reject.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnvError(pub String);

impl fmt::Display for EnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for EnvError {}

/// Whether `peer` is what ROS 2 takes as a static peer: an IPv4 or IPv6 address or a host name
/// (RFC 1123 labels of letters, digits and '-', dot-separated, at most 253 characters).
fn is_peer_address(peer: &str) -> bool {
    if peer.parse::<IpAddr>().is_ok() {
        return true;
    }
    let label_ok = |label: &str| {
        (1..=63).contains(&label.len())
            && label.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
            && !label.starts_with('-')
            && !label.ends_with('-')
    };
    // A dotted quad that did not parse as an address (300.1.2.3) is a typo, not a host.
    let all_numeric = peer
        .split('.')
        .all(|l| l.chars().all(|c| c.is_ascii_digit()));
    peer.len() <= 253 && !all_numeric && peer.split('.').all(label_ok)
}

/// The highest domain id whose ports fit in 16 bits (as ROS 2 documents for Linux).
pub const MAX_DOMAIN_ID: u16 = 232;

impl DdsConfig {
    /// Reads `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`, the older `ROS_LOCALHOST_ONLY`
    /// and `ROS_STATIC_PEERS` from the process environment.
    pub fn from_env() -> Result<DdsConfig, EnvError> {
        DdsConfig::from_vars(|name| std::env::var(name).ok())
    }

    /// As [`DdsConfig::from_env`], with the variables looked up by `var`.
    pub fn from_vars(var: impl Fn(&str) -> Option<String>) -> Result<DdsConfig, EnvError> {
        let set = |name: &str| {
            var(name)
                .map(|v| v.trim().to_string())
                .filter(|v| !v.is_empty())
        };
        let domain_id = match set("ROS_DOMAIN_ID") {
            None => 0,
            Some(text) => text
                .parse::<u16>()
                .ok()
                .filter(|id| *id <= MAX_DOMAIN_ID)
                .ok_or_else(|| {
                    EnvError(format!(
                        "ROS_DOMAIN_ID={text}: expected an integer in 0..={MAX_DOMAIN_ID}"
                    ))
                })?,
        };
        let range = match set("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref() {
            Some("LOCALHOST") => DiscoveryRange::Localhost,
            Some("SUBNET") | Some("SYSTEM_DEFAULT") => DiscoveryRange::Subnet,
            Some("OFF") => DiscoveryRange::Off,
            Some(other) => {
                return Err(EnvError(format!(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE={other}: expected LOCALHOST, SUBNET or OFF"
                )));
            }
            // Jazzy still honours the deprecated switch when the new variable is unset.
            None if set("ROS_LOCALHOST_ONLY").as_deref() == Some("1") => DiscoveryRange::Localhost,
            None => DiscoveryRange::Subnet,
        };
        let static_peers: Vec<String> = set("ROS_STATIC_PEERS")
            .map(|peers| {
                peers
                    .split(';')
                    .map(str::trim)
                    .filter(|p| !p.is_empty())
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default();
        if let Some(bad) = static_peers.iter().find(|p| !is_peer_address(p)) {
            return Err(EnvError(format!(
                "ROS_STATIC_PEERS: {bad:?} is neither an IP address nor a host name (entries are separated by ';')"
            )));
        }
        if range == DiscoveryRange::Localhost && !static_peers.is_empty() {
            return Err(EnvError(format!(
                "ROS_STATIC_PEERS={}: not supported with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (or ROS_LOCALHOST_ONLY=1): a LOCALHOST node advertises only 127.0.0.1, which a peer cannot reach; use SUBNET",
                static_peers.join(";")
            )));
        }
        let static_peers_relay = !matches!(
            set("BALANCEBOT_STATIC_PEERS_RELAY").as_deref(),
            Some("off") | Some("0")
        );
        Ok(DdsConfig {
            domain_id,
            range,
            static_peers,
            static_peers_relay,
        })
    }

    /// Loopback-only on `domain_id`: what tests and benchmarks use.
    pub fn localhost(domain_id: u16) -> DdsConfig {
        DdsConfig {
            domain_id,
            range: DiscoveryRange::Localhost,
            static_peers: Vec::new(),
            static_peers_relay: true,
        }
    }

    /// Lines worth a warning: settings this implementation cannot honour.
    pub fn warnings(&self) -> Vec<String> {
        let peers = self.static_peers.join(";");
        match self.range {
            _ if self.static_peers.is_empty() => Vec::new(),
            DiscoveryRange::Off => vec![format!(
                "ROS_STATIC_PEERS ({peers}) unused: ROS_AUTOMATIC_DISCOVERY_RANGE=OFF discovers no one (as in Jazzy)"
            )],
            _ if !self.static_peers_relay => vec![format!(
                "ROS_STATIC_PEERS ({peers}) ignored: BALANCEBOT_STATIC_PEERS_RELAY=off"
            )],
            _ => Vec::new(),
        }
    }

    /// The IPv4 addresses the relay sends to (host names resolved now, once): empty unless
    /// SUBNET with static peers and the relay on. An entry that does not resolve is an error
    /// naming it.
    pub fn static_peer_addresses(&self) -> Result<Vec<Ipv4Addr>, EnvError> {
        if self.range != DiscoveryRange::Subnet || !self.static_peers_relay {
            return Ok(Vec::new());
        }
        crate::static_peers::resolve_peers(&self.static_peers, crate::static_peers::system_lookup)
    }

    /// A new DDS participant (one per node: endpoints of one participant only find each other
    /// by multicast) wrapped in a ros2-client [`Context`].
    pub fn create_context(&self) -> Result<Context, ros2_client::CreateError> {
        let loopback = [IpAddr::V4(Ipv4Addr::LOCALHOST)];
        let builder = DomainParticipantBuilder::new(self.domain_id);
        let builder = match self.range {
            DiscoveryRange::Localhost => builder
                .with_only_networks(loopback)
                .same_host_loopback(true),
            DiscoveryRange::Subnet => builder.same_host_loopback(true),
            // Without localhost SPDP peers and with only `lo` (no multicast), nobody is announced.
            DiscoveryRange::Off => builder
                .with_only_networks(loopback)
                .same_host_loopback(false),
        };
        Context::from_domain_participant(builder.build()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(vars: &[(&str, &str)]) -> Result<DdsConfig, EnvError> {
        DdsConfig::from_vars(|name| {
            vars.iter()
                .find(|(n, _)| *n == name)
                .map(|(_, v)| v.to_string())
        })
    }

    #[test]
    fn defaults_are_domain_zero_subnet() {
        let c = config(&[]).unwrap();
        assert_eq!((c.domain_id, c.range), (0, DiscoveryRange::Subnet));
    }

    #[test]
    fn variables_are_honoured() {
        let c = config(&[
            ("ROS_DOMAIN_ID", "42"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
            ("ROS_STATIC_PEERS", "10.0.0.2; host.local"),
        ])
        .unwrap();
        assert_eq!((c.domain_id, c.range), (42, DiscoveryRange::Subnet));
        assert_eq!(c.static_peers, ["10.0.0.2", "host.local"]);
        assert!(c.static_peers_relay && c.warnings().is_empty());
        assert_eq!(
            config(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")])
                .unwrap()
                .range,
            DiscoveryRange::Off
        );
        assert_eq!(
            config(&[("ROS_LOCALHOST_ONLY", "1")]).unwrap().range,
            DiscoveryRange::Localhost
        );
    }

    #[test]
    fn bad_values_are_errors() {
        assert!(config(&[("ROS_DOMAIN_ID", "233")]).is_err());
        assert!(config(&[("ROS_DOMAIN_ID", "-1")]).is_err());
        assert!(config(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "lan")]).is_err());
        for bad in [
            "not a host!",
            "300.1.2.3",
            "192.0.2.9:7400",
            "host_name",
            "-x.local",
        ] {
            let error = config(&[("ROS_STATIC_PEERS", &format!("10.0.0.2;{bad}"))])
                .unwrap_err()
                .to_string();
            assert!(
                error.starts_with("ROS_STATIC_PEERS: ") && error.contains(bad),
                "{bad}: {error}"
            );
        }
        let good = config(&[("ROS_STATIC_PEERS", "192.0.2.1;fe80::1;robot-1.local")]).unwrap();
        assert_eq!(good.static_peers.len(), 3);
    }

    #[test]
    fn static_peers_per_range() {
        // unset: nothing changes (no relay, no warning, nothing to resolve)
        for range in ["SUBNET", "LOCALHOST", "OFF"] {
            let c = config(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", range)]).unwrap();
            assert!(
                c.static_peers.is_empty() && c.warnings().is_empty(),
                "{range}"
            );
            assert!(c.static_peer_addresses().unwrap().is_empty(), "{range}");
        }
        let peers = ("ROS_STATIC_PEERS", "192.0.2.2;192.0.2.3");
        let subnet = config(&[peers]).unwrap();
        assert_eq!(
            subnet.static_peer_addresses().unwrap(),
            [Ipv4Addr::new(192, 0, 2, 2), Ipv4Addr::new(192, 0, 2, 3)]
        );
        // OFF: unused, as in Jazzy, and said so
        let off = config(&[peers, ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")]).unwrap();
        assert!(off.static_peer_addresses().unwrap().is_empty());
        assert!(off.warnings()[0].contains("unused"), "{:?}", off.warnings());
        // LOCALHOST: refused in one line naming both variables
        for localhost in [
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
            ("ROS_LOCALHOST_ONLY", "1"),
        ] {
            let error = config(&[peers, localhost]).unwrap_err().to_string();
            assert!(
                error.starts_with("ROS_STATIC_PEERS=192.0.2.2;192.0.2.3: not supported with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
                    && !error.contains('\n'),
                "{error}"
            );
        }
        // the switch that turns the relay off, for tests that must see the difference
        let no_relay = config(&[peers, ("BALANCEBOT_STATIC_PEERS_RELAY", "off")]).unwrap();
        assert!(no_relay.static_peer_addresses().unwrap().is_empty());
        assert!(no_relay.warnings()[0].contains("ignored"));
        // an IPv6 literal passes the syntax check but has no IPv4 address to relay to
        let v6 = config(&[("ROS_STATIC_PEERS", "fe80::1")]).unwrap();
        assert!(
            v6.static_peer_addresses()
                .unwrap_err()
                .to_string()
                .contains("IPv4")
        );
    }
}
