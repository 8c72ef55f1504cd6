//! `pbrl label`'s web server: the page, the pairs still to label, their drawings, and the labels
//! coming back, each appended to the [`LabelStore`] before it is acknowledged.
//!
//! - `GET /` — the page (no external assets);
//! - `GET /api/next` — the next pair the annotator has not labelled, with the progress;
//! - `GET /api/pair/{id}` — its two segments drawn frame by frame, left and right as this
//!   annotator sees them ([`left_side`]);
//! - `POST /api/label` — `{"pair", "choice", "ms"}`: 200 when written; 404 for an unknown pair,
//!   409 for a pair this annotator has labelled, 400/422 for a malformed request; nothing is
//!   written on an error.

use crate::pairs::{PairRecord, SegmentRecord};
use crate::store::{Choice, LabelRecord, LabelStore, Side};
use anyhow::Result;
use axum::extract::{Path as UrlPath, State};
use axum::http::StatusCode;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use pbrl_envs::render::{Frame, Renderer};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::sync::{Arc, Mutex};

/// The page, with its script and style inline.
pub const PAGE: &str = include_str!("page.html");

/// Which segment of `pair` this annotator sees on the left: a fair coin from the SHA-256 of
/// their names, so that a restarted server shows every pair as it did and the record says it.
pub fn left_side(annotator: &str, pair: &str) -> Side {
    let h = Sha256::digest(format!("{annotator}\u{0}{pair}").as_bytes());
    if h[0] & 1 == 0 { Side::A } else { Side::B }
}

/// What the server holds.
#[derive(Debug)]
pub struct Campaign {
    pub pairs: Vec<PairRecord>,
    pub store: LabelStore,
    pub annotator: String,
    /// A study cell's directory: its `pairs-D.jsonl` files are read again whenever the page
    /// asks for the next pair, so that each new preference round's pairs appear.
    pub dir: Option<std::path::PathBuf>,
}

/// The pairs of every round a cell's directory holds (`pairs-0.jsonl`, `pairs-1.jsonl`, …), in
/// round order.
pub fn cell_pairs(dir: &std::path::Path) -> Result<Vec<PairRecord>> {
    let mut files: Vec<(usize, std::path::PathBuf)> = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("cannot list {}: {e}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let d = name
                .strip_prefix("pairs-")?
                .strip_suffix(".jsonl")?
                .parse()
                .ok()?;
            Some((d, e.path()))
        })
        .collect();
    files.sort();
    let mut out = Vec::new();
    for (_, f) in files {
        out.extend(crate::pairs::read_pairs(&f)?);
    }
    Ok(out)
}

impl Campaign {
    fn pending(&self) -> impl Iterator<Item = &PairRecord> {
        self.pairs
            .iter()
            .filter(|p| !self.store.has(&self.annotator, &p.id))
    }

    fn progress(&self) -> Progress {
        let total = self.pairs.len();
        Progress {
            labelled: total - self.pending().count(),
            total,
        }
    }
}

type Shared = Arc<Mutex<Campaign>>;

#[derive(Debug, Serialize)]
struct Progress {
    labelled: usize,
    total: usize,
}

#[derive(Debug, Serialize)]
struct Next {
    pair: Option<String>,
    annotator: String,
    /// No pair is pending but the cell's study is still running: more may come.
    waiting: bool,
    #[serde(flatten)]
    progress: Progress,
}

