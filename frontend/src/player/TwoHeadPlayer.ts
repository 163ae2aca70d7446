/**
 * Two heads, one renderer, one animation loop, one clock: the audio element's.
 *
 * Both viewports are scissored halves of one canvas (three.js webgl_multiple_elements);
 * every frame reads the audio clock once and both heads sample their FAP streams at that
 * same time, so they cannot drift apart. Per rendered frame it records the drift between
 * the audio clock at the moment the frame was submitted and the FAP time drawn, and the
 * left/right difference of the FAP times drawn (in frames).
 */

import * as THREE from "three";

import { FAP_FRAME_LENGTH } from "../head/deform";
import { Head } from "../head/Head";
import { FapTrack } from "./fapTrack";
import { PlayerStats } from "./stats";

// currentTime advances in steps; between steps the clock is extrapolated from the last
// change, but never further than this (a stalled stream must not run the heads ahead).
const MAX_EXTRAPOLATION_MS = 60;

export interface PlayerMedia {
  left: FapTrack;
  right: FapTrack;
  audio: HTMLAudioElement;
}

function makeScene(): THREE.Scene {
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x5f666d);
  scene.add(new THREE.HemisphereLight(0xf4f1ec, 0x4a3e38, 0.85));
  const key = new THREE.DirectionalLight(0xfff8f0, 1.9);
  key.position.set(0.8, 0.7, 0.6);
  scene.add(key);
  const fill = new THREE.DirectionalLight(0xdfe6ff, 0.5);
  fill.position.set(-0.8, 0.0, 0.45);
  scene.add(fill);
  return scene;
}

export class TwoHeadPlayer {
  readonly canvas: HTMLCanvasElement;
  /** Instrumentation of the current trial (reset by load). */
  stats = new PlayerStats();
  private renderer: THREE.WebGLRenderer;
  private camera: THREE.PerspectiveCamera;
  private scenes: [THREE.Scene, THREE.Scene];
  private heads: [Head, Head];
  private frames = [new Float32Array(FAP_FRAME_LENGTH), new Float32Array(FAP_FRAME_LENGTH)];
  private media: PlayerMedia | null = null;
  private viewportPx = 480;
  private dirty = true;
  private lastAudioTime = -1;
  private lastAudioChangeMs = 0;
  private pendingClickMs: number | null = null;
  private resizeObserver: ResizeObserver | null = null;
  /** Called once when the clip has played to its end. */
  onEnded: (() => void) | null = null;

