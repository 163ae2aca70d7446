/**
 * Captures: upload with a progress bar, processing progress per job, the quality view
 * (a video frame with the labelled markers drawn on it, as thesis Fig. 6b; FAP and F0 over
 * time, as Figs. 20, 22-26), segments picked on a timeline, and stimuli previewed on the
 * two-head player.
 *
 * Endpoints: backend/captures/router.py (captures, files, segments, stimuli) and the
 * capture's jobs; a part the server cannot offer yet (no tracks before tracking has run)
 * shows a message instead of failing the page.
 */

import { ApiError, getJson, postJson, request, upload } from "../api/http";
import { FapTrack, fapTrackFromCsv } from "../player/fapTrack";
import { loadAudio } from "../player/media";
import { TwoHeadPlayer } from "../player/TwoHeadPlayer";
import { escapeHtml, fmt } from "../ui/dom";
import { readNpz } from "./npz";
import { banner, type StudioCtx } from "./studio";

interface Capture {
  id: number;
  name: string;
  status: string;
  n_frames: number;
  fps: number;
  duration_s: number;
  width: number;
  height: number;
  quality: Record<string, unknown> | null;
  error: string | null;
  segments?: Segment[];
}
interface Segment {
  id: number;
  label: string;
  start_s: number;
  end_s: number;
}
interface Job {
  id: number;
  kind: string;
  status: string;
  progress: number;
  progress_total: number | null;
  error: string | null;
  attempts: number;
  max_attempts: number;
}
interface StimulusRow {
  id: number;
  condition: string;
  variant: string;
  urls: Record<string, string>;
}

const jobTag = (s: string) => `<span class="tag ${s === "done" || s === "succeeded" ? "tag-ok" : s === "failed" ? "tag-error" : "tag-warn"}">${escapeHtml(s)}</span>`;

export async function capturesPage(ctx: StudioCtx): Promise<void> {
  let captures: Capture[] = [];
  let listMsg = "";
  try {
    captures = await getJson<Capture[]>("/api/captures");
  } catch (err) {
    listMsg = banner("warn", `Captures are not available: ${(err as Error).message}`);
  }
  ctx.main.innerHTML = `
    <h1>Captures</h1>
    ${listMsg}
    <div class="table-wrap"><table class="data" id="captures"><thead><tr><th>Name</th><th>Status</th><th class="num">Duration (s)</th><th class="num">Frames</th></tr></thead>
    <tbody>${captures.map((c) => `<tr><td><a href="/studio/captures/${c.id}">${escapeHtml(c.name)}</a></td><td>${jobTag(c.status)}</td><td class="num">${fmt(c.duration_s, 1)}</td><td class="num">${c.n_frames}</td></tr>`).join("") || '<tr><td colspan="4" class="muted">No captures yet.</td></tr>'}</tbody></table></div>
    <form class="panel" id="upload-form">
      <h2>Upload a capture</h2>
      <label for="up-name">Name</label><input id="up-name" type="text" required maxlength="200" />
      <label for="up-video">Video (MKV, AVI, MP4, MOV)</label><input id="up-video" type="file" accept=".mkv,.webm,.avi,.mp4,.mov,video/*" required />
      <label for="up-audio">Separate audio (WAV or FLAC, optional)</label><input id="up-audio" type="file" accept=".wav,.flac,audio/*" />
      <div class="progress hidden" id="up-progress" role="progressbar" aria-label="Upload progress" aria-valuemin="0" aria-valuemax="100" aria-valuenow="0" style="margin-top:12px"><div style="width:0%"></div></div>
      <div id="up-msg" aria-live="polite"></div>
      <p><button class="btn btn-primary" type="submit">Upload</button></p>
    </form>`;
  const form = ctx.main.querySelector<HTMLFormElement>("#upload-form")!;
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const video = ctx.main.querySelector<HTMLInputElement>("#up-video")!.files?.[0];
    const audio = ctx.main.querySelector<HTMLInputElement>("#up-audio")!.files?.[0];
    const msg = ctx.main.querySelector<HTMLElement>("#up-msg")!;
    if (!video) {
      msg.innerHTML = banner("error", "Choose a video file first.");
      return;
    }
    const data = new FormData();
    data.append("name", ctx.main.querySelector<HTMLInputElement>("#up-name")!.value.trim() || video.name);
    data.append("video", video);
    if (audio) data.append("audio", audio);
    const bar = ctx.main.querySelector<HTMLElement>("#up-progress")!;
    bar.classList.remove("hidden");
    try {
      const c = await upload<Capture>("/api/captures", data, (f) => {
        bar.setAttribute("aria-valuenow", String(Math.round(100 * f)));
        (bar.firstElementChild as HTMLElement).style.width = `${(100 * f).toFixed(1)}%`;
      });
      ctx.navigate(`/studio/captures/${c.id}`);
    } catch (err) {
      msg.innerHTML = banner("error", (err as Error).message);
    }
  });
}

