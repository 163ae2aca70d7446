import { readFileSync } from "node:fs";
import { describe, expect, it } from "vitest";

import { NpzError, readNpz } from "../src/studio/npz";

describe("readNpz", () => {
  it("reads the float64 and bool arrays numpy.savez wrote", () => {
    const file = readFileSync("tests/fixtures/features.npz"); // vitest runs in frontend/
    const arrays = readNpz(file.buffer.slice(file.byteOffset, file.byteOffset + file.byteLength));
    expect(Array.from(arrays.get("f0_hz")!)).toEqual([0, 120.5, 131.25]);
    expect(Array.from(arrays.get("voiced")!)).toEqual([0, 1, 1]);
    expect(Array.from(arrays.get("fps")!)).toEqual([30]);
  });

  it("rejects what is not an npz", () => {
    expect(() => readNpz(new TextEncoder().encode("frame,time_s\n").buffer)).toThrow(NpzError);
  });
});
