//! What one client may hold of the server between the request and its answer's last byte:
//! connections (at most `--max-connections-per-client` from one address at once, the rest
//! answered 503 and closed), time (a client that reads nothing of its answer for
//! `--write-timeout` is dropped), and memory (an answer's bytes are held in the memory budget,
//! and counted in the `pargcn_unsent_answer*` gauges, until it is written whole or its
//! connection ends).
//!
//! A client that never read its answer once pinned it for as long as the connection lived:
//! eight such clients of 182 MB OBJ answers held 1.49 GB for over a minute, invisible to the
//! in-flight gauge.

use super::metrics::Metrics;
use crate::pipeline::memory::Budget;
use axum::body::{Body, Bytes};
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use std::collections::HashMap;
use std::future::Future;
use std::io;
use std::net::IpAddr;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// The limits of [`super::accept_loop`]'s connections.
#[derive(Debug, Clone)]
pub struct ConnectionLimits {
    /// How long a header may take to arrive (also an idle keep-alive's life).
    pub header_timeout: Duration,
    /// How long a write may wait for the client to read.
    pub write_timeout: Duration,
    /// Connections one client address may hold open at once.
    pub per_client: usize,
}

/// The open connections of each client address.
#[derive(Default, Clone)]
pub struct Clients(Arc<Mutex<HashMap<IpAddr, usize>>>);

/// One open connection of a client, counted until dropped.
pub struct Admitted {
    clients: Clients,
    ip: IpAddr,
}

impl Clients {
    /// Counts a new connection from `ip`, unless it already holds `cap`.
    pub fn admit(&self, ip: IpAddr, cap: usize) -> Option<Admitted> {
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let open = map.entry(ip).or_default();
        if *open >= cap {
            return None;
        }
        *open += 1;
        Some(Admitted {
            clients: self.clone(),
            ip,
        })
    }
}

impl Drop for Admitted {
    fn drop(&mut self) {
        let mut map = self.clients.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(open) = map.get_mut(&self.ip) {
            *open -= 1;
            if *open == 0 {
                map.remove(&self.ip);
            }
        }
    }
}

/// The answer to a connection over its client's cap, written before it is closed.
pub fn refusal(cap: usize) -> Vec<u8> {
    let body = serde_json::json!({
        "type": "urn:pargcn:problem:too-many-connections",
        "title": "Too many connections",
        "status": 503,
        "detail": format!(
            "this client already holds {cap} connections to the server (--max-connections-per-client); reuse one, or close one first"
        ),
    })
    .to_string();
    format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/problem+json\r\nretry-after: 1\r\nconnection: close\r\ncontent-length: {}\r\n\r\n{body}",
        body.len()
    )
    .into_bytes()
}

/// An answer's body that holds its size in the memory budget and the unsent gauges until it
/// is dropped: when its last byte is written, or its connection ends.
pub fn counted_body(bytes: Bytes, budget: &Arc<Budget>, metrics: &Metrics) -> Body {
    let size = bytes.len() as u64;
    Body::new(Counted {
        rest: bytes,
        _held: Budget::hold(budget, size),
        _unsent: Unsent::new(metrics, size),
    })
}

/// The frames hyper is handed at a time: it asks for the next once its write buffer has room,
/// so the body (and what it holds) lives until about its last frame is on the wire. Handed the
/// whole answer at once, hyper would drop the body at once and buffer the bytes itself.
const FRAME: usize = 64 * 1024;

struct Counted {
    rest: Bytes,
    _held: crate::pipeline::memory::Held,
    _unsent: Unsent,
}

impl hyper::body::Body for Counted {
    type Data = Bytes;
    type Error = std::convert::Infallible;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        _: &mut Context<'_>,
    ) -> Poll<Option<Result<hyper::body::Frame<Bytes>, Self::Error>>> {
        if self.rest.is_empty() {
            return Poll::Ready(None);
        }
        let n = self.rest.len().min(FRAME);
        let frame = self.rest.split_to(n);
        Poll::Ready(Some(Ok(hyper::body::Frame::data(frame))))
    }

    fn is_end_stream(&self) -> bool {
        self.rest.is_empty()
    }

    fn size_hint(&self) -> hyper::body::SizeHint {
        hyper::body::SizeHint::with_exact(self.rest.len() as u64)
    }
}

/// One answer in the unsent gauges, left on drop.
struct Unsent {
    answers: Gauge,
    bytes: Gauge,
    size: i64,
}

impl Unsent {
    fn new(metrics: &Metrics, size: u64) -> Unsent {
        let size = size as i64;
        metrics.unsent_answers.inc();
        metrics.unsent_answer_bytes.inc_by(size);
        Unsent {
            answers: metrics.unsent_answers.clone(),
            bytes: metrics.unsent_answer_bytes.clone(),
            size,
        }
    }
}

impl Drop for Unsent {
    fn drop(&mut self) {
        self.answers.dec();
        self.bytes.dec_by(self.size);
    }
}

/// A stream whose writes fail with `TimedOut` once one has waited `timeout` for the peer to
/// take bytes (the kernel's send buffer full, the client reading nothing); any progress starts
/// the wait anew. Reads are untouched: the header and body timeouts bound those.
///
/// It also gives hyper's own answers a body. A request hyper cannot parse (a URI past its
/// limit, headers past its buffer, a malformed request line) never reaches the router: hyper
/// answers it 414, 431 or 400 itself, with `content-length: 0`, and closes. Those heads are
/// the only body-less 4xx answers this server writes, so such a head is replaced, on its way
/// out, by the same status with a problem+json body ([`hyper_problem`]).
pub struct WriteTimeout<S> {
    inner: S,
    timeout: Duration,
    waiting: Option<Pin<Box<tokio::time::Sleep>>>,
    timed_out: Counter,
    /// A replacement being written: its bytes, how many are out, and the length of the head it
    /// stands for (what hyper is told was written once it is all out).
    replacing: Option<(Vec<u8>, usize, usize)>,
}