export async function capturePage(ctx: StudioCtx, id: number): Promise<void> {
  const c = await getJson<Capture>(`/api/captures/${id}`);
  ctx.main.innerHTML = `
    <p><a href="/studio/captures">&larr; Captures</a></p>
    <h1>${escapeHtml(c.name)} ${jobTag(c.status)}</h1>
    ${c.error ? banner("error", c.error) : ""}
    <section class="panel"><h2>Processing</h2><div id="jobs" aria-live="polite"><p class="muted">Loading…</p></div></section>
    <section class="panel"><h2>Quality</h2>
      <p class="small">${c.width}x${c.height}, ${c.n_frames} frames at ${fmt(c.fps, 2)} fps, ${fmt(c.duration_s, 1)} s.</p>
      <div id="quality">${qualityTable(c.quality)}</div>
      <div class="grid2"><div><h3>Markers on a frame</h3><div id="marker-view"></div>
        <label for="frame-n">Frame</label><input id="frame-n" type="number" min="0" max="${Math.max(0, c.n_frames - 1)}" value="0" style="max-width:140px" /></div>
        <div><h3>FAPs and F0 over time</h3><div id="plots"></div></div></div>
    </section>
    <section class="panel"><h2>Segments</h2>
      <p class="small muted">Drag on the timeline to pick a segment, name it, and save.</p>
      <div id="timeline"></div>
      <form id="seg-form" class="row">
        <div><label for="seg-label">Label</label><input id="seg-label" type="text" value="S${(c.segments?.length ?? 0) + 1}" /></div>
        <div><label for="seg-start">Start (s)</label><input id="seg-start" type="number" step="0.1" min="0" value="0" /></div>
        <div><label for="seg-end">End (s)</label><input id="seg-end" type="number" step="0.1" min="0" value="${fmt(Math.min(c.duration_s, 40), 1)}" /></div>
        <button class="btn" type="submit" style="align-self:flex-end">Save segment</button>
      </form><div id="seg-msg" aria-live="polite"></div>
      <div id="segments"></div>
    </section>
    <section class="panel"><h2>Stimuli preview</h2><div id="stimuli"><p class="muted">Pick a segment above.</p></div>
      <div class="player-box" id="preview-player"></div></section>`;
  const pollJobs = async () => {
    const box = ctx.main.querySelector<HTMLElement>("#jobs")!;
    try {
      const jobs = await getJson<Job[]>(`/api/captures/${id}/jobs`);
      box.innerHTML = jobs.length
        ? `<table class="data"><thead><tr><th>Job</th><th>Status</th><th>Progress</th><th>Error</th></tr></thead><tbody>${jobs
            .map((j) => {
              const done = j.status === "done" || j.status === "succeeded";
              const pct = done ? 100 : j.progress_total ? Math.round((100 * j.progress) / j.progress_total) : 0;
              return `<tr><td>${escapeHtml(j.kind)}</td><td>${jobTag(j.status)}${j.attempts > 1 ? ` <span class="small muted">attempt ${j.attempts} of ${j.max_attempts}</span>` : ""}</td><td><div class="bar" role="progressbar" aria-label="${escapeHtml(j.kind)} progress" aria-valuemin="0" aria-valuemax="100" aria-valuenow="${pct}"><div style="width:${pct}%"></div></div></td><td class="small">${escapeHtml(j.error ?? "")}</td></tr>`;
            })
            .join("")}</tbody></table>`
        : '<p class="muted">Not processed yet.</p> <button type="button" class="btn btn-small" id="process">Process this capture</button>';
      box.querySelector("#process")?.addEventListener("click", () =>
        void postJson(`/api/captures/${id}/process`, {}).then(pollJobs, (err) => (box.innerHTML = banner("error", (err as Error).message))),
      );
    } catch (err) {
      box.innerHTML = banner("warn", `Job progress is not available: ${(err as Error).message}`);
    }
  };
  await pollJobs();
  const timer = setInterval(() => void pollJobs(), 2000);
  ctx.onLeave(() => clearInterval(timer));
  void markerView(ctx, c);
  void plots(ctx, c);
  segmentsUi(ctx, c);
}

