//! Which senders a network listener takes: an allow list of addresses and CIDR blocks.
//!
//! A listener binds loopback unless told otherwise; one bound to any other address must
//! be given the senders it takes (`--allow 10.0.0.7`, `--allow 10.0.0.0/24`, repeatable or
//! comma-separated in one value so a launch variable can carry a list). An allow list
//! filters, it does not authenticate: UDP source addresses can be forged. Across an
//! untrusted network, use the bridge with TLS and login.

use std::net::{IpAddr, SocketAddr};

use ipnet::IpNet;

/// What was wrong with `--listen` and `--allow`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AllowError {
    #[error(
        "--allow `{0}` is neither an IP address nor a CIDR block (e.g. 10.0.0.7 or 10.0.0.0/24)"
    )]
    Entry(String),
    #[error(
        "udp://{0} is not a loopback address: name the senders it takes with --allow IP|CIDR \
         (an allow list filters, it does not authenticate), or listen on 127.0.0.1"
    )]
    NeedsAllow(SocketAddr),
}

/// The senders a listener takes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AllowList(Vec<IpNet>);

impl AllowList {
    /// Parses `--allow` values: each an address or a block, or several comma-separated.
    pub fn parse<S: AsRef<str>>(values: &[S]) -> Result<Self, AllowError> {
        let mut nets = Vec::new();
        for entry in values
            .iter()
            .flat_map(|v| v.as_ref().split(','))
            .map(str::trim)
            .filter(|e| !e.is_empty())
        {
            let net = entry
                .parse::<IpNet>()
                .or_else(|_| entry.parse::<IpAddr>().map(IpNet::from))
                .map_err(|_| AllowError::Entry(entry.to_string()))?;
            nets.push(net);
        }
        Ok(Self(nets))
    }

    /// Whether a datagram from `ip` is taken.
    pub fn allows(&self, ip: IpAddr) -> bool {
        // A v4 sender seen by a v6 socket arrives as ::ffff:a.b.c.d.
        let ip = ip.to_canonical();
        self.0.iter().any(|net| net.contains(&ip))
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// Whom a listener on `listen` takes: with no allow list, only a loopback listener is
/// allowed (and takes anyone who can reach it, which is this machine); any other address
/// needs the list.
pub fn sender_filter(
    listen: SocketAddr,
    allow: &AllowList,
) -> Result<Option<AllowList>, AllowError> {
    match (allow.is_empty(), listen.ip().is_loopback()) {
        (false, _) => Ok(Some(allow.clone())),
        (true, true) => Ok(None),
        (true, false) => Err(AllowError::NeedsAllow(listen)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(s: &str) -> IpAddr {
        s.parse().unwrap()
    }

    #[test]
    fn addresses_and_blocks_repeated_or_comma_separated() {
        let list = AllowList::parse(&["10.0.0.7", "192.168.1.0/24, fd00::/8"]).unwrap();
        assert!(list.allows(ip("10.0.0.7")));
        assert!(!list.allows(ip("10.0.0.8")));
        assert!(list.allows(ip("192.168.1.200")));
        assert!(!list.allows(ip("192.168.2.1")));
        assert!(list.allows(ip("fd00::1")));
        // A v4 sender on a v6 socket.
        assert!(list.allows(ip("::ffff:10.0.0.7")));
        assert!(AllowList::parse::<&str>(&[]).unwrap().is_empty());
        assert!(AllowList::parse(&[" , "]).unwrap().is_empty());
    }

    #[test]
    fn a_bad_entry_is_named() {
        let e = AllowList::parse(&["10.0.0.7,pepper.local"]).unwrap_err();
        assert_eq!(e, AllowError::Entry("pepper.local".into()));
        assert!(e.to_string().contains("pepper.local"));
        assert!(AllowList::parse(&["10.0.0.0/33"]).is_err());
    }

    #[test]
    fn only_loopback_listens_without_a_list() {
        let none = AllowList::parse::<&str>(&[]).unwrap();
        assert_eq!(
            sender_filter("127.0.0.1:9870".parse().unwrap(), &none),
            Ok(None)
        );
        assert_eq!(
            sender_filter("[::1]:9870".parse().unwrap(), &none),
            Ok(None)
        );
        let e = sender_filter("0.0.0.0:9870".parse().unwrap(), &none).unwrap_err();
        assert!(e.to_string().contains("--allow"), "{e}");
        let some = AllowList::parse(&["10.0.0.7"]).unwrap();
        assert_eq!(
            sender_filter("0.0.0.0:9870".parse().unwrap(), &some),
            Ok(Some(some.clone()))
        );
        // A list on loopback filters too.
        assert_eq!(
            sender_filter("127.0.0.1:9870".parse().unwrap(), &some),
            Ok(Some(some))
        );
    }
}
