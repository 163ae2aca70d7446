import { describe, expect, it } from "vitest";

import { FAP_FRAME_LENGTH } from "../src/head/deform";
import { FapTrack, StimulusError, fapTrackFromCsv, stillTrack } from "../src/player/fapTrack";

const track = () =>
  FapTrack.fromJson({ fps: 30, n_frames: 4, faps: { "31": [0, 30, 90, 60], "49": [1000, 1000, -2000, 0] } });

describe("FapTrack.sampleAt: interpolation at a clock time", () => {
  const out = new Float32Array(FAP_FRAME_LENGTH);

  it("hits frame values exactly on the frame grid", () => {
    const t = track();
    t.sampleAt(2 / 30, out);
    expect(out[31]).toBe(90);
    expect(out[49]).toBe(-2000);
  });

  it("interpolates linearly between frames", () => {
    const t = track();
    // 0.05 s = frame 1.5: half way between 30 and 90, and between 1000 and -2000
    t.sampleAt(0.05, out);
    expect(out[31]).toBeCloseTo(60, 4);
    expect(out[49]).toBeCloseTo(-500, 3);
    // a quarter of the way from frame 2 to 3
    t.sampleAt(2.25 / 30, out);
    expect(out[31]).toBeCloseTo(82.5, 4);
  });

  it("holds the first and last frames outside the stream and reports the time drawn", () => {
    const t = track();
    expect(t.sampleAt(-1, out)).toBe(0);
    expect(out[31]).toBe(0);
    expect(t.sampleAt(10, out)).toBeCloseTo(0.1, 9);
    expect(out[31]).toBe(60);
  });

  it("leaves absent FAPs at zero", () => {
    const t = track();
    out[5] = 7;
    t.sampleAt(0.02, out);
    expect(out[5]).toBe(0);
  });

  it("a still (frozen) track is the neutral face", () => {
    stillTrack(30, 10).sampleAt(0.1, out);
    expect(Array.from(out).every((v) => v === 0)).toBe(true);
  });
});

describe("stimulus parsing", () => {
  it("parses the pipeline's CSV with its frame rate", () => {
    const csv = "frame,time_s,fap4,fap31\n0,0.000000,0.0,10.0\n1,0.033333,-5.0,20.0\n2,0.066667,-10.0,30.0\n";
    const t = fapTrackFromCsv(csv);
    expect(t.fps).toBe(30);
    expect(t.nFrames).toBe(3);
    const out = new Float32Array(FAP_FRAME_LENGTH);
    t.sampleAt(1 / 30, out);
    expect(out[4]).toBe(-5);
    expect(out[31]).toBe(20);
  });

  it.each([
    [{ fps: 0, n_frames: 2, faps: {} }, /fps must be a positive number/],
    [{ fps: 30, n_frames: 2, faps: { "31": [1] } }, /FAP 31 has 1 values, expected 2/],
    [{ fps: 30, n_frames: 2, faps: { "99": [1, 2] } }, /not a FAP number/],
    [{ fps: 30, n_frames: 2, faps: { "31": [1, "x"] } }, /frame 1 is not a finite number/],
    [null, /not a JSON object/],
  ])("rejects bad JSON %#", (data, message) => {
    expect(() => FapTrack.fromJson(data)).toThrow(StimulusError);
    expect(() => FapTrack.fromJson(data)).toThrow(message);
  });

  it("rejects a CSV without the frame,time_s header", () => {
    expect(() => fapTrackFromCsv("a,b\n1,2\n")).toThrow(/must start with frame,time_s/);
  });
});
