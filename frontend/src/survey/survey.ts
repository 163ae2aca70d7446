/**
 * The participant survey: consent, instructions, an audio check, then the trials (practice
 * trials first, as the session orders them), the completion code or redirect.
 *
 * A trial gets its stimuli and returns a ballot; ballots leave through the BallotQueue only.
 * The session token is kept in localStorage per study, so a reload resumes where the server
 * (plus any ballots still queued on this device) says the participant is.
 */

import { BallotQueue, type Ballot, type BallotEvent } from "../api/ballots";
import { ApiError, NetworkError } from "../api/http";
import { completeSession, getSession, getTrial, startSession, type SessionState, type Trial } from "../api/participant";
import { loadAudio, loadTrialMedia } from "../player/media";
import { StimulusError } from "../player/fapTrack";
import { TwoHeadPlayer, type PlayerMedia } from "../player/TwoHeadPlayer";
import { escapeHtml } from "../ui/dom";

const tokenKey = (slug: string) => `vispro.session.v1.${slug}`;
const stageKey = (token: string) => `vispro.stage.v1.${token}`;

interface Ctx {
  app: HTMLElement;
  session: SessionState;
  queue: BallotQueue;
  player: TwoHeadPlayer | null;
  banner: HTMLElement;
  closed: boolean;
}

function friendly(err: unknown): string {
  if (err instanceof StimulusError) return err.message;
  if (err instanceof ApiError) {
    if (err.code === "study_not_open") return "This study has been closed by the researchers. Your answers so far are saved. Thank you for taking part.";
    if (err.status === 404 || err.status === 410) return "This study link is not valid or has expired. Please check the link you were given.";
    if (err.code === "study_full") return "This study has all the participants it needs. Thank you for your interest.";
    return err.message;
  }
  if (err instanceof NetworkError) return "The server cannot be reached. Check your connection; the page will work again once you are back online.";
  return (err as Error)?.message ?? String(err);
}

function shell(app: HTMLElement, title: string): { main: HTMLElement; banner: HTMLElement } {
  app.innerHTML = `
    <main id="main" class="page page-wide" tabindex="-1">
      <div id="banner" aria-live="polite"></div>
      <div id="content"></div>
    </main>`;
  document.title = `${title} - vispro`;
  return { main: app.querySelector("#content")!, banner: app.querySelector("#banner")! };
}

function showError(app: HTMLElement, message: string): void {
  app.innerHTML = `<main id="main" class="page"><h1>We are sorry</h1>
    <div class="banner banner-error" role="alert">${escapeHtml(message)}</div></main>`;
}

export async function startSurvey(app: HTMLElement, where: { slug?: string; token?: string }): Promise<void> {
  const params = new URLSearchParams(window.location.search);
  const externalId = params.get("external_id") ?? params.get("pid") ?? params.get("PROLIFIC_PID") ?? undefined;
  let token = where.token ?? (where.slug ? window.localStorage.getItem(tokenKey(where.slug)) : null);
  let session: SessionState | null = null;
  if (token) {
    try {
      session = await getSession(token);
    } catch (err) {
      if (where.token || !(err instanceof ApiError && err.status === 404)) {
        showError(app, friendly(err));
        return;
      }
      token = null; // a stale token of this browser: start afresh
    }
  }
  if (!session) {
    const slug = where.slug!;
    const consented = await consentPage(app);
    if (!consented) return;
    try {
      session = await startSession(slug, externalId);
    } catch (err) {
      showError(app, friendly(err));
      return;
    }
    window.localStorage.setItem(tokenKey(slug), session.token);
    window.localStorage.setItem(stageKey(session.token), "instructions");
  }
  await runSession(app, session);
}

function consentPage(app: HTMLElement): Promise<boolean> {
  const { main } = shell(app, "Consent");
  main.innerHTML = `
    <h1>Welcome, and thank you for helping</h1>
    <section class="panel" aria-labelledby="consent-h">
      <h2 id="consent-h">Before you start</h2>
      <p>In this study you will watch pairs of animated faces speaking the same sentence, and
      tell us which one looks more natural to you. It takes about 15 to 20 minutes.</p>
      <ul>
        <li>We record only your answers, how long you took, and technical playback figures.</li>
        <li>No video or sound of you is recorded.</li>
        <li>You may stop at any time by closing the page; you can come back with the same link.</li>
      </ul>
      <p>Please use headphones or speakers, in a quiet place.</p>
      <label class="check"><input type="checkbox" id="consent-box" /> I have read this and agree to take part.</label>
      <p class="row"><button type="button" class="btn btn-primary" id="consent-go" disabled>Start the study</button></p>
    </section>`;
  const box = main.querySelector<HTMLInputElement>("#consent-box")!;
  const go = main.querySelector<HTMLButtonElement>("#consent-go")!;
  box.addEventListener("change", () => (go.disabled = !box.checked));
  box.focus();
  return new Promise((resolve) => go.addEventListener("click", () => resolve(true), { once: true }));
}