function qualityTable(q: Record<string, unknown> | null): string {
  if (!q) return '<p class="muted">No quality figures yet (tracking has not finished).</p>';
  const rows: string[] = [];
  const walk = (prefix: string, value: unknown, depth: number) => {
    if (value && typeof value === "object" && !Array.isArray(value) && depth < 2) {
      for (const [k, v] of Object.entries(value)) walk(prefix ? `${prefix} / ${k}` : k, v, depth + 1);
      return;
    }
    if (value && typeof value === "object") {
      // per-marker figures: one line each
      const inner = Object.entries(value as Record<string, unknown>).map(([k, v]) =>
        `${k}: ${typeof v === "object" ? Object.entries(v as Record<string, unknown>).map(([a, b]) => `${a} ${fmt(b, 3)}`).join(", ") : fmt(v, 3)}`,
      );
      rows.push(`<tr><th>${escapeHtml(prefix.replace(/_/g, " "))}</th><td class="small">${inner.map(escapeHtml).join("<br>")}</td></tr>`);
      return;
    }
    rows.push(`<tr><th>${escapeHtml(prefix.replace(/_/g, " "))}</th><td class="num">${escapeHtml(typeof value === "number" ? fmt(value, 3) : String(value))}</td></tr>`);
  };
  walk("", q, 0);
  return `<div class="table-wrap"><table class="data" id="quality-table"><tbody>${rows.join("")}</tbody></table></div>`;
}

/** Fig. 6b: the frame image with the 17 labelled marker positions drawn over it. */
async function markerView(ctx: StudioCtx, c: Capture): Promise<void> {
  const box = ctx.main.querySelector<HTMLElement>("#marker-view")!;
  // worker/tracking/io.py: one row per frame and marker: frame,time_s,marker,x,y,seen
  const frames = new Map<number, { marker: string; x: number; y: number; seen: boolean }[]>();
  try {
    const text = await (await request(`/api/captures/${c.id}/files/tracks_csv`)).text();
    for (const line of text.trim().split("\n").slice(1)) {
      const [f, , marker, x, y, seen] = line.split(",");
      const list = frames.get(Number(f)) ?? [];
      list.push({ marker, x: Number(x), y: Number(y), seen: seen.trim() === "1" });
      frames.set(Number(f), list);
    }
  } catch (err) {
    box.innerHTML = banner("info", `Marker tracks are not available yet (${(err as Error).message}).`);
    return;
  }
  const canvas = document.createElement("canvas");
  canvas.width = c.width;
  canvas.height = c.height;
  canvas.style.width = "100%";
  canvas.setAttribute("role", "img");
  canvas.setAttribute("aria-label", "Video frame with the labelled markers");
  box.replaceChildren(canvas);
  const g = canvas.getContext("2d")!;
  const input = ctx.main.querySelector<HTMLInputElement>("#frame-n")!;
  const draw = async () => {
    const n = Math.max(0, Math.min(c.n_frames - 1, Number(input.value) || 0));
    // the server offers the lossless video only (no browser decodes FFV1): the markers are
    // drawn as the camera sees them, bright blobs on the dark infrared image (Fig. 6b)
    g.fillStyle = "#101214";
    g.fillRect(0, 0, c.width, c.height);
    g.font = "11px system-ui";
    for (const m of frames.get(n) ?? []) {
      g.fillStyle = "#f4f4f4";
      g.beginPath();
      g.arc(m.x, m.y, 3, 0, 2 * Math.PI);
      g.fill();
      g.strokeStyle = m.seen ? "#ffb000" : "#ff5a4f"; // red ring: interpolated in a gap
      g.lineWidth = 1.5;
      g.beginPath();
      g.arc(m.x, m.y, 6, 0, 2 * Math.PI);
      g.stroke();
      g.fillStyle = "#ffe6a8";
      g.fillText(m.marker, m.x + 8, m.y - 6);
    }
  };
  input.addEventListener("change", () => void draw());
  await draw();
}

