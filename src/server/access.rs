//! Who may use the service: the `--allowed-origins` list, for WebSocket
//! upgrades and CORS alike, and the optional bearer tokens of `--token-file`.
//!
//! * A request without `Origin` (curl, scripts, other services) passes the
//!   origin rule; so does a page of the service itself and a listed one.
//! * A listed origin gets CORS headers; its preflight (`OPTIONS`) is 204. A
//!   preflight or a state-changing request (POST, PUT, PATCH, DELETE) from
//!   any other origin is 403, so no web page can start work on a service
//!   that listens on a private address.
//! * With tokens, every `/v1/...` route needs `Authorization: Bearer TOKEN`
//!   (401 otherwise). Browsers cannot set headers on a WebSocket, so an
//!   upgrade may carry the token as the subprotocol `bearer.TOKEN` beside
//!   [`SUBPROTOCOL`], the one the server selects.

use std::path::{Path, PathBuf};
use std::time::Duration;

use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderName, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tower_http::cors::{AllowOrigin, CorsLayer};

use super::AppState;
use super::error::ApiError;
use super::shares::Client;

/// The WebSocket subprotocol of the stream; selected whenever a client offers it.
pub const SUBPROTOCOL: &str = "glovetrack";

/// Prefix of the subprotocol entry that carries a token: `bearer.TOKEN`.
const SUBPROTOCOL_TOKEN_PREFIX: &str = "bearer.";

/// How long a browser may cache a preflight's answer.
const PREFLIGHT_MAX_AGE: Duration = Duration::from_secs(3600);

const REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// The response headers a page may read: where a new session or job is,
/// how long to wait, the token challenge and the request id.
const EXPOSED: [HeaderName; 4] = [
    header::LOCATION,
    header::RETRY_AFTER,
    header::WWW_AUTHENTICATE,
    REQUEST_ID,
];

/// Whether a page from `origin` may use the service: no `Origin` (not a
/// browser), the service's own origin, or one on the allow-list (`*`: any).
pub fn origin_allowed(origin: Option<&str>, host: Option<&str>, allowed: &[String]) -> bool {
    let Some(origin) = origin else { return true };
    let same_origin = host.is_some_and(|h| {
        origin
            .strip_prefix("http://")
            .or_else(|| origin.strip_prefix("https://"))
            == Some(h)
    });
    same_origin
        || allowed
            .iter()
            .any(|a| a == "*" || a.eq_ignore_ascii_case(origin))
}

/// Refuses (403) a request whose `Origin` [`origin_allowed`] does not
/// allow; `action` says what it may not do. An `Origin` that is not text
/// counts as not allowed.
pub fn check_origin(headers: &HeaderMap, allowed: &[String], action: &str) -> Result<(), ApiError> {
    let Some(origin) = headers.get(header::ORIGIN) else {
        return Ok(());
    };
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok());
    match origin.to_str() {
        Ok(o) if origin_allowed(Some(o), host, allowed) => Ok(()),
        _ => Err(ApiError::Forbidden(format!(
            "origin {:?} may not {action}; add it to --allowed-origins",
            String::from_utf8_lossy(origin.as_bytes())
        ))),
    }
}

/// CORS for the allowed origins: the origin echoed, the methods and headers
/// the API takes, and the response headers a client needs to read.
pub fn cors(allowed: &[String]) -> CorsLayer {
    let allowed = allowed.to_vec();
    CorsLayer::new()
        .allow_origin(AllowOrigin::predicate(move |origin, request| {
            let host = request
                .headers
                .get(header::HOST)
                .and_then(|v| v.to_str().ok());
            origin_allowed(origin.to_str().ok(), host, &allowed)
        }))
        .allow_methods([Method::GET, Method::POST, Method::DELETE])
        .allow_headers([header::CONTENT_TYPE, header::AUTHORIZATION, REQUEST_ID])
        .expose_headers(EXPOSED)
        .max_age(PREFLIGHT_MAX_AGE)
}

