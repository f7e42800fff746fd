//! Who may see the page: the rules, pure.
//!
//! - On the loopback (the default, 127.0.0.1) the page is the host's: anyone on this
//!   machine can read the status service anyway.
//! - Anywhere else (the cab's Wi-Fi, the farm's network) it needs TLS and an access
//!   token: a tractor's position and state are the farm's business, and a page on
//!   plain HTTP could be altered on the way to show OK. The server refuses to start
//!   otherwise.
//! - The token is presented once in the address (`?token=…`, a link or a QR code on
//!   the tablet), exchanged for a cookie the page's requests carry (HttpOnly, Secure,
//!   SameSite=Strict), and the address is rewritten without it; scripts may send
//!   `Authorization: Bearer …`. Compared in constant time.

use std::net::SocketAddr;

/// The cookie that carries the token.
pub const COOKIE: &str = "rollwatch_token";

/// The fewest characters a token may have (a guessable token is no token).
pub const MIN_TOKEN_CHARS: usize = 24;

/// How the server is exposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exposure {
    pub listen: SocketAddr,
    pub tls: bool,
    pub token: bool,
}

/// Whether the server may start so, or why not (the words name the fix).
pub fn check_exposure(e: Exposure) -> Result<(), String> {
    if e.listen.ip().is_loopback() {
        return Ok(());
    }
    let mut missing = Vec::new();
    if !e.tls {
        missing.push("--tls-cert and --tls-key");
    }
    if !e.token {
        missing.push("--token-file");
    }
    if missing.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "--listen {}: not the loopback, so the page needs TLS and an access token: {} missing (docs/web.md)",
            e.listen,
            missing.join(" and ")
        ))
    }
}

/// The token of a token file: its first line, trimmed; refused when short or not
/// printable ASCII (it travels in a URL and a cookie).
pub fn parse_token(file_text: &str) -> Result<String, String> {
    let t = file_text.lines().next().unwrap_or("").trim();
    if t.chars().count() < MIN_TOKEN_CHARS {
        return Err(format!(
            "the token has {} characters: at least {MIN_TOKEN_CHARS} (e.g. `head -c 24 /dev/urandom | base64 | tr '+/' '-_'`)",
            t.chars().count()
        ));
    }
    if let Some(c) = t
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | '~')))
    {
        return Err(format!(
            "the token has {c:?}: letters, digits and - _ . ~ only (it goes in an address and a cookie)"
        ));
    }
    Ok(t.to_string())
}

/// `a == b` in time independent of where they differ.
pub fn same_token(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// What a request presents: the `Authorization` header, the `Cookie` header and the
/// query string.
#[derive(Debug, Default, Clone, Copy)]
pub struct Presented<'a> {
    pub authorization: Option<&'a str>,
    pub cookie: Option<&'a str>,
    pub query: Option<&'a str>,
}

/// What to do with a request.
#[derive(Debug, PartialEq, Eq)]
pub enum Decision {
    Allow,
    /// The right token in the address: set the cookie, send the page again without it.
    SetCookieAndRedirect,
    Deny,
}

/// The decision for a request presenting `p` to a server with `token` (`None`: no
/// token needed).
pub fn decide(token: Option<&str>, p: Presented<'_>) -> Decision {
    let Some(token) = token else {
        return Decision::Allow;
    };
    let bearer = p
        .authorization
        .and_then(|h| h.strip_prefix("Bearer "))
        .is_some_and(|t| same_token(t.trim(), token));
    let cookie = p.cookie.is_some_and(|c| {
        c.split(';')
            .filter_map(|kv| kv.trim().split_once('='))
            .any(|(k, v)| k == COOKIE && same_token(v, token))
    });
    if bearer || cookie {
        return Decision::Allow;
    }
    let in_query = p.query.is_some_and(|q| {
        q.split('&')
            .filter_map(|kv| kv.split_once('='))
            .any(|(k, v)| k == "token" && same_token(v, token))
    });
    if in_query {
        Decision::SetCookieAndRedirect
    } else {
        Decision::Deny
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    #[test]
    fn loopback_needs_nothing_and_anything_else_tls_and_a_token() {
        let e = |l: &str, tls, token| Exposure {
            listen: at(l),
            tls,
            token,
        };
        assert!(check_exposure(e("127.0.0.1:8080", false, false)).is_ok());
        assert!(check_exposure(e("[::1]:8080", false, false)).is_ok());
        let err = check_exposure(e("0.0.0.0:8080", false, false)).unwrap_err();
        assert!(
            err.contains("--tls-cert and --tls-key and --token-file"),
            "{err}"
        );
        let err = check_exposure(e("192.168.4.1:8443", true, false)).unwrap_err();
        assert!(err.contains("--token-file missing"), "{err}");
        assert!(check_exposure(e("192.168.4.1:8443", true, true)).is_ok());
    }

    #[test]
    fn a_token_is_long_and_plain() {
        assert!(parse_token("short\n").unwrap_err().contains("at least 24"));
        assert!(parse_token("abcdefghijklmnopqrstuvwxyz0123;x").is_err());
        assert_eq!(
            parse_token("  abcdefghijklmnopqrstuvwxyz0123  \nsecond line").unwrap(),
            "abcdefghijklmnopqrstuvwxyz0123"
        );
    }

    #[test]
    fn the_token_in_a_header_a_cookie_or_the_address() {
        let t = Some("abcdefghijklmnopqrstuvwxyz0123");
        let p = |authorization, cookie, query| Presented {
            authorization,
            cookie,
            query,
        };
        assert_eq!(decide(None, p(None, None, None)), Decision::Allow);
        assert_eq!(decide(t, p(None, None, None)), Decision::Deny);
        assert_eq!(
            decide(
                t,
                p(Some("Bearer abcdefghijklmnopqrstuvwxyz0123"), None, None)
            ),
            Decision::Allow
        );
        assert_eq!(
            decide(
                t,
                p(
                    None,
                    Some("a=b; rollwatch_token=abcdefghijklmnopqrstuvwxyz0123"),
                    None
                )
            ),
            Decision::Allow
        );
        assert_eq!(
            decide(
                t,
                p(None, None, Some("x=1&token=abcdefghijklmnopqrstuvwxyz0123"))
            ),
            Decision::SetCookieAndRedirect
        );
        // Wrong, a prefix, another cookie's value: denied.
        assert_eq!(
            decide(
                t,
                p(Some("Bearer abcdefghijklmnopqrstuvwxyz012"), None, None)
            ),
            Decision::Deny
        );
        assert_eq!(
            decide(
                t,
                p(None, Some("other=abcdefghijklmnopqrstuvwxyz0123"), None)
            ),
            Decision::Deny
        );
        assert_eq!(
            decide(
                t,
                p(None, None, Some("token=abcdefghijklmnopqrstuvwxyz0124"))
            ),
            Decision::Deny
        );
    }
}