  constructor(container: HTMLElement, options: { maxViewportPx?: number } = {}) {
    const max = options.maxViewportPx ?? 480;
    this.canvas = document.createElement("canvas");
    this.canvas.className = "player-canvas";
    this.canvas.setAttribute("role", "img");
    this.canvas.setAttribute("aria-label", "Two animated faces side by side: left and right");
    container.appendChild(this.canvas);
    this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, antialias: false, powerPreference: "high-performance" });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setScissorTest(true);
    this.camera = new THREE.PerspectiveCamera(21, 1, 200, 2000);
    this.camera.position.set(0, -12, 760);
    this.camera.lookAt(0, -22, -40);
    this.scenes = [makeScene(), makeScene()];
    this.heads = [new Head(), new Head()];
    this.scenes[0].add(this.heads[0].mesh);
    this.scenes[1].add(this.heads[1].mesh);
    const fit = () => {
      const width = container.clientWidth || 2 * max;
      this.viewportPx = Math.max(120, Math.min(max, Math.floor(width / 2)));
      this.renderer.setSize(2 * this.viewportPx, this.viewportPx);
      this.dirty = true;
    };
    fit();
    if (typeof ResizeObserver !== "undefined") {
      this.resizeObserver = new ResizeObserver(fit);
      this.resizeObserver.observe(container);
    }
    this.renderer.setAnimationLoop((t) => this.tick(t));
  }

  /** Attach a trial's media (already loaded); shows the neutral first frame. */
  load(media: PlayerMedia): void {
    this.detachAudio();
    this.media = media;
    this.stats = new PlayerStats();
    media.audio.addEventListener("ended", this.handleEnded);
    media.audio.addEventListener("pause", this.handlePause);
    this.lastAudioTime = -1;
    this.dirty = true;
  }

  /** Start (or restart) playback from the beginning. `clickMs` is the click's timeStamp. */
  async play(clickMs: number = performance.now()): Promise<void> {
    if (!this.media) throw new Error("no media loaded");
    const audio = this.media.audio;
    this.pendingClickMs = clickMs;
    audio.currentTime = 0;
    // Automated tests may speed clips up; the heads follow the audio clock whatever its rate.
    const rate = (window as unknown as { __vispro_test_playback_rate?: number }).__vispro_test_playback_rate;
    if (rate && rate > 0) audio.playbackRate = rate;
    this.stats.plays += 1;
    await audio.play();
  }

  get playing(): boolean {
    return !!this.media && !this.media.audio.paused && !this.media.audio.ended;
  }

  get viewportSize(): number {
    return this.viewportPx;
  }

  private handleEnded = () => {
    this.stats.pause();
    this.stats.publish();
    this.dirty = true;
    this.onEnded?.();
  };

  private handlePause = () => {
    this.stats.pause();
    this.dirty = true;
  };

  /** The audio clock in seconds, extrapolated between the element's coarse updates. */
  private audioClock(nowMs: number): number {
    const audio = this.media!.audio;
    const t = audio.currentTime;
    if (t !== this.lastAudioTime) {
      this.lastAudioTime = t;
      this.lastAudioChangeMs = nowMs;
      return t;
    }
    if (audio.paused || audio.ended) return t;
    const ahead = Math.min(nowMs - this.lastAudioChangeMs, MAX_EXTRAPOLATION_MS);
    return t + (ahead / 1000) * audio.playbackRate;
  }

  private tick(_rafMs: number): void {
    const playing = this.playing;
    if (!playing && !this.dirty) return;
    this.dirty = false;
    const start = performance.now();
    let drawn = 0;
    let lr = 0;
    if (this.media) {
      drawn = this.audioClock(start);
      const tl = this.media.left.sampleAt(drawn, this.frames[0]);
      const tr = this.media.right.sampleAt(drawn, this.frames[1]);
      // both inside their streams: the times drawn must be equal (one clock)
      const inside = drawn <= Math.min(this.media.left.durationS, this.media.right.durationS);
      lr = inside ? Math.abs(tl - tr) * Math.max(this.media.left.fps, this.media.right.fps) : 0;
    }
    this.heads[0].setFrame(this.frames[0]);
    this.heads[1].setFrame(this.frames[1]);
    const s = this.viewportPx;
    for (let k = 0; k < 2; k++) {
      this.renderer.setViewport(k * s, 0, s, s);
      this.renderer.setScissor(k * s, 0, s, s);
      this.renderer.render(this.scenes[k], this.camera);
    }
    if (playing && this.media) {
      const end = performance.now();
      const audioAtSubmit = this.audioClock(end);
      if (this.pendingClickMs !== null && this.media.audio.currentTime > 0) {
        this.stats.clickToPlayMs = end - this.pendingClickMs;
        this.pendingClickMs = null;
      }
      this.stats.recordFrame(end, (audioAtSubmit - drawn) * 1000, lr);
      if (this.stats.summary().frames % 15 === 0) this.stats.publish();
    }
  }

  /** Show a still pose (studio previews, tests) without audio. */
  showFrames(left: Float32Array, right: Float32Array): void {
    this.detachAudio();
    this.media = null;
    this.frames[0].set(left);
    this.frames[1].set(right);
    this.dirty = true;
  }

  private detachAudio(): void {
    if (!this.media) return;
    this.media.audio.pause();
    this.media.audio.removeEventListener("ended", this.handleEnded);
    this.media.audio.removeEventListener("pause", this.handlePause);
  }

  dispose(): void {
    this.detachAudio();
    this.media = null;
    this.renderer.setAnimationLoop(null);
    this.resizeObserver?.disconnect();
    this.heads.forEach((h) => h.dispose());
    this.renderer.dispose();
    this.canvas.remove();
  }
}