/** Figs. 20, 22-26: FAP channels and F0 against time, as SVG polylines. */
async function plots(ctx: StudioCtx, c: Capture): Promise<void> {
  const box = ctx.main.querySelector<HTMLElement>("#plots")!;
  let track: FapTrack;
  try {
    track = fapTrackFromCsv(await (await request(`/api/captures/${c.id}/files/faps_csv`)).text(), "capture FAPs");
  } catch (err) {
    box.innerHTML = banner("info", `FAPs are not available yet (${(err as Error).message}).`);
    return;
  }
  const series: { label: string; values: ArrayLike<number> }[] = track.channels
    .filter((ch) => [4, 5, 31, 33, 48, 49, 50].includes(ch.fap))
    .map((ch) => ({ label: `FAP ${ch.fap}`, values: ch.values }));
  try {
    const features = readNpz(await (await request(`/api/captures/${c.id}/files/features_npz`)).arrayBuffer());
    const f0 = features.get("f0_hz");
    const voiced = features.get("voiced");
    // unvoiced frames have no pitch: leave gaps rather than drawing zeros
    if (f0) series.push({ label: "F0 (Hz)", values: f0.map((v, i) => (voiced && !voiced[i]) || v <= 0 ? NaN : v) });
    const energy = features.get("energy_db");
    if (energy) series.push({ label: "Energy (dB)", values: energy });
  } catch {
    /* features not available: FAPs only */
  }
  box.innerHTML = series.map((s) => linePlot(s.label, s.values, track.fps)).join("");
}

function linePlot(label: string, values: ArrayLike<number>, fps: number): string {
  const w = 480;
  const h = 90;
  const n = values.length;
  let lo = Infinity;
  let hi = -Infinity;
  for (let i = 0; i < n; i++) {
    if (Number.isFinite(values[i])) {
      lo = Math.min(lo, values[i]);
      hi = Math.max(hi, values[i]);
    }
  }
  if (!(hi > lo)) hi = lo + 1;
  const step = Math.max(1, Math.floor(n / 600));
  const pts: string[] = [];
  for (let i = 0; i < n; i += step) {
    if (!Number.isFinite(values[i])) continue;
    pts.push(`${((w * i) / Math.max(1, n - 1)).toFixed(1)},${(h - 14 - ((h - 24) * (values[i] - lo)) / (hi - lo)).toFixed(1)}`);
  }
  return `<svg class="chart" viewBox="0 0 ${w} ${h}" role="img" aria-label="${escapeHtml(label)} over ${fmt(n / fps, 1)} s">
    <polyline fill="none" stroke="#1f5fbf" stroke-width="1.2" points="${pts.join(" ")}"/>
    <text x="4" y="12">${escapeHtml(label)}: ${fmt(lo, 1)} to ${fmt(hi, 1)}</text><text x="${w - 60}" y="${h - 2}">${fmt(n / fps, 1)} s</text></svg>`;
}

function segmentsUi(ctx: StudioCtx, c: Capture): void {
  const segs = c.segments ?? [];
  const w = 900;
  const h = 56;
  const x = (t: number) => (w * t) / Math.max(c.duration_s, 1e-6);
  const tl = ctx.main.querySelector<HTMLElement>("#timeline")!;
  tl.innerHTML = `<svg class="chart" id="timeline-svg" viewBox="0 0 ${w} ${h}" role="img" aria-label="Timeline of the capture with its segments">
    <rect x="0" y="18" width="${w}" height="20" fill="#eef1f4"/>
    ${segs.map((s) => `<rect x="${x(s.start_s)}" y="18" width="${Math.max(1, x(s.end_s) - x(s.start_s))}" height="20" fill="#8fb8ef"><title>${escapeHtml(s.label)}</title></rect><text x="${x(s.start_s) + 3}" y="14">${escapeHtml(s.label)}</text>`).join("")}
    <rect id="sel" x="0" y="16" width="0" height="24" fill="rgba(255,176,0,0.35)" stroke="#8a5a00"/>
    <text x="2" y="${h - 2}">0 s</text><text x="${w - 50}" y="${h - 2}">${fmt(c.duration_s, 1)} s</text></svg>`;
  const svg = tl.querySelector<SVGSVGElement>("#timeline-svg")!;
  const sel = svg.querySelector<SVGRectElement>("#sel")!;
  const start = ctx.main.querySelector<HTMLInputElement>("#seg-start")!;
  const end = ctx.main.querySelector<HTMLInputElement>("#seg-end")!;
  const toTime = (ev: PointerEvent) => {
    const r = svg.getBoundingClientRect();
    return Math.max(0, Math.min(c.duration_s, ((ev.clientX - r.left) / r.width) * c.duration_s));
  };
  const showSel = () => {
    const a = Number(start.value);
    const b = Number(end.value);
    sel.setAttribute("x", String(x(Math.min(a, b))));
    sel.setAttribute("width", String(Math.abs(x(b) - x(a))));
  };
  let anchor: number | null = null;
  svg.addEventListener("pointerdown", (ev) => {
    anchor = toTime(ev);
    start.value = end.value = anchor.toFixed(1);
    svg.setPointerCapture(ev.pointerId);
    showSel();
  });
  svg.addEventListener("pointermove", (ev) => {
    if (anchor === null) return;
    const t = toTime(ev);
    start.value = Math.min(anchor, t).toFixed(1);
    end.value = Math.max(anchor, t).toFixed(1);
    showSel();
  });
  svg.addEventListener("pointerup", () => (anchor = null));
  start.addEventListener("input", showSel);
  end.addEventListener("input", showSel);
  showSel();
  ctx.main.querySelector<HTMLFormElement>("#seg-form")!.addEventListener("submit", async (e) => {
    e.preventDefault();
    const msg = ctx.main.querySelector<HTMLElement>("#seg-msg")!;
    try {
      await postJson(`/api/captures/${c.id}/segments`, {
        label: ctx.main.querySelector<HTMLInputElement>("#seg-label")!.value.trim(),
        start_s: Number(start.value),
        end_s: Number(end.value),
      });
      await capturePage(ctx, c.id);
    } catch (err) {
      msg.innerHTML = banner("error", (err as Error).message);
    }
  });
  const list = ctx.main.querySelector<HTMLElement>("#segments")!;
  list.innerHTML = segs.length
    ? `<table class="data"><thead><tr><th>Segment</th><th class="num">Start</th><th class="num">End</th><th>Stimuli</th></tr></thead><tbody>${segs
        .map((s) => `<tr><td>${escapeHtml(s.label)}</td><td class="num">${fmt(s.start_s, 1)}</td><td class="num">${fmt(s.end_s, 1)}</td><td><button type="button" class="btn btn-small" data-seg="${s.id}">Preview stimuli</button></td></tr>`)
        .join("")}</tbody></table>`
    : '<p class="muted">No segments yet.</p>';
  list.querySelectorAll<HTMLButtonElement>("button[data-seg]").forEach((b) => b.addEventListener("click", () => void stimuliPreview(ctx, Number(b.dataset.seg))));
}