async function runSession(app: HTMLElement, session: SessionState): Promise<void> {
  const { main, banner } = shell(app, session.study.title || "Study");
  const queue = new BallotQueue({ token: session.token });
  const ctx: Ctx = { app, session, queue, player: null, banner, closed: false };
  queue.on((e) => onBallotEvent(ctx, e));
  window.addEventListener("offline", () => setBanner(ctx, "warn", "You are offline. Keep going: your answers are saved on this device and sent when the connection returns."));
  window.addEventListener("online", () => {
    if (ctx.banner.textContent?.includes("offline")) setBanner(ctx, "info", "Back online: sending your answers…");
    void queue.flush();
  });
  await queue.flush(); // ballots left over from before a reload go first
  if (session.completed && session.completion_code) {
    finishPage(main, session.completion_code, session.redirect_url);
    return;
  }
  if (session.study.status && session.study.status !== "open" && !session.done) {
    showError(app, "This study has been closed by the researchers. Your answers so far are saved. Thank you for taking part.");
    return;
  }
  const stage = window.localStorage.getItem(stageKey(session.token)) ?? (session.answered > 0 ? "trials" : "instructions");
  if (stage !== "trials") {
    await instructionsPage(main, session);
    await audioCheckPage(main, session);
    window.localStorage.setItem(stageKey(session.token), "trials");
  }
  await trialsLoop(ctx, main);
}

function setBanner(ctx: Ctx, kind: "" | "info" | "warn" | "error" | "ok", text: string): void {
  ctx.banner.innerHTML = kind ? `<div class="banner banner-${kind}" role="${kind === "error" ? "alert" : "status"}">${escapeHtml(text)}</div>` : "";
}

function onBallotEvent(ctx: Ctx, e: BallotEvent): void {
  if (e.kind === "offline") setBanner(ctx, "warn", e.message);
  else if (e.kind === "delivered" && ctx.queue.pending().length === 0 && ctx.banner.textContent?.includes("offline")) setBanner(ctx, "ok", "Back online: all your answers have been sent.");
  else if (e.kind === "conflict") setBanner(ctx, "warn", `Trial ${e.ballot.trial_index + 1} already had a different answer stored; the first answer was kept.`);
  else if (e.kind === "rejected") {
    if (e.code === "study_not_open") ctx.closed = true;
    setBanner(ctx, "error", friendly(new ApiError(e.status, e.code, e.message)));
  }
}

function instructionsPage(main: HTMLElement, session: SessionState): Promise<void> {
  main.innerHTML = `
    <h1>How it works</h1>
    <section class="panel">
      <p>You will see two faces side by side, <strong>Left</strong> and <strong>Right</strong>. Both move
      to the same voice at the same time. The lips are the same; what differs is how the head
      and eyebrows move.</p>
      <p>For each pair: press <strong>Play</strong> and watch the whole clip. Then answer:</p>
      <p class="question">${escapeHtml(session.study.question || "Which face looks more natural?")}</p>
      <p>Choose with the <strong>Left</strong> or <strong>Right</strong> button, or the keys
      <span class="kbd">&larr;</span> and <span class="kbd">&rarr;</span>. <span class="kbd">Space</span> plays the clip.
      There are ${session.trial_count} pairs; the first ones may be marked as practice.</p>
      <p class="row"><button type="button" class="btn btn-primary" id="go">Continue</button></p>
    </section>`;
  const go = main.querySelector<HTMLButtonElement>("#go")!;
  go.focus();
  return new Promise((resolve) => go.addEventListener("click", () => resolve(), { once: true }));
}

