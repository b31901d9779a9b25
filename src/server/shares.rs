//! Fair shares: how many sessions, streams, jobs and connections one client
//! may hold, so that no client can take every place. A client is its bearer
//! token when tokens are on, else the address it connects from (always the
//! address for connections, which are counted before any request).

use std::collections::HashMap;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use axum::extract::{ConnectInfo, FromRequestParts};
use axum::http::request::Parts;

use super::error::ApiError;

/// Who a request counts against.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Client(String);

impl Client {
    /// The client holding `token` (kept as a hash, never as the token).
    pub fn with_token(token: &str) -> Client {
        let mut h = DefaultHasher::new();
        token.hash(&mut h);
        Client(format!("token {:016x}", h.finish()))
    }

    /// The client a trusted proxy forwards for: the last `X-Forwarded-For`
    /// entry, which the proxy itself appended.
    pub fn forwarded(headers: &axum::http::HeaderMap) -> Option<Client> {
        let last = headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .next_back()?;
        let ip: std::net::IpAddr = last.trim().parse().ok()?;
        Some(Client(format!("address {ip}")))
    }

    /// The client's name in shared keys: a token's hash, or an address.
    pub fn key(&self) -> &str {
        &self.0
    }

    /// The client connecting from `addr` (none: a router driven without a socket).
    pub fn at(addr: Option<SocketAddr>) -> Client {
        match addr {
            Some(a) => Client(format!("address {}", a.ip())),
            // A router driven without a socket (tests, tools).
            None => Client("local".into()),
        }
    }
}

impl<S: Send + Sync> FromRequestParts<S> for Client {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Client, Self::Rejection> {
        if let Some(client) = parts.extensions.get::<Client>() {
            return Ok(client.clone());
        }
        let addr = parts
            .extensions
            .get::<ConnectInfo<SocketAddr>>()
            .map(|c| c.0);
        Ok(Client::at(addr))
    }
}

/// What a client holds of one kind of place.
pub struct Shares {
    kind: &'static str,
    flag: &'static str,
    per_client: usize,
    held: Mutex<HashMap<Client, usize>>,
}

/// One place held; given back when dropped.
pub struct Share {
    shares: Arc<Shares>,
    client: Client,
}

impl Shares {
    /// At most `per_client` places of `kind` (named in errors with the flag
    /// that sets it) per client.
    pub fn new(kind: &'static str, flag: &'static str, per_client: usize) -> Arc<Shares> {
        Arc::new(Shares {
            kind,
            flag,
            per_client: per_client.max(1),
            held: Mutex::new(HashMap::new()),
        })
    }

    /// A place for `client`, or 429 when it holds its share.
    pub fn take(self: &Arc<Self>, client: &Client) -> Result<Share, ApiError> {
        let mut held = self.held.lock().unwrap_or_else(|e| e.into_inner());
        let n = held.entry(client.clone()).or_insert(0);
        if *n >= self.per_client {
            return Err(ApiError::TooManyRequests(format!(
                "this client holds its share of {} {} ({}); end one first",
                self.per_client, self.kind, self.flag
            )));
        }
        *n += 1;
        Ok(Share {
            shares: self.clone(),
            client: client.clone(),
        })
    }

    /// Places `client` holds now.
    #[cfg(test)]
    fn held_by(&self, client: &Client) -> usize {
        let held = self.held.lock().unwrap_or_else(|e| e.into_inner());
        held.get(client).copied().unwrap_or(0)
    }
}

impl Drop for Share {
    fn drop(&mut self) {
        let mut held = self.shares.held.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = held.get_mut(&self.client) {
            *n -= 1;
            if *n == 0 {
                held.remove(&self.client);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_holds_at_most_its_share_and_gets_places_back() {
        let shares = Shares::new("sessions", "--max-sessions-per-client", 2);
        let (a, b) = (Client("a".into()), Client("b".into()));
        let first = shares.take(&a).unwrap();
        let _second = shares.take(&a).unwrap();
        let e = shares.take(&a).err().unwrap().to_string();
        assert!(e.contains("share of 2 sessions"), "{e}");
        assert!(shares.take(&b).is_ok(), "another client is not held back");
        drop(first);
        assert_eq!(shares.held_by(&a), 1);
        assert!(shares.take(&a).is_ok());
        assert_ne!(Client::with_token("x"), Client::with_token("y"));
    }
}
