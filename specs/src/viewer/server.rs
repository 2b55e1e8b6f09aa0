//! The live page's server: axum on its own thread and a one-thread tokio
//! runtime. `GET /` is the page, `GET /ws` its WebSocket. Each page's task
//! sends the scene, then the latest frame whenever it changes: a frame
//! published while a page is still taking the last one replaces it, so a
//! slow or vanished page never holds up the controller, and no frames queue.
//! Requests go to the controller's inbox only once checked.

use super::message::{Check, Refused, MAX_MESSAGE};
use super::{Frame, Request};
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::{Html, IntoResponse};
use axum::routing::get;
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::Arc;
use tokio::sync::watch;

/// The most requests waiting for the controller; more are refused.
pub const INBOX: usize = 256;

/// What every page's task shares.
pub struct Shared {
    /// The page.
    pub page: String,
    /// The scene, as JSON.
    pub hello: String,
    /// The latest frame (none before the first update).
    pub frames: watch::Receiver<Option<Arc<Frame>>>,
    /// Checked requests, for the controller's thread.
    pub inbox: SyncSender<Request>,
    /// What was refused or went wrong, for the controller's thread to report.
    pub reports: SyncSender<String>,
    /// The names requests may use.
    pub check: Check,
    /// Pages connected now.
    pub clients: AtomicUsize,
}

impl Shared {
    /// Reports a refused message; returns why, for the page.
    fn refuse(&self, why: String) -> String {
        self.report(format!("refused a message: {why}"));
        why
    }

    fn report(&self, what: String) {
        // A full log drops the report, never blocks a page's task.
        let _ = self.reports.try_send(what);
    }
}

/// Serves `shared` on `listener` from a thread of its own, on a one-thread
/// runtime, until the sender returned is used or dropped.
pub fn start(
    listener: std::net::TcpListener,
    shared: Arc<Shared>,
) -> std::io::Result<(
    tokio::sync::oneshot::Sender<()>,
    std::thread::JoinHandle<()>,
)> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .build()?;
    let (stop, stopped) = tokio::sync::oneshot::channel();
    let thread = std::thread::Builder::new()
        .name("qpstack-viewer".into())
        .spawn(move || {
            // The server ends with the viewer; an error leaves the page
            // unreachable and the controller as it was.
            let _ = runtime.block_on(serve(listener, shared, stopped));
        })?;
    Ok((stop, thread))
}

/// Serves `shared` on `listener` until `stop` resolves.
async fn serve(
    listener: std::net::TcpListener,
    shared: Arc<Shared>,
    stop: tokio::sync::oneshot::Receiver<()>,
) -> std::io::Result<()> {
    let listener = tokio::net::TcpListener::from_std(listener)?;
    let app = Router::new()
        .route("/", get(page))
        .route("/ws", get(upgrade))
        .with_state(shared);
    axum::serve(listener, app)
        .with_graceful_shutdown(async {
            let _ = stop.await;
        })
        .await
}

async fn page(State(shared): State<Arc<Shared>>) -> Html<String> {
    Html(shared.page.clone())
}

async fn upgrade(ws: WebSocketUpgrade, State(shared): State<Arc<Shared>>) -> impl IntoResponse {
    ws.max_message_size(MAX_MESSAGE)
        .max_frame_size(MAX_MESSAGE)
        .on_upgrade(move |socket| page_task(socket, shared))
}

/// One page: the scene, then frames as they change; its requests checked.
async fn page_task(socket: WebSocket, shared: Arc<Shared>) {
    shared.clients.fetch_add(1, Ordering::Relaxed);
    let (mut tx, mut rx) = socket.split();
    let mut frames = shared.frames.clone();
    frames.mark_changed();
    if tx
        .send(Message::Text(shared.hello.clone().into()))
        .await
        .is_ok()
    {
        loop {
            tokio::select! {
                changed = frames.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    let Some(frame) = frames.borrow_and_update().clone() else { continue };
                    let Ok(text) = serde_json::to_string(&*frame) else { break };
                    if tx.send(Message::Text(text.into())).await.is_err() {
                        break;
                    }
                }
                message = rx.next() => {
                    let text = match message {
                        Some(Ok(Message::Text(text))) => text,
                        Some(Ok(Message::Binary(_))) => {
                            let why = shared.refuse("a binary message (requests are JSON text)".into());
                            if refuse(&mut tx, &why).await.is_err() { break; }
                            continue;
                        }
                        Some(Ok(_)) => continue, // ping, pong: answered by the library
                        Some(Err(e)) => {
                            shared.report(format!("a page's connection ended: {e}"));
                            break;
                        }
                        None => break,
                    };
                    let why = match shared.check.parse(text.as_str()) {
                        Ok(request) => match shared.inbox.try_send(request) {
                            Ok(()) => continue,
                            Err(TrySendError::Full(_)) => format!("more than {INBOX} requests waiting"),
                            Err(TrySendError::Disconnected(_)) => break,
                        },
                        Err(why) => why,
                    };
                    let why = shared.refuse(why);
                    if refuse(&mut tx, &why).await.is_err() {
                        break;
                    }
                }
            }
        }
    }
    shared.clients.fetch_sub(1, Ordering::Relaxed);
}

async fn refuse(
    tx: &mut futures_util::stream::SplitSink<WebSocket, Message>,
    why: &str,
) -> Result<(), axum::Error> {
    let text = serde_json::to_string(&Refused {
        kind: "refused",
        reason: why,
    })
    .unwrap_or_default();
    tx.send(Message::Text(text.into())).await
}