/// The problem+json answer for a body-less head of hyper's automatic 400, 414 or 431.
fn hyper_problem(head: &[u8]) -> Option<Vec<u8>> {
    let automatic = [
        b"HTTP/1.1 400 ".as_slice(),
        b"HTTP/1.1 414 ",
        b"HTTP/1.1 431 ",
    ];
    if !automatic.iter().any(|s| head.starts_with(s))
        || !head.ends_with(b"\r\n\r\n")
        || !head
            .windows(21)
            .any(|w| w.eq_ignore_ascii_case(b"\r\ncontent-length: 0\r\n"))
    {
        return None;
    }
    let (status, kind, title, detail) = if head.starts_with(b"HTTP/1.1 414 ") {
        (
            414,
            "uri-too-long",
            "URI too long",
            "the request's URI is longer than this server reads; send the cloud in the body",
        )
    } else if head.starts_with(b"HTTP/1.1 431 ") {
        (
            431,
            "headers-too-large",
            "Request header fields too large",
            "the request's headers are larger than this server reads; send fewer or shorter headers",
        )
    } else if head.starts_with(b"HTTP/1.1 400 ") {
        (
            400,
            "malformed-request",
            "Malformed request",
            "the request line or a header is not valid HTTP/1.1",
        )
    } else {
        return None;
    };
    let body = serde_json::json!({
        "type": format!("urn:pargcn:problem:{kind}"),
        "title": title,
        "status": status,
        "detail": detail,
    })
    .to_string();
    let reason = std::str::from_utf8(&head[13..head.iter().position(|&b| b == b'\r')?]).ok()?;
    Some(
        format!(
            "HTTP/1.1 {status} {reason}\r\ncontent-type: application/problem+json\r\nconnection: close\r\ncontent-length: {}\r\n\r\n{body}",
            body.len()
        )
        .into_bytes(),
    )
}

impl<S> WriteTimeout<S> {
    pub fn new(inner: S, timeout: Duration, metrics: &Metrics) -> WriteTimeout<S> {
        WriteTimeout {
            inner,
            timeout,
            waiting: None,
            timed_out: metrics.write_timeouts.clone(),
            replacing: None,
        }
    }

    /// The outcome of a write-side poll: progress clears the wait, pending arms it (and fails
    /// once it has run out).
    fn bound<T>(
        &mut self,
        cx: &mut Context<'_>,
        polled: Poll<io::Result<T>>,
    ) -> Poll<io::Result<T>> {
        match polled {
            Poll::Ready(r) => {
                self.waiting = None;
                Poll::Ready(r)
            }
            Poll::Pending => {
                let timeout = self.timeout;
                let sleep = self
                    .waiting
                    .get_or_insert_with(|| Box::pin(tokio::time::sleep(timeout)));
                if sleep.as_mut().poll(cx).is_ready() {
                    self.waiting = None;
                    self.timed_out.inc();
                    return Poll::Ready(Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        format!(
                            "the client read nothing for {:.1} s (--write-timeout)",
                            timeout.as_secs_f64()
                        ),
                    )));
                }
                Poll::Pending
            }
        }
    }
}

impl<S: AsyncWrite + Unpin> WriteTimeout<S> {
    /// Writes on at the replacement answer; once it is all out, hyper is told its head was.
    fn poll_replacement(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<usize>> {
        loop {
            let (answer, written, head) = self.replacing.as_mut().expect("replacing");
            if *written == answer.len() {
                let head = *head;
                self.replacing = None;
                return Poll::Ready(Ok(head));
            }
            let (answer, written) = (std::mem::take(answer), *written);
            let polled = Pin::new(&mut self.inner).poll_write(cx, &answer[written..]);
            let polled = self.bound(cx, polled);
            let slot = self.replacing.as_mut().expect("replacing");
            slot.0 = answer;
            match polled {
                Poll::Ready(Ok(0)) => {
                    self.replacing = None;
                    return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
                }
                Poll::Ready(Ok(n)) => slot.1 += n,
                Poll::Ready(Err(e)) => {
                    self.replacing = None;
                    return Poll::Ready(Err(e));
                }
                Poll::Pending => return Poll::Pending,
            }
        }
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for WriteTimeout<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for WriteTimeout<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        if self.replacing.is_none()
            && let Some(answer) = hyper_problem(buf)
        {
            self.replacing = Some((answer, 0, buf.len()));
        }
        if self.replacing.is_some() {
            return self.poll_replacement(cx);
        }
        let polled = Pin::new(&mut self.inner).poll_write(cx, buf);
        self.bound(cx, polled)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let mut filled = bufs.iter().filter(|b| !b.is_empty());
        if let (Some(only), None) = (filled.next(), filled.next())
            && (self.replacing.is_some() || hyper_problem(only).is_some())
        {
            return self.poll_write(cx, only);
        }
        let polled = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        self.bound(cx, polled)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let polled = Pin::new(&mut self.inner).poll_flush(cx);
        self.bound(cx, polled)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let polled = Pin::new(&mut self.inner).poll_shutdown(cx);
        self.bound(cx, polled)
    }
}