/// Middleware outside [`cors`]: refuses preflights and state-changing
/// requests from origins that are not allowed, and answers the preflights
/// it lets through with 204 (the CORS layer answers them 200, with no body).
pub async fn guard_origin(State(app): State<AppState>, request: Request, next: Next) -> Response {
    let method = request.method().clone();
    let guarded = matches!(
        method,
        Method::OPTIONS | Method::POST | Method::PUT | Method::PATCH | Method::DELETE
    );
    if guarded
        && let Err(e) = check_origin(
            request.headers(),
            &app.config.allowed_origins,
            "make this request",
        )
    {
        return e.into_response();
    }
    let mut response = next.run(request).await;
    if method == Method::OPTIONS && response.status() == StatusCode::OK {
        *response.status_mut() = StatusCode::NO_CONTENT;
        // The CORS layer lists the exposed headers on actual responses only;
        // listing them on the preflight too does no harm and helps clients
        // that look for them there.
        let headers = response.headers_mut();
        if headers.contains_key(header::ACCESS_CONTROL_ALLOW_ORIGIN) {
            let exposed = EXPOSED.each_ref().map(HeaderName::as_str).join(", ");
            if let Ok(value) = HeaderValue::from_str(&exposed) {
                headers.insert(header::ACCESS_CONTROL_EXPOSE_HEADERS, value);
            }
        }
    }
    response
}

/// Middleware inside [`cors`] (so a refusal carries CORS headers and a page
/// can read it): with tokens, every `/v1/...` request but a preflight needs one.
pub async fn require_token(State(app): State<AppState>, request: Request, next: Next) -> Response {
    let Some(tokens) = &app.tokens else {
        return next.run(request).await;
    };
    let path = request.uri().path();
    let api = path == "/v1" || path.starts_with("/v1/");
    if !api || request.method() == Method::OPTIONS {
        return next.run(request).await;
    }
    let offered: Vec<&str> = offered_tokens(request.headers()).collect();
    if let Some(token) = offered.iter().find(|t| tokens.accepts(t)) {
        // The token, not the address, is the client of the fair shares.
        let client = Client::with_token(token);
        let mut request = request;
        request.extensions_mut().insert(client);
        return next.run(request).await;
    }
    let detail = if offered.is_empty() {
        "this route needs a token: send Authorization: Bearer TOKEN \
         (on a WebSocket, offer the subprotocol bearer.TOKEN beside glovetrack)"
    } else {
        "the token is not one this service accepts"
    };
    ApiError::Unauthorized(detail.into()).into_response()
}

/// The tokens a request offers: the `Authorization: Bearer` credentials and,
/// on a WebSocket upgrade, the `bearer.` subprotocol entries.
fn offered_tokens(headers: &HeaderMap) -> impl Iterator<Item = &str> {
    let texts = |name| {
        headers
            .get_all(name)
            .into_iter()
            .filter_map(|v| v.to_str().ok())
    };
    let bearer = texts(header::AUTHORIZATION).filter_map(|v| {
        let (scheme, credentials) = v.trim().split_once(' ')?;
        scheme
            .eq_ignore_ascii_case("bearer")
            .then(|| credentials.trim())
    });
    let upgrade = headers
        .get(header::UPGRADE)
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"websocket"));
    let subprotocols = texts(header::SEC_WEBSOCKET_PROTOCOL)
        .filter(move |_| upgrade)
        .flat_map(|v| v.split(','))
        .filter_map(|p| p.trim().strip_prefix(SUBPROTOCOL_TOKEN_PREFIX));
    bearer.chain(subprotocols)
}

/// The bearer tokens of a token file.
pub struct Tokens(Vec<String>);

/// Says how many tokens there are, never what they are (logs may show it).
impl std::fmt::Debug for Tokens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tokens({} tokens)", self.0.len())
    }
}

/// Why a token file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TokenFileError {
    #[error("token file {path}: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("token file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// Whether `c` may appear in a token: the characters of an RFC 6750 bearer
/// token, which also keep it one header value.
fn token_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || "-._~+/=".contains(c)
}