/** A sound check: a short tone played through the page's own audio path. */
function audioCheckPage(main: HTMLElement, _session: SessionState): Promise<void> {
  main.innerHTML = `
    <h1>Sound check</h1>
    <section class="panel">
      <p>Press <strong>Play test sound</strong>. You should hear a short, soft tone. Adjust your volume
      so that it is comfortable.</p>
      <p class="row">
        <button type="button" class="btn" id="tone">Play test sound</button>
        <button type="button" class="btn btn-primary" id="heard" disabled>I can hear it</button>
        <button type="button" class="btn" id="not-heard" disabled>I cannot hear it</button>
      </p>
      <div id="check-msg" role="status"></div>
    </section>`;
  const tone = main.querySelector<HTMLButtonElement>("#tone")!;
  const heard = main.querySelector<HTMLButtonElement>("#heard")!;
  const notHeard = main.querySelector<HTMLButtonElement>("#not-heard")!;
  const msg = main.querySelector<HTMLElement>("#check-msg")!;
  tone.focus();
  tone.addEventListener("click", async () => {
    try {
      const { syntheticWav } = await import("../player/synthetic");
      const audio = await loadAudio(URL.createObjectURL(syntheticWav(1.2)));
      await audio.play();
    } catch (err) {
      msg.innerHTML = `<div class="banner banner-warn">Your browser did not play the sound (${escapeHtml((err as Error).message)}). Check that sound is allowed for this page.</div>`;
    }
    heard.disabled = false;
    notHeard.disabled = false;
    heard.focus();
  });
  notHeard.addEventListener("click", () => {
    msg.innerHTML = `<div class="banner banner-warn">Check that your headphones or speakers are connected, the volume is up, and the page is not muted, then play the sound again.</div>`;
  });
  return new Promise((resolve) => heard.addEventListener("click", () => resolve(), { once: true }));
}

function progressHtml(done: number, total: number): string {
  const pct = total ? Math.round((100 * done) / total) : 0;
  return `<div class="survey-head">
      <div class="progress" role="progressbar" aria-label="Progress" aria-valuemin="0" aria-valuemax="${total}" aria-valuenow="${done}"><div style="width:${pct}%"></div></div>
      <span class="progress-label">${done} of ${total}</span></div>`;
}

async function trialsLoop(ctx: Ctx, main: HTMLElement): Promise<void> {
  const total = ctx.session.trial_count;
  const answered = new Set<number>(ctx.queue.deliveredIndices());
  ctx.queue.pending().forEach((b) => answered.add(b.trial_index));
  let index = firstUnanswered(ctx.session, answered);
  while (index !== null && index < total && !ctx.closed) {
    const ballot = await runTrial(ctx, main, index, answered.size);
    if (!ballot) return; // a message is on the page
    answered.add(ballot.trial_index);
    void ctx.queue.enqueue(ballot);
    index = nextIndex(index, total, answered);
  }
  if (ctx.closed) return;
  ctx.player?.dispose();
  ctx.player = null;
  main.innerHTML = `${progressHtml(total, total)}<h1>Saving your answers…</h1><p role="status" id="saving">Please keep this page open.</p>`;
  while (ctx.queue.pending().length > 0) {
    await ctx.queue.flush();
    if (ctx.closed || ctx.queue.rejected().length) return;
    if (ctx.queue.pending().length) await new Promise((r) => setTimeout(r, 1000));
  }
  try {
    const done = await completeSession(ctx.session.token);
    finishPage(main, done.completion_code, done.redirect_url);
  } catch (err) {
    setBanner(ctx, "error", friendly(err));
  }
}

function firstUnanswered(session: SessionState, local: Set<number>): number | null {
  const start = session.next_trial_index;
  if (start === null) return null;
  let i = start;
  while (local.has(i) && i < session.trial_count) i++;
  return i < session.trial_count ? i : null;
}

function nextIndex(index: number, total: number, answered: Set<number>): number | null {
  for (let i = index + 1; i < total; i++) if (!answered.has(i)) return i;
  for (let i = 0; i < index; i++) if (!answered.has(i)) return i;
  return null;
}

