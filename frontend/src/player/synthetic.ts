/**
 * Synthetic media for the preview page and the player benchmark: a FAP stream with eyebrow
 * raises, lip openings and head motion, and a WAV clip whose length matches it. Seeded and
 * deterministic, so two runs animate identically.
 */

import { FapTrack } from "./fapTrack";

/** A FapTrack of `seconds` at `fps`; `phase` shifts the motion (left vs right differ). */
export function syntheticTrack(seconds: number, fps = 30, phase = 0): FapTrack {
  const n = Math.round(seconds * fps) + 1;
  const ch = (fap: number, f: (t: number) => number) => ({
    fap,
    values: Float32Array.from({ length: n }, (_, i) => f(i / fps)),
  });
  const open = (t: number) => Math.max(0, Math.sin(2 * Math.PI * 2.1 * t + phase)) * 9; // mm-ish
  const brow = (t: number) => Math.max(0, Math.sin(2 * Math.PI * 0.35 * t + phase)) ** 3;
  return new FapTrack(fps, n, [
    ch(4, (t) => -0.1 * open(t) * 30),
    ch(5, (t) => -0.9 * open(t) * 30),
    ch(12, (t) => -0.4 * open(t) * 30),
    ch(13, (t) => -0.4 * open(t) * 30),
    ch(31, (t) => 260 * brow(t)),
    ch(32, (t) => 260 * brow(t)),
    ch(33, (t) => 220 * brow(t)),
    ch(34, (t) => 220 * brow(t)),
    ch(48, (t) => 6000 * Math.sin(2 * Math.PI * 0.4 * t + phase)),
    ch(49, (t) => 9000 * Math.sin(2 * Math.PI * 0.23 * t + 1 + phase)),
    ch(50, (t) => 3500 * Math.sin(2 * Math.PI * 0.31 * t + 2 + phase)),
  ]);
}

/** A mono 16-bit WAV of a soft modulated tone, `seconds` long. */
export function syntheticWav(seconds: number, sampleRate = 16000): Blob {
  const n = Math.round(seconds * sampleRate);
  const buf = new ArrayBuffer(44 + 2 * n);
  const v = new DataView(buf);
  const str = (o: number, s: string) => [...s].forEach((c, i) => v.setUint8(o + i, c.charCodeAt(0)));
  str(0, "RIFF");
  v.setUint32(4, 36 + 2 * n, true);
  str(8, "WAVE");
  str(12, "fmt ");
  v.setUint32(16, 16, true);
  v.setUint16(20, 1, true);
  v.setUint16(22, 1, true);
  v.setUint32(24, sampleRate, true);
  v.setUint32(28, 2 * sampleRate, true);
  v.setUint16(32, 2, true);
  v.setUint16(34, 16, true);
  str(36, "data");
  v.setUint32(40, 2 * n, true);
  for (let i = 0; i < n; i++) {
    const t = i / sampleRate;
    const env = 0.5 + 0.5 * Math.sin(2 * Math.PI * 2.1 * t);
    v.setInt16(44 + 2 * i, Math.round(3000 * env * Math.sin(2 * Math.PI * 180 * t)), true);
  }
  return new Blob([buf], { type: "audio/wav" });
}