impl Tokens {
    /// Reads a token file: one token a line; blank lines and lines starting
    /// with `#` are skipped.
    pub fn load(path: &Path) -> Result<Tokens, TokenFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| TokenFileError::Unreadable {
            path: path.to_path_buf(),
            source,
        })?;
        Tokens::parse(&text).map_err(|message| TokenFileError::Invalid {
            path: path.to_path_buf(),
            message,
        })
    }

    /// The tokens of a token file's text; the error names the line, never the token.
    pub fn parse(text: &str) -> Result<Tokens, String> {
        let mut tokens = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            if !line.chars().all(token_char) {
                return Err(format!(
                    "line {}: a token may hold only letters, digits and - . _ ~ + / =",
                    i + 1
                ));
            }
            tokens.push(line.to_string());
        }
        if tokens.is_empty() {
            return Err("holds no token (one a line; # starts a comment)".into());
        }
        Ok(Tokens(tokens))
    }

    /// How many tokens hold `/` or `=`: valid in `Authorization`, but not in a
    /// WebSocket subprotocol, so a browser cannot offer them on a stream.
    pub fn not_for_subprotocols(&self) -> usize {
        self.0.iter().filter(|t| t.contains(['/', '='])).count()
    }

    /// Whether `candidate` is one of the tokens. Each comparison takes the
    /// same time however much of a guess is right, and every token is
    /// compared, so timing tells an attacker nothing but the lengths.
    pub fn accepts(&self, candidate: &str) -> bool {
        self.0.iter().fold(false, |found, token| {
            found | constant_time_eq::constant_time_eq(token.as_bytes(), candidate.as_bytes())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origins_are_allowed_when_absent_same_origin_or_listed() {
        let listed = vec!["https://glove.example".to_string()];
        assert!(
            origin_allowed(None, Some("h:8080"), &[]),
            "non-browser clients send no Origin"
        );
        assert!(origin_allowed(Some("http://h:8080"), Some("h:8080"), &[]));
        assert!(origin_allowed(Some("https://h:8080"), Some("h:8080"), &[]));
        assert!(origin_allowed(
            Some("https://GLOVE.example"),
            Some("h"),
            &listed
        ));
        assert!(!origin_allowed(
            Some("https://evil.example"),
            Some("h:8080"),
            &listed
        ));
        assert!(!origin_allowed(
            Some("http://h:8080.evil.example"),
            Some("h:8080"),
            &[]
        ));
        assert!(!origin_allowed(Some("null"), Some("h"), &listed));
        assert!(origin_allowed(
            Some("https://any.example"),
            Some("h"),
            &["*".to_string()]
        ));
    }

    #[test]
    fn an_origin_header_that_is_not_text_is_refused() {
        let mut headers = HeaderMap::new();
        headers.insert(header::HOST, "h:8080".parse().unwrap());
        assert!(check_origin(&headers, &[], "x").is_ok());
        headers.insert(
            header::ORIGIN,
            HeaderValue::from_bytes(b"http://h\xff").unwrap(),
        );
        assert!(check_origin(&headers, &["*".into()], "x").is_err());
    }

    #[test]
    fn a_token_file_skips_comments_and_blank_lines_and_refuses_odd_characters() {
        let tokens = Tokens::parse("# the team\n\n  abc-123  \r\nZ9._~+/=\n").unwrap();
        assert!(tokens.accepts("abc-123"));
        assert!(tokens.accepts("Z9._~+/="));
        assert!(!tokens.accepts("abc-12"));
        assert!(!tokens.accepts(""));
        assert_eq!(tokens.not_for_subprotocols(), 1);
        assert!(
            Tokens::parse("# only a comment\n\n")
                .unwrap_err()
                .contains("no token")
        );
        let e = Tokens::parse("good\nhas space\n").unwrap_err();
        assert!(e.starts_with("line 2:"), "{e}");
        assert!(!e.contains("has space"), "the token is not repeated: {e}");
        assert!(
            Tokens::parse("a,b").is_err(),
            "a comma would split a subprotocol list"
        );
    }

    #[test]
    fn a_request_offers_bearer_credentials_and_on_an_upgrade_bearer_subprotocols() {
        let mut headers = HeaderMap::new();
        headers.insert(header::AUTHORIZATION, "bearer  abc ".parse().unwrap());
        headers.insert(
            header::SEC_WEBSOCKET_PROTOCOL,
            "glovetrack, bearer.xyz".parse().unwrap(),
        );
        assert_eq!(offered_tokens(&headers).collect::<Vec<_>>(), ["abc"]);
        headers.insert(header::UPGRADE, "WebSocket".parse().unwrap());
        assert_eq!(offered_tokens(&headers).collect::<Vec<_>>(), ["abc", "xyz"]);
        headers.insert(header::AUTHORIZATION, "Basic abc".parse().unwrap());
        assert_eq!(offered_tokens(&headers).collect::<Vec<_>>(), ["xyz"]);
    }
}