#[derive(Debug, Serialize)]
struct Drawn {
    id: String,
    env_id: String,
    left: Vec<Frame>,
    right: Vec<Frame>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelRequest {
    pair: String,
    choice: Choice,
    #[serde(default)]
    ms: u64,
}

/// An error response: its status and a message.
struct Refusal(StatusCode, String);

impl IntoResponse for Refusal {
    fn into_response(self) -> Response {
        (self.0, Json(serde_json::json!({ "error": self.1 }))).into_response()
    }
}

/// The server's routes over `campaign`.
pub fn app(campaign: Campaign) -> Router {
    let shared: Shared = Arc::new(Mutex::new(campaign));
    Router::new()
        .route("/", get(|| async { Html(PAGE) }))
        .route("/api/next", get(next))
        .route("/api/pair/{id}", get(pair))
        .route("/api/label", post(label))
        .with_state(shared)
}

async fn next(State(c): State<Shared>) -> Json<Next> {
    let mut c = c.lock().expect("campaign lock");
    if let Some(dir) = c.dir.clone()
        && let Ok(pairs) = cell_pairs(&dir)
    {
        c.pairs = pairs;
    }
    let pair = c.pending().next().map(|p| p.id.clone());
    Json(Next {
        waiting: pair.is_none() && c.dir.as_ref().is_some_and(|d| !d.join("DONE").is_file()),
        pair,
        annotator: c.annotator.clone(),
        progress: c.progress(),
    })
}

/// Both segments of `p` drawn, `l`'s and `r`'s states, with one renderer (LunarLander's
/// terrain is the pair's reset seed's, the same for both).
fn frames(
    p: &PairRecord,
    l: &SegmentRecord,
    r: &SegmentRecord,
) -> Result<(Vec<Frame>, Vec<Frame>), Refusal> {
    let internal = |e: pbrl_envs::render::RenderError| {
        Refusal(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("pair {:?}: {e}", p.id),
        )
    };
    let mut renderer = Renderer::new(&p.env_id, p.seed).map_err(internal)?;
    // Each state with the action taken from it (the last state, and every state of a segment
    // recorded without actions, with none).
    let mut draw = |seg: &SegmentRecord| -> Result<Vec<Frame>, Refusal> {
        seg.states
            .iter()
            .enumerate()
            .map(|(k, s)| {
                renderer
                    .frame_acting(s, seg.actions.get(k))
                    .map_err(internal)
            })
            .collect()
    };
    Ok((draw(l)?, draw(r)?))
}

async fn pair(UrlPath(id): UrlPath<String>, State(c): State<Shared>) -> Response {
    let (p, annotator) = {
        let c = c.lock().expect("campaign lock");
        match c.pairs.iter().find(|p| p.id == id) {
            Some(p) => (p.clone(), c.annotator.clone()),
            None => {
                return Refusal(StatusCode::NOT_FOUND, format!("no pair {id:?}")).into_response();
            }
        }
    };
    let (l, r) = match left_side(&annotator, &p.id) {
        Side::A => (&p.a, &p.b),
        Side::B => (&p.b, &p.a),
    };
    match frames(&p, l, r) {
        Ok((left, right)) => Json(Drawn {
            id: p.id.clone(),
            env_id: p.env_id.clone(),
            left,
            right,
        })
        .into_response(),
        Err(e) => e.into_response(),
    }
}

async fn label(State(c): State<Shared>, Json(req): Json<LabelRequest>) -> Response {
    let mut c = c.lock().expect("campaign lock");
    let Some(p) = c.pairs.iter().find(|p| p.id == req.pair) else {
        return Refusal(StatusCode::NOT_FOUND, format!("no pair {:?}", req.pair)).into_response();
    };
    let synthetic = p.synthetic;
    let annotator = c.annotator.clone();
    if c.store.has(&annotator, &req.pair) {
        return Refusal(
            StatusCode::CONFLICT,
            format!("pair {:?} is already labelled by {annotator:?}", req.pair),
        )
        .into_response();
    }
    let left = left_side(&annotator, &req.pair);
    let record = LabelRecord {
        pair: req.pair,
        annotator,
        left,
        choice: req.choice,
        preference: req.choice.preference(left),
        synthetic,
        ms: req.ms,
    };
    if let Err(e) = c.store.append(record) {
        return Refusal(StatusCode::INTERNAL_SERVER_ERROR, format!("{e:#}")).into_response();
    }
    Json(c.progress()).into_response()
}

/// Serves `campaign` on `listener` until the process is stopped (Ctrl-C ends it cleanly).
pub async fn serve(listener: tokio::net::TcpListener, campaign: Campaign) -> Result<()> {
    axum::serve(listener, app(campaign))
        .with_graceful_shutdown(async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
    Ok(())
}

/// Binds `host:port` (port 0: any free one), says where the page is on stderr (`pbrl label:
/// http://…/`, the line a script waits for), and serves `campaign` until Ctrl-C, on a
/// current-thread runtime of its own.
pub fn serve_blocking(host: &str, port: u16, campaign: Campaign) -> Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind((host, port))
            .await
            .map_err(|e| anyhow::anyhow!("cannot listen on {host}:{port}: {e}"))?;
        let addr = listener.local_addr()?;
        let progress = campaign.progress();
        eprintln!(
            "pbrl label: http://{addr}/ ({} of {} pairs labelled by {:?}; Ctrl-C stops, and a \
             restart asks only what is unanswered)",
            progress.labelled, progress.total, campaign.annotator
        );
        serve(listener, campaign).await
    })
}
