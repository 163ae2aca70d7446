/**
 * A stimulus FAP stream as the browser receives it, sampled at any clock time.
 *
 * Wire format (served by the API for each stimulus): `{fps, n_frames, faps: {"31": [...]}}`,
 * FAP numbers as keys, one value per frame; frame i is at i / fps seconds and the audio
 * starts at frame 0 (docs/contracts.md, "Arrays").
 */

import { FAP_FRAME_LENGTH, type FapFrame } from "../head/deform";

export class StimulusError extends Error {
  constructor(message: string) {
    super(message);
    this.name = "StimulusError";
  }
}

export interface FapTrackJson {
  fps: number;
  n_frames: number;
  faps: Record<string, number[]>;
}

export class FapTrack {
  readonly fps: number;
  readonly nFrames: number;
  /** FAP numbers present, and their values (Float32Array of nFrames each). */
  readonly channels: { fap: number; values: Float32Array }[];

  constructor(fps: number, nFrames: number, channels: { fap: number; values: Float32Array }[]) {
    this.fps = fps;
    this.nFrames = nFrames;
    this.channels = channels;
  }

  /** Validates the wire format; a StimulusError names what is wrong. */
  static fromJson(data: unknown, name = "stimulus"): FapTrack {
    const d = data as Partial<FapTrackJson> | null;
    if (!d || typeof d !== "object") throw new StimulusError(`${name}: the FAP stream is not a JSON object`);
    const fps = Number(d.fps);
    const nFrames = Number(d.n_frames);
    if (!Number.isFinite(fps) || fps <= 0) throw new StimulusError(`${name}: fps must be a positive number, got ${d.fps}`);
    if (!Number.isInteger(nFrames) || nFrames < 1) {
      throw new StimulusError(`${name}: n_frames must be a positive integer, got ${d.n_frames}`);
    }
    if (!d.faps || typeof d.faps !== "object") throw new StimulusError(`${name}: "faps" is missing`);
    const channels: { fap: number; values: Float32Array }[] = [];
    for (const [key, list] of Object.entries(d.faps)) {
      const fap = Number(key);
      if (!Number.isInteger(fap) || fap < 1 || fap >= FAP_FRAME_LENGTH) {
        throw new StimulusError(`${name}: "${key}" is not a FAP number 1..68`);
      }
      if (!Array.isArray(list) || list.length !== nFrames) {
        throw new StimulusError(`${name}: FAP ${fap} has ${Array.isArray(list) ? list.length : "no"} values, expected ${nFrames}`);
      }
      const values = Float32Array.from(list, (v) => Number(v));
      const bad = values.findIndex((v) => !Number.isFinite(v));
      if (bad >= 0) throw new StimulusError(`${name}: FAP ${fap} frame ${bad} is not a finite number`);
      channels.push({ fap, values });
    }
    return new FapTrack(fps, nFrames, channels);
  }

  get durationS(): number {
    return (this.nFrames - 1) / this.fps;
  }

  /**
   * The FAP values at clock time `timeS`, linearly interpolated between the two frames
   * around it and held at the first / last frame outside the stream.
   *
   * Returns the time actually sampled (clamped), so the player can record what it drew.
   */
  sampleAt(timeS: number, out: FapFrame): number {
    const pos = Math.min(Math.max(timeS * this.fps, 0), this.nFrames - 1);
    const i0 = Math.floor(pos);
    const i1 = Math.min(i0 + 1, this.nFrames - 1);
    const frac = pos - i0;
    out.fill(0);
    for (const { fap, values } of this.channels) out[fap] = values[i0] + (values[i1] - values[i0]) * frac;
    return pos / this.fps;
  }
}

/** A track that holds the neutral face (an attention-check "frozen" head). */
export function stillTrack(fps: number, nFrames: number): FapTrack {
  return new FapTrack(fps, Math.max(1, nFrames), []);
}

/**
 * Parse the stimulus CSV of worker/fap/formats.py (`frame,time_s,fapN,...`); the frame
 * rate comes from the time column.
 */
export function fapTrackFromCsv(text: string, name = "stimulus"): FapTrack {
  const lines = text.split(/\r?\n/).filter((l) => l.trim() !== "");
  if (lines.length < 2) throw new StimulusError(`${name}: the FAP CSV has no frames`);
  const header = lines[0].split(",").map((h) => h.trim());
  if (header[0] !== "frame" || header[1] !== "time_s") {
    throw new StimulusError(`${name}: the FAP CSV must start with frame,time_s (got ${header.slice(0, 2).join(",")})`);
  }
  const faps = header.slice(2).map((h) => {
    const m = h.match(/^fap(\d+)$/i);
    if (!m) throw new StimulusError(`${name}: column "${h}" is not fapN`);
    return Number(m[1]);
  });
  const n = lines.length - 1;
  const cols = faps.map(() => new Array<number>(n));
  let lastTime = 0;
  for (let i = 0; i < n; i++) {
    const cells = lines[i + 1].split(",");
    if (cells.length !== header.length) throw new StimulusError(`${name}: line ${i + 2} has ${cells.length} fields, expected ${header.length}`);
    lastTime = Number(cells[1]);
    for (let k = 0; k < faps.length; k++) cols[k][i] = Number(cells[k + 2]);
  }
  const fps = n > 1 ? Math.round(((n - 1) / lastTime) * 1000) / 1000 : 30;
  const json: FapTrackJson = { fps, n_frames: n, faps: {} };
  faps.forEach((f, k) => (json.faps[String(f)] = cols[k]));
  return FapTrack.fromJson(json, name);
}