function finishPage(main: HTMLElement, code: string, redirect: string | null): void {
  main.innerHTML = `
    <h1>Thank you!</h1>
    <section class="panel">
      <p>You have completed the study. Your completion code is:</p>
      <p><span class="completion-code" id="completion-code">${escapeHtml(code)}</span></p>
      ${redirect ? `<p>You will be taken back in a few seconds. <a class="btn btn-primary" id="redirect" href="${escapeHtml(redirect)}">Continue now</a></p>` : "<p>You may close this page.</p>"}
    </section>`;
  if (redirect && /^https?:\/\//.test(redirect)) setTimeout(() => window.location.assign(redirect), 5000);
}

/** One trial: preload, play at least once, then a choice. Resolves with the ballot. */
async function runTrial(ctx: Ctx, main: HTMLElement, index: number, doneCount: number): Promise<Ballot | null> {
  const total = ctx.session.trial_count;
  main.innerHTML = `${progressHtml(doneCount, total)}<p role="status" class="muted">Loading pair ${index + 1}…</p>`;
  let trial: Trial;
  let media: PlayerMedia;
  try {
    trial = await getTrial(ctx.session.token, index);
    media = await loadTrialMedia(trial);
  } catch (err) {
    if (err instanceof ApiError && err.code === "study_not_open") ctx.closed = true;
    return await trialError(ctx, main, index, doneCount, friendly(err));
  }
  const maxPlays = 1 + Math.max(0, trial.playback?.max_replays ?? 0);
  main.innerHTML = `
    ${progressHtml(doneCount, total)}
    <h1 class="${trial.practice ? "" : "sr-only"}">${trial.practice ? '<span class="tag tag-warn">Practice</span> ' : ""}Pair ${index + 1} of ${total}</h1>
    <div class="player-box" id="player"></div>
    <div class="trial-labels" aria-hidden="true"><span>Left</span><span>Right</span></div>
    <div class="trial-controls">
      <button type="button" class="btn btn-primary" id="play" aria-keyshortcuts="Space">Play</button>
      <span class="muted small" id="play-status" role="status">Press Play and watch the whole clip.</span>
    </div>
    <p class="question" id="question">${escapeHtml(trial.question)}</p>
    <div class="choices" role="group" aria-labelledby="question">
      <button type="button" class="btn" id="choose-left" aria-keyshortcuts="ArrowLeft" disabled>&larr; Left</button>
      <button type="button" class="btn" id="choose-right" aria-keyshortcuts="ArrowRight" disabled>Right &rarr;</button>
    </div>`;
  if (!ctx.player) ctx.player = new TwoHeadPlayer(main.querySelector("#player")!);
  else main.querySelector("#player")!.appendChild(ctx.player.canvas);
  const player = ctx.player;
  player.load(media);
  const play = main.querySelector<HTMLButtonElement>("#play")!;
  const status = main.querySelector<HTMLElement>("#play-status")!;
  const left = main.querySelector<HTMLButtonElement>("#choose-left")!;
  const right = main.querySelector<HTMLButtonElement>("#choose-right")!;
  play.focus();
  let plays = 0;
  let endedOnce = false;
  let endedAt = 0;
  const refreshPlay = () => {
    play.disabled = player.playing || plays >= maxPlays;
    play.textContent = plays === 0 ? "Play" : plays >= maxPlays ? "No more replays" : `Replay (${maxPlays - plays} left)`;
  };
  const startPlay = async (ev: Event) => {
    if (player.playing || plays >= maxPlays) return;
    plays += 1;
    status.textContent = "Playing…";
    refreshPlay();
    try {
      await player.play(ev.timeStamp || performance.now());
    } catch (err) {
      plays -= 1;
      status.textContent = `The clip could not start (${(err as Error).message}). Press Play again.`;
    }
    refreshPlay();
  };
  play.addEventListener("click", startPlay);
  return new Promise<Ballot>((resolve) => {
    player.onEnded = () => {
      if (!endedOnce) {
        endedOnce = true;
        endedAt = performance.now();
        left.disabled = false;
        right.disabled = false;
        left.classList.add("btn-primary");
        right.classList.add("btn-primary");
      }
      status.textContent = "Now choose Left or Right.";
      refreshPlay();
      left.focus();
    };
    const choose = (choice: "left" | "right") => {
      if (!endedOnce) return;
      document.removeEventListener("keydown", onKey);
      player.onEnded = null;
      media.audio.pause();
      const s = player.stats.summary();
      resolve({
        trial_index: index,
        choice,
        response_ms: Math.round(performance.now() - endedAt),
        plays,
        drift: { mean_ms: s.drift_p50_ms, max_ms: s.drift_max_ms, samples: s.frames, dropped_frames: 0 },
      });
    };
    const onKey = (e: KeyboardEvent) => {
      if (e.target instanceof HTMLInputElement || e.target instanceof HTMLTextAreaElement) return;
      if (e.key === "ArrowLeft") (e.preventDefault(), choose("left"));
      else if (e.key === "ArrowRight") (e.preventDefault(), choose("right"));
      else if (e.key === " " && !(e.target instanceof HTMLButtonElement)) (e.preventDefault(), void startPlay(e));
    };
    document.addEventListener("keydown", onKey);
    left.addEventListener("click", () => choose("left"));
    right.addEventListener("click", () => choose("right"));
  });
}

async function trialError(ctx: Ctx, main: HTMLElement, index: number, doneCount: number, message: string): Promise<Ballot | null> {
  main.innerHTML = `${progressHtml(doneCount, ctx.session.trial_count)}
    <div class="banner banner-error" role="alert">${escapeHtml(message)}</div>
    ${ctx.closed ? "" : '<p class="row"><button type="button" class="btn btn-primary" id="retry">Try again</button></p>'}`;
  if (ctx.closed) return null;
  const retry = main.querySelector<HTMLButtonElement>("#retry")!;
  retry.focus();
  await new Promise((r) => retry.addEventListener("click", r, { once: true }));
  return runTrial(ctx, main, index, doneCount);
}