/** Two stimuli of a segment side by side on the participants' own player. */
async function stimuliPreview(ctx: StudioCtx, segmentId: number): Promise<void> {
  const box = ctx.main.querySelector<HTMLElement>("#stimuli")!;
  let stimuli: StimulusRow[];
  try {
    stimuli = (await getJson<{ stimuli: StimulusRow[] }>(`/api/segments/${segmentId}`)).stimuli;
    if (!stimuli.length) throw new Error("make them with the stimuli job first");
  } catch (err) {
    box.innerHTML = banner(err instanceof ApiError && err.status === 404 ? "info" : "error", `No stimuli for this segment yet (${(err as Error).message}).`);
    return;
  }
  const options = stimuli.map((s) => `<option value="${s.id}">${escapeHtml(s.condition)}${s.variant ? ` (${escapeHtml(s.variant)})` : ""}</option>`).join("");
  box.innerHTML = `<div class="row">
      <div><label for="pv-left">Left</label><select id="pv-left">${options}</select></div>
      <div><label for="pv-right">Right</label><select id="pv-right">${options}</select></div>
      <button class="btn btn-primary" id="pv-play" type="button" style="align-self:flex-end">Play both</button></div><div id="pv-msg" aria-live="polite"></div>`;
  if (stimuli.length > 1) box.querySelector<HTMLSelectElement>("#pv-right")!.selectedIndex = 1;
  let player: TwoHeadPlayer | null = null;
  ctx.onLeave(() => player?.dispose());
  box.querySelector("#pv-play")!.addEventListener("click", async (ev) => {
    const byId = (sel: string) => stimuli.find((s) => s.id === Number(box.querySelector<HTMLSelectElement>(sel)!.value))!;
    const l = byId("#pv-left");
    const r = byId("#pv-right");
    const track = (s: StimulusRow, side: string) =>
      getJson<unknown>(s.urls.faps_json ?? `/api/stimuli/${s.id}/faps.json`).then((j) => FapTrack.fromJson(j, side));
    try {
      const [lt, rt, audio] = await Promise.all([
        track(l, "left"),
        track(r, "right"),
        loadAudio(l.urls.audio ?? `/api/stimuli/${l.id}/audio.wav`),
      ]);
      player ??= new TwoHeadPlayer(ctx.main.querySelector<HTMLElement>("#preview-player")!);
      player.load({ left: lt, right: rt, audio });
      await player.play((ev as MouseEvent).timeStamp);
    } catch (err) {
      box.querySelector("#pv-msg")!.innerHTML = banner("error", (err as Error).message);
    }
  });
}
